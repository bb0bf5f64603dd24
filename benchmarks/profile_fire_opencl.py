"""Where an OpenCL FIRE step's time goes (issue 10): a breakdown per case.

For each case (random start, seed 1, relaxed ``--relax-steps`` FIRE steps) on one
platform it measures, back to back in one process:

- ``force_energy_s``: ``getState(getForces=True, getEnergy=True)`` with the
  positions unchanged (no neighbour-list rebuild);
- ``rebuild_eval_s``: the same after ``setPositions`` with every rod shifted by
  one rigid translation (the pairs are the same, every cap has moved more than
  half the skin, so each evaluation rebuilds the list); ``setpos_eval_s`` is the
  same with the positions set to what they are (no rebuild), and the list
  rebuild costs ``rebuild_eval_s - setpos_eval_s``;
- ``fire_step_s`` and ``rebuilds_per_step`` (from
  ``SpherocylinderForce.getNeighborListStatistics``) over ``--steps`` steps;
- ``integrator_only_step_s``: a FIRE step on the same rods with the
  SpherocylinderForce removed from the System (the CustomIntegrator's own
  kernels, constraints and host round trips).

Writes JSON and prints a Markdown table.
"""

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import openmm

import openmm_sc
from openmm_sc.fire import FIREIntegrator
from openmm_sc.packing import random_rods

CASES = [(4000, 40.0, 0.075), (4000, 10.0, 0.3), (1000, 10.0, 0.3), (1000, 40.0, 0.035)]


def build(packing, platform, properties, with_force=True, skin=None):
    system = openmm.System()
    force, positions = openmm_sc.add_rods(system, packing.centers, packing.axes, packing.lengths, packing.diameters)
    force.setUsesPeriodicBoundaryConditions(True)
    if skin is not None:
        force.setKernelProperty("NeighborListSkin", str(skin))
    system.setDefaultPeriodicBoxVectors(*[openmm.Vec3(*row) for row in packing.box])
    if not with_force:
        for i in reversed(range(system.getNumForces())):
            if isinstance(system.getForce(i), openmm_sc.SpherocylinderForce) or \
                    system.getForce(i).__class__.__name__ == "SpherocylinderForce":
                system.removeForce(i)
    fire = FIREIntegrator()
    context = openmm.Context(system, fire, openmm.Platform.getPlatformByName(platform), properties)
    context.setPositions(positions)
    return system, force, fire, context


def fastest(function, calls, repeats):
    function()
    best = float("inf")
    cpu_best = float("inf")
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - start) / calls)
        cpu_best = min(cpu_best, (time.process_time() - cpu) / calls)
    return best, cpu_best


def profile(n, alpha, phi, platform, properties, args, skin=None):
    packing = random_rods(n, alpha, phi, seed=1, allow_small_box=True)
    system, force, fire, context = build(packing, platform, properties, skin=skin)
    fire.step(args.relax_steps)
    row = {"n": n, "alpha": alpha, "phi": phi, "platform": platform, "skin": skin,
           "load_before": os.getloadavg()}
    row["force_energy_s"], row["cpu_force_energy_s"] = fastest(
        lambda: context.getState(getForces=True, getEnergy=True), args.calls, args.repeats)
    state = context.getState(getPositions=True)
    x0 = np.array(state.getPositions(asNumpy=True).value_in_unit(openmm.unit.nanometer))
    shifted = x0 + np.array([0.7, 0.5, 0.3])  # more than half of any skin used here, a rigid shift
    flip = [0]

    def rebuild():
        flip[0] ^= 1
        context.setPositions(shifted if flip[0] else x0)
        context.getState(getForces=True, getEnergy=True)

    def same():
        context.setPositions(x0)
        context.getState(getForces=True, getEnergy=True)

    builds0 = force.getNeighborListStatistics(context)[0]
    row["rebuild_eval_s"], _ = fastest(rebuild, args.calls, args.repeats)
    row["rebuilds_in_rebuild_eval"] = force.getNeighborListStatistics(context)[0] - builds0
    row["rebuild_eval_calls"] = (args.calls * args.repeats + 1)
    builds0 = force.getNeighborListStatistics(context)[0]
    row["setpos_eval_s"], _ = fastest(same, args.calls, args.repeats)
    row["rebuilds_in_setpos_eval"] = force.getNeighborListStatistics(context)[0] - builds0
    row["rebuild_s"] = row["rebuild_eval_s"] - row["setpos_eval_s"]
    context.setPositions(x0)
    builds0 = force.getNeighborListStatistics(context)[0]
    start, cpu = time.perf_counter(), time.process_time()
    fire.step(args.steps)
    row["fire_step_s"] = (time.perf_counter() - start) / args.steps
    row["cpu_fire_step_s"] = (time.process_time() - cpu) / args.steps
    builds, growths, pairs = force.getNeighborListStatistics(context)
    row["rebuilds_per_step"] = (builds - builds0) / args.steps
    row["pairs"] = pairs
    del context, fire
    _, _, fire2, context2 = build(packing, platform, properties, with_force=False)
    context2.setPositions(x0)
    fire2.step(10)
    start, cpu = time.perf_counter(), time.process_time()
    fire2.step(args.steps)
    row["integrator_only_step_s"] = (time.perf_counter() - start) / args.steps
    row["cpu_integrator_only_step_s"] = (time.process_time() - cpu) / args.steps
    row["load_after"] = os.getloadavg()
    return row


def table(rows):
    lines = ["| N | alpha | phi | skin | F+E eval (ms) | list rebuild (ms) | rebuilds/step | integrator only (ms) | "
             "FIRE step (ms) | step/(F+E) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']} | {r['alpha']:g} | {r['phi']:g} | {r['skin'] if r['skin'] is not None else 'default'} | "
                     f"{r['force_energy_s'] * 1e3:.3g} | {r['rebuild_s'] * 1e3:.3g} | {r['rebuilds_per_step']:.3f} | "
                     f"{r['integrator_only_step_s'] * 1e3:.3g} | {r['fire_step_s'] * 1e3:.3g} | "
                     f"{r['fire_step_s'] / r['force_energy_s']:.2f} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=None)
    parser.add_argument("--platform", default="OpenCL")
    parser.add_argument("--cases", type=int, default=2, help="how many of CASES")
    parser.add_argument("--skins", type=float, nargs="*", default=[None])
    parser.add_argument("--relax-steps", dest="relax_steps", type=int, default=300)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--calls", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    properties = {"Precision": "mixed"} if args.platform in ("OpenCL", "CUDA") else {}
    rows = []
    for n, alpha, phi in CASES[:args.cases]:
        for skin in args.skins:
            row = profile(n, alpha, phi, args.platform, properties, args, skin)
            print(row, flush=True)
            rows.append(row)
    print(table(rows))
    if args.output:
        Path(args.output).write_text(json.dumps({"cpu": open("/proc/cpuinfo").read().split("model name")[1].split("\n")[0].strip(": \t"),
                                                 "cores": os.cpu_count(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
