"""Write benchmarks/README.md from the measurements in benchmarks/results/*.json.

Every result file becomes one section: what it measured (its ``description``, ``benchmark``, ``note`` or
``basis``), the script that writes it, and its rows as a table whose first two columns name the machine and
the platform of each row. A row's platform is its own ``platform`` field, else that of its run, else the
file's; its machine is the ``machine`` of its run or file (a name, or a record with a ``name``).

    python benchmarks/make_readme.py            # rewrite benchmarks/README.md
    python benchmarks/make_readme.py --check    # exit 1 if benchmarks/README.md is not what the JSON gives
"""

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
README = HERE / "README.md"
MAX_COLUMNS = 12
"""Measured columns per table besides machine and platform (the JSON file has the rest)."""
ROW_LISTS = ("rows", "results", "speed", "scaling", "invocations", "runs")
TEXT_KEYS = ("description", "benchmark", "note", "basis", "start")
SCRIPTS = (  # (result file prefix, the script that writes it), longest prefix first
    ("fire_constraints_callgrind", "fire_constraints_callgrind.py"),
    ("fire_growth_callgrind", "fire_constraints_callgrind.py"),
    ("fire_opencl_list", "bench_fire_opencl_list.py"), ("fire_opencl_long_rods", "bench_fire_opencl_long_rods.py"),
    ("fire_opencl_profile", "profile_fire_opencl.py"), ("fire_refresh", "bench_fire_refresh.py"),
    ("fire", "bench_fire.py"), ("creep", "creep_near_jamming.py"), ("fixed_point_floor", "fixed_point_floor.py"),
    ("force", "bench_force.py"), ("lammps", "bench_lammps.py"), ("main_job", "main_job.py"),
    ("minimize", "bench_minimize.py"),
    ("platforms", "bench_platforms.py"), ("polish_alpha10", "polish_alpha10.py"), ("polish_floor", "polish_floor.py"),
    ("pressure_alpha", "pressure_packings.py"), ("pressure_route", "bench_pressure.py"),
    ("reproduction_cost", "reproduction_cost.py"), ("small_figures", "../examples/small_figures.py"),
    ("stability", "bench_stability.py"),
    ("rigid_objective", "bench_rigid_objective.py"), ("pressure_continuation", "pressure_continuation_alpha40.py"),
    ("lbfgs_memory", "lbfgs_memory_alpha40.py"), ("rod_preconditioner", "rod_preconditioner_alpha40.py"),
    ("render", "bench_render.py"), ("memory_order", "bench_memory_order.py"),
)


def script_of(name):
    """The benchmark script that writes the result file ``name`` (None if none is known)."""
    for prefix, script in sorted(SCRIPTS, key=lambda item: -len(item[0])):
        if name.startswith(prefix):
            return script
    return None


def machine_of(record, default):
    """A record's machine name: its ``machine`` string or ``machine["name"]``, else ``default``."""
    machine = record.get("machine") if isinstance(record, dict) else None
    if isinstance(machine, dict):
        return machine.get("name", default)
    return machine if isinstance(machine, str) else default


def platform_of(record, default):
    """A record's ``platform`` (a string), else ``default``."""
    platform = record.get("platform") if isinstance(record, dict) else None
    return platform if isinstance(platform, str) else default


def flat_rows(record, machine, platform, label=""):
    """``(label, machine, platform, row)`` for every measured row under ``record``, runs flattened.

    A dict with a list of dicts under one of :data:`ROW_LISTS` holds rows, or runs that hold rows of their
    own (also under a dict value, e.g. ``result``); named runs (a dict of dicts) are walked by name; a record
    without any is one row of its scalars.
    """
    if isinstance(record, list):
        return [entry for index, item in enumerate(record)
                for entry in flat_rows(item, machine, platform, _join(label, _run_name(item, index, len(record))))]
    if not isinstance(record, dict):
        return []
    machine, platform = machine_of(record, machine), platform_of(record, platform)
    for key in ROW_LISTS:
        items = record.get(key)
        if isinstance(items, list) and items and all(isinstance(item, dict) for item in items):
            if any(_holds_rows(item) for item in items):
                return flat_rows(items, machine, platform, label)
            return [(_join(label, _run_name(item, -1, 1)), machine_of(item, machine), platform_of(item, platform),
                     item) for item in items]
        if isinstance(items, dict) and any(_holds_rows(item) for item in items.values()):
            return [entry for name, item in items.items() if _holds_rows(item)
                    for entry in flat_rows(item, machine, platform, _join(label, name))]
    children = [(name, item) for name, item in record.items() if _holds_rows(item)]
    if children:
        return [entry for name, item in children for entry in flat_rows(item, machine, platform, _join(label, name))]
    scalars = {key: value for key, value in record.items() if _scalar(value) and key not in TEXT_KEYS}
    return [(label, machine, platform, scalars)] if scalars else []


def _holds_rows(record, depth=2):
    """Whether a dict holds a list of row dicts under one of :data:`ROW_LISTS`, itself or in a dict value."""
    if not isinstance(record, dict):
        return False
    if any(isinstance(record.get(key), list) and record[key] and all(isinstance(item, dict) for item in record[key])
           for key in ROW_LISTS):
        return True
    return depth > 0 and any(_holds_rows(value, depth - 1) for value in record.values())


def _run_name(item, index, count):
    """A run's label: its ``label``, ``build`` or ``round`` field, else its position among ``count`` runs."""
    if isinstance(item, dict):
        for key in ("label", "build", "round"):
            if isinstance(item.get(key), str | int) and not isinstance(item.get(key), bool):
                return str(item[key])
    return str(index + 1) if count > 1 and index >= 0 else ""


def _join(label, part):
    return f"{label} / {part}" if label and part else label or part


def _scalar(value):
    return value is None or isinstance(value, bool | int | float | str)


def cell(value):
    """A table cell: 4 significant digits for floats, ``-`` for none, ``|`` escaped."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return ", ".join(cell(item) for item in value)
    return str(value).replace("|", "\\|").replace("\n", " ")


def table(rows):
    """A Markdown table of ``flat_rows`` output: machine, platform, a run label where there is one, and the
    first :data:`MAX_COLUMNS` measured columns in the order they first appear."""
    columns = []
    for _, _, _, row in rows:
        for key, value in row.items():
            if key not in ("machine", "platform", "label") and key not in columns and \
                    (_scalar(value) or _short_list(value)):
                columns.append(key)
    columns = columns[:MAX_COLUMNS]
    labelled = any(label for label, _, _, _ in rows)
    head = ["machine", "platform"] + (["run"] if labelled else []) + columns
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, machine, platform, row in rows:
        cells = [cell(machine), cell(platform)] + ([cell(label)] if labelled else []) + \
            [cell(row.get(key)) for key in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _short_list(value):
    return isinstance(value, list) and 0 < len(value) <= 4 and all(isinstance(item, int | float) for item in value)


def section(path):
    """The Markdown section of one result file."""
    data = json.loads(path.read_text())
    record = data if isinstance(data, dict) else (data[0] if data and isinstance(data[0], dict) else {})
    text = next((record[key] for key in TEXT_KEYS if isinstance(record.get(key), str)), "")
    script = script_of(path.stem)
    where = f"[`results/{path.name}`](results/{path.name})" + (f", from [`{script}`]({script})" if script else "")
    rows = flat_rows(data, machine_of(record, "-"), platform_of(record, "-"))
    parts = [f"### {path.stem}", "", where + (f". {text}" if text else ""), ""]
    parts += [table(rows), ""] if rows else ["(no rows)", ""]
    return "\n".join(parts), rows


def render(results=RESULTS):
    """benchmarks/README.md as the JSON files in ``results`` give it."""
    sections, index = [], []
    for path in sorted(Path(results).glob("*.json")):
        text, rows = section(path)
        sections.append(text)
        machines = sorted({machine for _, machine, _, _ in rows})
        platforms = sorted({platform for _, _, platform, _ in rows})
        index.append(f"| [{path.stem}](#{path.stem.lower().replace('.', '')}) | {', '.join(machines)} | "
                     f"{', '.join(platforms)} | {len(rows)} |")
    header = f"""# Benchmarks

Generated by `python benchmarks/make_readme.py` from `benchmarks/results/*.json`; do not edit by hand
(`tests/test_benchmarks_readme.py` checks that this page is what the JSON gives). Each table's first columns
name the machine and the OpenMM platform of the row; the JSON files hold every field, the tables the first
{MAX_COLUMNS} measured ones. Times are seconds unless a column says otherwise. The development machines are shared
2-core virtual machines, so wall times carry the noise of other work; CPU times and instruction counts, where a
file has them, do not.

Run a benchmark with `.venv/bin/python benchmarks/<script> --help`; each writes its JSON into `results/`, then
`python benchmarks/make_readme.py` rewrites this page. `OPENMM_SC_BENCH_MACHINE` names the machine in new files
(`machine.py`).

| result | machine | platforms | rows |
|---|---|---|---|
"""
    return header + "\n".join(index) + "\n\n## Results\n\n" + "\n".join(sections)


def main(argv=None):
    """Rewrite benchmarks/README.md, or with ``--check`` report whether it is up to date (exit 1 if not)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not README.exists() or README.read_text() != text:
            print("benchmarks/README.md is not what benchmarks/results/*.json give: "
                  "run python benchmarks/make_readme.py", file=sys.stderr)
            return 1
        print("benchmarks/README.md is up to date")
        return 0
    README.write_text(text)
    print(f"wrote {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
