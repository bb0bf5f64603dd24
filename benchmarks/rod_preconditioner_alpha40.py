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
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from machine import machine_name  # noqa: E402
from resumable import minimisation_row, run_cases  # noqa: E402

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


def run(case):
    """One enthalpy minimisation from the case's random start; the case, its counts, CPU time and end state."""
    sim = RodSimulation(random_rods(case["n"], case["alpha"], case["phi_start"], seed=case["seed"],
                                    allow_small_box=True), platform="CPU")
    start = time.process_time()
    result = minimize_rigid_lbfgs(sim.context, ConvergenceCriteria("both"), pressure=case["pressure"],
                                  preconditioner=preconditioning(case["mode"]))
    return {**case, **minimisation_row(sim, result, time.process_time() - start)}


def case_key(row):
    """A case's state point, seed, mode and target pressure."""
    return tuple(row[key] for key in ("n", "alpha", "phi_start", "seed", "mode", "pressure"))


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
    out = args.out or Path(__file__).parent / "results" / f"rod_preconditioner_alpha{args.alpha:g}.json"
    header = {"benchmark": BENCHMARK, "machine": machine_name(), "platform": "CPU", "threads": 1, "runs": []}
    cases = [{"n": args.n, "alpha": args.alpha, "phi_start": args.phi, "seed": seed, "mode": mode,
              "pressure": args.pressure} for seed in args.seeds for mode in args.modes]
    run_cases(out, header, cases, case_key, run)


if __name__ == "__main__":
    main()
