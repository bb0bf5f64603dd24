"""FIRE against L-BFGS: wall time and steps to the same residual force, from the same random starts.

Cases (issue 3): alpha = 10 at a jamming phi (N = 1000, 4000) and alpha = 3, phi = 0.66 (N = 300, 1000),
the box rule relaxed where N is too small for 3 rod lengths. Each minimisation is capped in wall time
(``--max-time``); a capped run is reported with converged = false and its residuals. For L-BFGS,
``steps`` is the sum of the iteration caps of its rounds (OpenMM does not report iterations used).

    .venv/bin/python benchmarks/bench_minimize.py [--cases small|all] [--max-time 600] [--methods fire lbfgs]
        [--out FILE]
"""

import argparse
import datetime
import json
import os
import platform
from pathlib import Path

import openmm

from openmm_sc.minimize import ConvergenceCriteria, minimize
from openmm_sc.packing import RodSimulation, random_rods

CASES = {
    "small": [(300, 3.0, 0.66), (1000, 3.0, 0.66)],
    "alpha10": [(1000, 10.0, 0.45)],
    "alpha10-large": [(4000, 10.0, 0.45)],
    "all": [(300, 3.0, 0.66), (1000, 3.0, 0.66), (1000, 10.0, 0.45), (4000, 10.0, 0.45)],
}


def machine():
    model = ""
    if os.path.exists("/proc/cpuinfo"):
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {"cpu_model": model, "cpu_count": os.cpu_count(), "system": platform.platform(),
            "openmm": openmm.__version__}


def run_case(n, alpha, phi, method, max_time, tolerance, seed=1):
    start = random_rods(n, alpha, phi, seed=seed, allow_small_box=True)
    sim = RodSimulation(start, platform="Reference")  # L-BFGS ignores the Context's FIREIntegrator
    criteria = ConvergenceCriteria(force_tolerance=tolerance, torque_tolerance=tolerance)
    result = minimize(sim.context, method=method, criteria=criteria, max_steps=10**8, max_time=max_time,
                      check_interval=1000 if method == "fire" else 500)
    contacts = sim.contacts()
    return {"n": n, "alpha": alpha, "phi": phi, "seed": seed, "method": method, **result.as_dict(),
            "z": 2 * len(contacts) / n, "pressure": sim.pressure(), "box": float(start.box[0, 0])}


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", choices=sorted(CASES), default="small")
    parser.add_argument("--max-time", type=float, default=600.0, help="wall-time cap per minimisation (s)")
    parser.add_argument("--tolerance", type=float, default=1e-9, help="residual force and torque per rod")
    parser.add_argument("--methods", nargs="+", choices=("fire", "lbfgs"), default=["fire", "lbfgs"])
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "minimize.json"))
    args = parser.parse_args()
    rows = []
    for n, alpha, phi in CASES[args.cases]:
        for method in args.methods:
            row = run_case(n, alpha, phi, method, args.max_time, args.tolerance)
            rows.append(row)
            print(f"N={n:5d} alpha={alpha:4g} phi={phi:.2f} {method:5s} converged={row['converged']!s:5s} "
                  f"steps={row['steps']:7d} time={row['wall_time']:7.1f}s max_force={row['max_force']:.2e} "
                  f"max_torque={row['max_torque']:.2e} z={row['z']:.2f}", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w") as handle:
        json.dump({"benchmark": "FIRE vs L-BFGS to the same residual", "machine": machine(),
                   "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   "max_time": args.max_time, "tolerance": args.tolerance, "results": rows}, handle, indent=2)
    print("| N | alpha | phi | method | converged | steps | wall time (s) | max force | max torque |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['n']} | {row['alpha']:g} | {row['phi']:.2f} | {row['method']} | {row['converged']} | "
              f"{row['steps']} | {row['wall_time']:.1f} | {row['max_force']:.1e} | {row['max_torque']:.1e} |")


if __name__ == "__main__":
    main()
