"""The L-BFGS memory near jamming at alpha = 40: evaluations and CPU time of the enthalpy minimisation to the packing
command's criterion (``both``, unchanged) with ``memory`` pairs, on the same random starts.

The case: ``random_rods(2944, 40, 0.0923, seed)`` (the box rule relaxed, as ``--allow-small-box``), CPU platform
with one thread, ``minimize_rigid_lbfgs(pressure=P)`` from the random start (what ``random_packing``'s enthalpy
route runs on the CPU platform). A smaller memory makes each iteration's passes over the ``m x n`` ring cheaper
and may take more iterations. Each finished run is appended to the JSON at once and skipped when the script runs
again (resumable). ``cpu_time`` is the process's CPU time of the minimisation.

    OPENMM_CPU_THREADS=1 .venv/bin/python benchmarks/lbfgs_memory_alpha40.py [--pressure 1e-4] [--seeds 3 4 5]
        [--memories 20 10] [--out FILE]
"""

import os

os.environ.setdefault("OPENMM_CPU_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from resumable import minimisation_row, run_cases  # noqa: E402

from openmm_sc.model.packing import RodSimulation, random_rods  # noqa: E402
from openmm_sc.relax.criteria import ConvergenceCriteria  # noqa: E402
from openmm_sc.relax.rigid_lbfgs import minimize_rigid_lbfgs  # noqa: E402

MACHINE = "2-core AMD EPYC development machine"
N, ALPHA, PHI = 2944, 40.0, 0.0923


def run(case):
    """One enthalpy minimisation from the random start; the case, its counts, CPU time and end state."""
    sim = RodSimulation(random_rods(N, ALPHA, PHI, seed=case["seed"], allow_small_box=True), platform="CPU")
    start = time.process_time()
    result = minimize_rigid_lbfgs(sim.context, ConvergenceCriteria("both"), pressure=case["pressure"],
                                  memory=case["memory"])
    return {**case, **minimisation_row(sim, result, time.process_time() - start)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pressure", type=float, default=1e-4)
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--memories", type=int, nargs="+", default=[20, 10])
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "lbfgs_memory_alpha40.json"))
    args = parser.parse_args()
    header = {"benchmark": "L-BFGS memory near jamming: enthalpy minimisations to criterion both with m pairs, "
                           "same starts",
              "machine": MACHINE, "platform": "CPU", "threads": 1, "n": N, "alpha": ALPHA, "phi_start": PHI,
              "runs": []}
    cases = [{"seed": seed, "memory": memory, "pressure": args.pressure} for seed in args.seeds
             for memory in args.memories]
    run_cases(args.out, header, cases, lambda row: (row["seed"], row["memory"], row["pressure"]), run)


if __name__ == "__main__":
    main()
