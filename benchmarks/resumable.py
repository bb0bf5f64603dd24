"""What the resumable minimisation benchmarks share: one result row of a minimisation, and the run loop that
appends each finished case to the JSON at once and skips the cases the file already holds."""

import json
from pathlib import Path


def minimisation_row(sim, result, cpu_time):
    """The counts, the CPU time (s) and the end state of a ``minimize_rigid_lbfgs`` result on ``sim``.

    ``p`` is the end's virial pressure (k_n/d), ``phi`` its volume fraction, ``contacts`` its contact count.
    """
    return {"converged": result.converged, "stop_reason": result.stop_reason, "iterations": result.steps,
            "evaluations": result.evaluations, "cpu_time": cpu_time,
            "cpu_time_per_evaluation_ms": 1e3 * cpu_time / result.evaluations,
            "p": sim.pressure(), "phi": sim.phi, "contacts": len(sim.contacts().rod_i)}


def run_cases(out, record, cases, case_key, run):
    """Run every case of ``cases`` the record at ``out`` lacks, appending each row to the file when it finishes.

    Parameters
    ----------
    out : str or Path
        The JSON file; read if it exists, else ``record`` starts it.
    record : dict
        The file's header and an empty ``runs`` list, for a new file.
    cases : iterable
        The cases to run, each handed to ``run``.
    case_key : callable
        ``case_key(row_or_case)``: the same key for a stored row and for the case that made it.
    run : callable
        ``run(case) -> dict``, one row.
    """
    out = Path(out)
    record = json.loads(out.read_text()) if out.exists() else record
    done = {case_key(row) for row in record["runs"]}
    for case in cases:
        if case_key(case) in done:
            continue
        row = run(case)
        record["runs"].append(row)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(record, indent=2))
        print(json.dumps(row), flush=True)
    return record
