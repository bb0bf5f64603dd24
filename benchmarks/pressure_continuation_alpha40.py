"""Pressure continuation near jamming at alpha = 40: the one-stage enthalpy minimisation against ladders of enthalpy
minimisations that hand each converged packing on as the next start, on the same random starts.

The case is the packing command ``openmm-sc pack --n 2944 --alpha 40 --phi 0.0923 --pressure 1e-5
--allow-small-box --seed S --platform CPU`` (rigid-lbfgs, criterion ``both`` unchanged), seeds 3, 4 and 5; the
routes are ``random_packing``'s ``pressure_method="enthalpy"`` (the default) and ``"ladder"`` with the rungs named
below. Each finished run is appended to the JSON at once and skipped when the script runs again, so it resumes
after an interruption (a run cut off midway starts again). CPU platform, one thread (``OPENMM_CPU_THREADS=1``);
``cpu_time`` is the process's CPU time of the run, ``wall_time`` the minimiser's own.

    OPENMM_CPU_THREADS=1 .venv/bin/python benchmarks/pressure_continuation_alpha40.py [--seeds 3 4 5]
        [--routes enthalpy ladder-1e-4] [--out FILE]
"""

import os

os.environ.setdefault("OPENMM_CPU_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from resumable import run_cases  # noqa: E402

from openmm_sc.protocols.compression import CompressionSettings, random_packing  # noqa: E402
from openmm_sc.relax.criteria import ConvergenceCriteria  # noqa: E402
from openmm_sc.relax.settings import RelaxSettings  # noqa: E402

MACHINE = "2-core AMD EPYC development machine"
N, ALPHA, PHI, PRESSURE = 2944, 40.0, 0.0923, 1e-5
# Route name: (pressure_method, ladder rungs before the target).
ROUTES = {
    "enthalpy": ("enthalpy", None),
    "ladder-1e-4": ("ladder", (1e-4,)),
    "ladder-1e-3-1e-4": ("ladder", (1e-3, 1e-4)),
}
KEYS = ("converged", "stop_reason", "steps", "evaluations", "stage_evaluations", "pressure", "phi", "energy",
        "max_force", "max_torque", "relative_residual", "wall_time", "pressure_stages")


def run(seed, route):
    """One packing; the metadata the comparison needs and the CPU time."""
    method, rungs = ROUTES[route]
    relax = RelaxSettings(criteria=ConvergenceCriteria("both"), platform="CPU")
    compression = CompressionSettings(allow_small_box=True, pressure_method=method, ladder_pressures=rungs)
    start = time.process_time()
    packing = random_packing(N, ALPHA, PHI, seed, pressure=PRESSURE, relax=relax, compression=compression)
    cpu = time.process_time() - start
    meta = packing.metadata
    row = {"seed": seed, "route": route, "cpu_time": cpu}
    for key in KEYS:
        value = meta.get(key)
        row[key] = value.item() if hasattr(value, "item") else value
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--routes", nargs="+", default=["enthalpy", "ladder-1e-4"], choices=sorted(ROUTES))
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "pressure_continuation_alpha40.json"))
    args = parser.parse_args()
    header = {
        "benchmark": "pressure continuation near jamming: one enthalpy stage vs ladders, same random starts",
        "machine": MACHINE, "platform": "CPU", "threads": 1, "n": N, "alpha": ALPHA, "phi_start": PHI,
        "target_pressure": PRESSURE, "criterion": "both", "routes": {k: list(v[1] or ()) for k, v in ROUTES.items()},
        "runs": []}
    cases = [{"seed": seed, "route": route} for seed in args.seeds for route in args.routes]
    run_cases(args.out, header, cases, lambda row: (row["seed"], row["route"]),
              lambda case: run(case["seed"], case["route"]))


if __name__ == "__main__":
    main()
