"""Force evaluations per second of SpherocylinderForce on the Reference and CPU platforms.

Rods: alpha = l/d = 10, bidisperse 50:50 with d = 1 and 1.4 (the large rods 1.4 times
longer), uniformly random centres and isotropic random axes, overlaps and all, in a cubic
periodic box whose size gives phi = sum(V_sc)/V = 0.3 with V_sc of Eq. (1). The rods are
built with openmm_sc.add_rods (two constrained real particles and two virtual-site caps
per rod), as in production. One evaluation is Context.getState(getEnergy, getForces).

Usage: python benchmarks/bench_force.py [--seconds 4] [--sizes 1000 4000] [--output PATH]
"""

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import openmm

import openmm_sc

ALPHA = 10.0
PHI = 0.3
DIAMETERS = (1.0, 1.4)


def build(n, seed=2020):
    rng = np.random.default_rng(seed)
    diameters = np.where(np.arange(n) % 2 == 0, DIAMETERS[0], DIAMETERS[1])
    lengths = ALPHA * diameters
    side = (openmm_sc.spherocylinder_volume(lengths, diameters).sum() / PHI) ** (1 / 3)
    centres = rng.uniform(0, side, (n, 3))
    axes = rng.normal(size=(n, 3))
    system = openmm.System()
    force, positions = openmm_sc.add_rods(system, centres, axes, lengths, diameters)
    force.setUsesPeriodicBoundaryConditions(True)
    box = np.diag([side] * 3)
    system.setDefaultPeriodicBoxVectors(*[openmm.Vec3(*row) for row in box])
    return system, force, positions, side


def cpu_model():
    """platform.processor(), or the model name from /proc/cpuinfo where that is empty."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def time_platform(system, positions, name, seconds, repeats=3):
    """Evaluations per second in `repeats` timed runs of seconds/repeats each."""
    context = openmm.Context(
        system, openmm.VerletIntegrator(0.001), openmm.Platform.getPlatformByName(name)
    )
    context.setPositions(positions)
    context.computeVirtualSites()
    context.getState(getEnergy=True, getForces=True)  # warm up
    rates = []
    for _ in range(repeats):
        count, start = 0, time.perf_counter()
        while True:
            state = context.getState(getEnergy=True, getForces=True)
            count += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds / repeats and count >= 3:
                break
        rates.append(count / elapsed)
    energy = state.getPotentialEnergy().value_in_unit(openmm.unit.kilojoule_per_mole)
    threads = context.getPlatform().getPropertyValue(context, "Threads") if name == "CPU" else "1"
    return rates, energy, threads


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="timing per case (s)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000])
    parser.add_argument("--platforms", nargs="+", default=["Reference", "CPU"])
    parser.add_argument(
        "--output", type=Path, default=Path(__file__).resolve().parent / "results" / "force.json"
    )
    args = parser.parse_args()
    results = []
    for n in args.sizes:
        system, force, positions, side = build(n)
        box = [openmm.Vec3(side, 0, 0), openmm.Vec3(0, side, 0), openmm.Vec3(0, 0, side)]
        start = time.perf_counter()
        contacts = len(force.findContacts(positions, box)) // force.getContactColumns()
        find_seconds = time.perf_counter() - start
        for name in args.platforms:
            rates, energy, threads = time_platform(system, positions, name, args.seconds)
            rate = float(np.median(rates))
            results.append(
                {
                    "platform": name,
                    "threads": threads,
                    "n_rods": n,
                    "alpha": ALPHA,
                    "phi": PHI,
                    "box": side,
                    "contacts": contacts,
                    "z": 2 * contacts / n,
                    "energy": energy,
                    "evaluations_per_second": rate,
                    "evaluations_per_second_runs": rates,
                    "seconds_per_evaluation": 1 / rate,
                    "find_contacts_seconds": find_seconds,
                }
            )
    record = {
        "benchmark": "SpherocylinderForce evaluations (getState energy + forces), median of runs",
        "machine": {
            "processor": platform.processor(),
            "cpu_model": cpu_model(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "system": platform.platform(),
            "python": platform.python_version(),
            "openmm": openmm.version.version,
        },
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "results": results,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(record, indent=2) + "\n")
    print("| platform | threads | N | box | contacts | z | evals/s | ms/eval |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        print(
            f"| {r['platform']} | {r['threads']} | {r['n_rods']} | {r['box']:.2f} "
            f"| {r['contacts']} | {r['z']:.2f} | {r['evaluations_per_second']:.1f} "
            f"| {1e3 * r['seconds_per_evaluation']:.2f} |"
        )
    print(f"\nwritten to {args.output}")


if __name__ == "__main__":
    main()
