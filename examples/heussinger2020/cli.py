"""The reproduction of the paper at its own aspect ratios: one resumable command, then the report.

    python examples/heussinger2020 run    --store runs/reproduction [--workers W] [--method M] [--platform P]
    python examples/heussinger2020 report --store runs/reproduction [--out docs/reproduction]
                                           [--doc docs/reproduction.md]
    python examples/heussinger2020 points                          # the state points and N, cheapest first
    python examples/heussinger2020 check --packing FRESH.h5        # z, f of a fresh packing against summary.csv
    python examples/heussinger2020 run --tiny --store /tmp/tiny    # the tiny test configuration
    python examples/heussinger2020 archive --store runs/reproduction [--archive DIR]
    python examples/heussinger2020 run --store runs/n-check --alphas 40 --pressures 1e-4 --rods 2944 --no-beyond
                                    # the same points at another N: a finite-size check (see below)
    python examples/heussinger2020 run --protocol quench --store runs/quench [--alphas A ...]
    python examples/heussinger2020 archive --protocol quench --store runs/quench
    python examples/heussinger2020 run --protocol quench --minimiser fire-paper --store runs/quench-fire
                                    # the same ladders with the paper's FIRE (archived in data/quench-fire)
    python examples/heussinger2020 checks --store runs/quench [--only fresh|minimiser|paired] [--alphas A ...]
    python examples/heussinger2020 strain-check [--alphas A ...]   # K, mu at strain steps 1e-4 p and 1e-5
                                    # the paper's own protocol: ladders of fixed-volume quenches (heussinger2020.quench)

``run`` makes every packing of :class:`heussinger2020.config.ReproductionConfig`
(alpha = 10, 15, 20, 40; p = 1e-2 ... 1e-5; 3 seeds; K and mu; plus alpha =
10 and 40 at p = 1e-6) as one sweep into the store, cheapest first, then the
stability analysis at each alpha's lowest grid pressure, at the beyond points
and of the hypostatic packings. Kill it at any time and run the same command
again: finished packings are skipped and unfinished ones resume after their
last finished stage. ``report`` writes ``summary.csv``,
``excluded.csv``, ``stability.csv``, ``packings.csv``, ``finite_size.csv``, the figures and the Markdown page from
the store. A store belongs to one minimiser: packings made with another
``--method`` are refused as conflicts, so give each method its own store.

The store lives in ``runs/`` (not committed: the files hold the contact
tables, about 1 MB a packing). ``archive`` copies its task files without
the contact tables into ``examples/heussinger2020/data/reproduction`` (committed, about 180 kB a
packing at alpha = 10), and ``run`` first restores from there the files the
store lacks (or holds with less progress), so a fresh checkout resumes where the last archived run stopped.
A packing stage in progress saves a checkpoint into its task file every
``--checkpoint-interval`` seconds (600 by default); ``archive`` carries it, so a
packing cut off with its run resumes from its last archived checkpoint
instead of from the random start.

``--tiny`` runs alpha = 1 with N = 64 at p = 1e-2 and 3e-3, two seeds (the tests' configuration);
its report goes to ``<store>/report`` unless told otherwise, never to
``docs/`` by default. So does a finite-size check (``--rods N`` or ``--box-rule``), which
also restores nothing unless ``--archive`` is given: archive it into its own directory
(``data/reproduction-alpha40-n2944``, ``data/reproduction-3l`` in this package), which the main report
compares with the run's rows (:mod:`heussinger2020.finite_size`).
"""

import argparse
from dataclasses import replace
from pathlib import Path

from heussinger2020.config import (
    ReproductionConfig,
    archive_store,
    packing_cost,
    restore_store,
    run_reproduction,
    tiny_config,
)
from heussinger2020.quench import QuenchConfig, quench_task_settings, run_ladders, update_ladder_record
from heussinger2020.quench_checks import run_checks
from heussinger2020.report import read_estimate, write_report
from heussinger2020.strain_check import run_strain_check
from heussinger2020.summary import seed_spread, within_spread
from openmm_sc.cli.options import MINIMIZER_METHODS
from openmm_sc.io.table import read_store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
ARCHIVE = HERE / "data" / "reproduction"
QUENCH_ARCHIVE = HERE / "data" / "quench"
QUENCH_ARCHIVES = {"rigid-lbfgs": QUENCH_ARCHIVE, "fire-paper": HERE / "data" / "quench-fire"}
# Finite-size checks: state points of the run at another N (heussinger2020.finite_size), archived next to the run's
CHECKS = tuple(HERE / "data" / name
               for name in ("reproduction-3l", "reproduction-alpha40-n2944"))
ESTIMATE = ROOT / "benchmarks" / "results" / "reproduction_cost.json"


def config_from(args):
    """The configuration of the parsed options."""
    config = tiny_config() if args.tiny else ReproductionConfig()
    settings = config.settings
    changes = {key: getattr(args, key) for key in ("method", "platform", "precision", "max_time")
               if getattr(args, key) is not None}
    if changes:
        settings = settings.replace(relax=settings.relax.replace(**changes))
    if args.checkpoint_interval is not None:
        settings = settings.replace(checkpoint_interval=args.checkpoint_interval)
    values = {"settings": settings}
    for key in ("alphas", "pressures", "seeds"):
        if getattr(args, key) is not None:
            values[key] = tuple(getattr(args, key)) if key != "seeds" else args.seeds
    if args.box_rule is not None:
        values["box_rule"] = args.box_rule
    if args.rods is not None:
        values["n"] = {float(alpha): args.rods for alpha in values.get("alphas", config.alphas)}
    return replace(config, **values)


def _parser():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=["run", "report", "points", "check", "archive", "checks", "strain-check"])
    parser.add_argument("--only", choices=["fresh", "minimiser", "paired"], help="checks: only this one")
    parser.add_argument("--quench-store", help="report: the quench ladders' store (default runs/quench where it "
                        "exists, else this package's data/quench)")
    parser.add_argument("--protocol", choices=["compression", "quench"], default="compression",
                        help="run/archive: the compression at target pressures (default) or the quench ladders")
    parser.add_argument("--minimiser", choices=["rigid-lbfgs", "fire-paper"], default="rigid-lbfgs",
                        help="run/archive --protocol quench: the quench's minimiser (fire-paper: FIRE with the "
                        "paper's stop rule, polished in its basin; archived in data/quench-fire)")
    parser.add_argument("--packing", help="check: an HDF5 file of `openmm-sc pack ... --pressure P` + `analyze`")
    parser.add_argument("--store", default="runs/reproduction", help="store directory")
    parser.add_argument("--archive", help="committed compact copy of the store (this package's data/reproduction; "
                        "none with --tiny)")
    parser.add_argument("--out", help="directory of the CSV files and figures (docs/reproduction; "
                        "<store>/report with --tiny)")
    parser.add_argument("--doc", help="the Markdown page (docs/reproduction.md; <out>/reproduction.md with --tiny)")
    parser.add_argument("--tiny", action="store_true", help="the tiny test configuration")
    parser.add_argument("--method", choices=MINIMIZER_METHODS, help="minimiser (default: the project's, rigid-lbfgs)")
    parser.add_argument("--platform", help="OpenMM platform (default Reference)")
    parser.add_argument("--precision", choices=["single", "mixed", "double"], help="GPU precision")
    parser.add_argument("--max-time", type=float, help="wall-time limit per minimisation (s)")
    parser.add_argument("--checkpoint-interval", type=float, help="seconds between checkpoints of a packing's "
                        "enthalpy minimisation (default 600)")
    parser.add_argument("--seeds", type=int, help="packings per state point (default 3)")
    parser.add_argument("--alphas", type=float, nargs="+", help="aspect ratios instead of the configuration's")
    parser.add_argument("--pressures", type=float, nargs="+", help="target pressures instead of the configuration's")
    parser.add_argument("--box-rule", choices=["3l", "2(l+d)"],
                        help="N rule (default 2(l+d): box >= 2 (l_max + d_max); 3l: >= 3 rod lengths)")
    parser.add_argument("--rods", type=int, help="N at each of --alphas instead of the N rule (a finite-size "
                        "check; give it its own --store)")
    parser.add_argument("--workers", type=int, help="Dask workers (default: Dask's choice)")
    parser.add_argument("--no-beyond", action="store_true", help="leave out the p = 1e-6 points")
    parser.add_argument("--no-stability", action="store_true", help="skip the stability analysis")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None, help="progress bar")
    return parser


def _own_outputs(args):
    """Whether the run is not the main one (tiny, or a finite-size check): its report stays in its store."""
    return args.tiny or args.rods is not None or args.box_rule is not None


def _outputs(args):
    own = _own_outputs(args)
    out = Path(args.out) if args.out else (Path(args.store) / "report" if own else Path("docs/reproduction"))
    doc = Path(args.doc) if args.doc else (out / "reproduction.md" if own else Path("docs/reproduction.md"))
    return out, doc


def check_packing(packing, summary_csv):
    """Compare a fresh packing's z and f with the spread of its state point's row (2 seed spreads)."""
    import pandas as pd

    rows, problems = read_store(packing, warn=False)
    if not len(rows):
        raise SystemExit(f"check: {packing} has no analysed packing ({problems})")
    summary, status = pd.read_csv(summary_csv), 0
    for _, fresh in rows.iterrows():
        pressure = fresh.get("target_pressure", float("nan"))
        match = summary[(summary["alpha"] == fresh["alpha"]) & ((summary["target_pressure"] - pressure).abs()
                                                               <= 1e-12 * pressure)]
        if not len(match):
            print(f"{fresh['name']}: no row for alpha = {fresh['alpha']:g}, p = {pressure:g} in {summary_csv}")
            status = 1
            continue
        row = match.iloc[0]
        for column in ("z", "f"):
            inside = within_spread(row, column, fresh[column])
            print(f"{fresh['name']}: {column} = {fresh[column]:.4g}, row {row[column]:.4g} +- 2 x "
                  f"{seed_spread(row, column):.3g}: {'inside' if inside else 'OUTSIDE' if inside is False else 'n/a'}")
            status = status or int(inside is not True)
    return status


def _quench(args):
    """``run`` or ``archive`` of the quench ladders (restored from and archived into this package's data/quench)."""
    archive = Path(args.archive) if args.archive else QUENCH_ARCHIVES[args.minimiser]
    config = QuenchConfig(settings=quench_task_settings(args.minimiser))
    if args.action == "archive":
        print(f"archived {len(archive_store(args.store, archive))} task files into {archive}")
        update_ladder_record(config, archive)
        print(f"wrote the ladder record of {archive} from its task files")
        return 0
    if archive.is_dir():
        print(f"restored {len(restore_store(archive, args.store))} task files from {archive}")
    record = run_ladders(config, args.store, alphas=args.alphas)
    for alpha, entry in record.items():
        print(f"alpha = {alpha}: rungs {entry.get('finished')} of {entry.get('rungs')}; jammed fraction "
              f"{entry.get('jammed_fraction')}{'; ' + entry['stopped'] if entry.get('stopped') else ''}")
    return 0


def main(argv=None):
    """Run the chosen action; exit status 3 if a task failed."""
    args = _parser().parse_args(argv)
    config = config_from(args)
    if args.action == "points":
        for point in config.points(beyond=not args.no_beyond):
            print(f"{point.name}  cost {packing_cost(point):.0f}")
        return 0
    if args.action == "check":
        return check_packing(args.packing, _outputs(args)[0] / "summary.csv")
    if args.protocol == "quench" and args.action in ("run", "archive"):
        return _quench(args)
    if args.action == "strain-check":
        run_strain_check(Path(args.archive) if args.archive else ARCHIVE, QUENCH_ARCHIVE, alphas=args.alphas)
        return 0
    if args.action == "checks":
        run_checks(args.store, Path(args.archive) if args.archive else QUENCH_ARCHIVE, args.only,
                   alphas=args.alphas)
        return 0
    archive = Path(args.archive) if args.archive else (None if _own_outputs(args) else ARCHIVE)
    if args.action == "archive":
        if archive is None:
            raise SystemExit("archive: --archive DIR is needed with --tiny, --rods or --box-rule")
        written = archive_store(args.store, archive)
        print(f"archived {len(written)} task files into {archive}")
        return 0
    status = 0
    if args.action == "run":
        if archive is not None and archive.is_dir():
            print(f"restored {len(restore_store(archive, args.store))} task files from {archive}")
        sweep, _ = run_reproduction(config, args.store, n_workers=args.workers, progress=args.progress,
                                    beyond=not args.no_beyond, stability=not args.no_stability)
        print(sweep.summary())
        for task in sweep.failed:
            print(f"  FAILED {task.name}: {task.error}")
        status = 0 if sweep.ok else 3
    out, doc = _outputs(args)
    quench_store = args.quench_store or (None if _own_outputs(args) else
                                         "runs/quench" if Path("runs/quench").is_dir() else QUENCH_ARCHIVE)
    fire_archive = QUENCH_ARCHIVES["fire-paper"]
    fire_store = None if _own_outputs(args) else "runs/quench-fire" if Path("runs/quench-fire").is_dir() else \
        fire_archive if fire_archive.is_dir() else None
    report = write_report(config, args.store, out, doc, estimate=read_estimate(ESTIMATE),
                          checks=() if _own_outputs(args) else CHECKS, quench_store=quench_store,
                          quench_archive=QUENCH_ARCHIVE, fire_store=fire_store)
    written = ", ".join(str(path) for path in report.files.values())
    print(f"{report.status}: {report.finished} of {report.expected} packings; wrote {written}")
    return status

