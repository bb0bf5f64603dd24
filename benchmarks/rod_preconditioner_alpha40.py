"""The per-rod block preconditioner near jamming at alpha = 40: evaluations and CPU time of the enthalpy minimisation
to the packing command's criterion (``both``, unchanged), with and without it, on the same starts.

The case: ``random_rods(n, alpha, phi, seed)`` (2944, 40 and 0.0923 unless ``--n``, ``--alpha``, ``--phi`` say
otherwise) (the box rule relaxed, as ``--allow-small-box``), CPU platform with one thread,
``minimize_rigid_lbfgs(pressure=P)`` from the random start. ``mode`` is ``none`` (the scalar ``s.y / y.y`` of L-BFGS
alone) or ``<eps>:<refresh>`` (:class:`openmm_sc.relax.rod_preconditioner.RodPreconditioning` with that
regularisation and refresh interval). Each finished run is appended to the JSON at once and skipped when the script
runs again (resumable). ``cpu_time`` is the process's CPU time of the minimisation.

    OPENMM_CPU_THREADS=1 .venv/bin/python benchmarks/rod_preconditioner_alpha40.py [--pressure 1e-4]
        [--n 2944] [--seeds 3 4 5] [--modes none 0.1:1000] [--out FILE]


"""

import os

os.environ.setdefault("OPENMM_CPU_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from machine import machine_name  # noqa: E402

from openmm_sc.model.packing import RodSimulation, random_rods  # noqa: E402
from openmm_sc.relax.criteria import ConvergenceCriteria  # noqa: E402
from openmm_sc.relax.rigid_lbfgs import minimize_rigid_lbfgs  # noqa: E402
from openmm_sc.relax.rod_preconditioner import RodPreconditioning  # noqa: E402

N, ALPHA, PHI = 2944, 40.0, 0.0923
BENCHMARK = "per-rod block preconditioner: enthalpy minimisations to criterion both, with it and without, same starts"


def preconditioning(mode):
    """None for ``"none"``, else the :class:`RodPreconditioning` of ``"<eps>:<refresh>"``."""
    if mode == "none":
        return None
    regularisation, refresh = mode.split(":")
    return RodPreconditioning(float(regularisation), int(refresh))


def run(n, alpha, phi, seed, mode, pressure):
    """One enthalpy minimisation from the random start; its counts, CPU time and end state."""
    sim = RodSimulation(random_rods(n, alpha, phi, seed=seed, allow_small_box=True), platform="CPU")
    start = time.process_time()
    result = minimize_rigid_lbfgs(sim.context, ConvergenceCriteria("both"), pressure=pressure,
                                  preconditioner=preconditioning(mode))
    cpu = time.process_time() - start
    return {"n": n, "alpha": alpha, "phi_start": phi, "seed": seed, "mode": mode, "pressure": pressure,
            "converged": result.converged,
            "stop_reason": result.stop_reason, "iterations": result.steps, "evaluations": result.evaluations,
            "cpu_time": cpu, "cpu_time_per_evaluation_ms": 1e3 * cpu / result.evaluations,
            "p": sim.pressure(), "phi": sim.phi, "contacts": len(sim.contacts().rod_i)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pressure", type=float, default=1e-4)
    parser.add_argument("--n", type=int, default=N)
    parser.add_argument("--alpha", type=float, default=ALPHA)
    parser.add_argument("--phi", type=float, default=PHI, help="the random start's volume fraction")
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--modes", nargs="+", default=["none", "0.1:1000"])
    parser.add_argument("--out", help="default: results/rod_preconditioner_alpha<alpha>.json")
    args = parser.parse_args()
    out = Path(args.out or Path(__file__).parent / "results" / f"rod_preconditioner_alpha{args.alpha:g}.json")
    record = json.loads(out.read_text()) if out.exists() else {
        "benchmark": BENCHMARK,
        "machine": machine_name(), "platform": "CPU", "threads": 1, "runs": []}
    for row in record["runs"]:  # rows of the first runs, all of the default case, name no case
        row.setdefault("n", N)
        row.setdefault("alpha", ALPHA)
        row.setdefault("phi_start", PHI)
    done = {(row["n"], row["alpha"], row["phi_start"], row["seed"], row["mode"], row["pressure"])
            for row in record["runs"]}
    for seed in args.seeds:
        for mode in args.modes:
            if (args.n, args.alpha, args.phi, seed, mode, args.pressure) in done:
                continue
            row = run(args.n, args.alpha, args.phi, seed, mode, args.pressure)
            record["runs"].append(row)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(record, indent=2))
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
