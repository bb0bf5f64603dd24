"""Rod-steps per second of openmm-sc's FIRE next to LAMMPS on the same rods, measured in one run (issue 10).

The rods are ``random_rods(N, alpha, phi, seed=1)`` (bidisperse d = 1, 1.4, the
first case of ``bench_fire.py``) relaxed 300 FIRE steps on CPU, as in
``bench_fire.py``; both codes start from that configuration (at rest), take 10
steps, then ``--steps`` steps are timed. The potential energies at the start
and after the timing are recorded for both (the relaxed start has contacts; at
phi = 0.3 both relax towards zero energy). Each measurement runs in its own child process
and the kinds alternate over ``--rounds`` rounds; the fastest round of each
counts, so that both meet the same load on a shared machine.

- **openmm-sc**: ``RodSimulation(platform="CPU")`` (the compiled FIRE
  integrator), ``OPENMM_CPU_THREADS`` threads.
- **LAMMPS** (its PyPI wheel, ``pip install lammps``; BODY package): each rod a
  ``body rounded/polyhedron`` of 2 vertices at ``+-l/2`` along its axis with
  rounded diameter ``d``; ``pair_style body/rounded/polyhedron`` with harmonic
  normal contacts (``k_n = 1``, no attraction ``k_na = 0``, no friction, normal
  damping ``c_n``), ``fix nve/body`` (damped dynamics), one MPI rank and one
  thread.

rod-steps/s = N x steps / wall time. The ratio is openmm-sc's over LAMMPS's
from the same invocation.

Usage: python benchmarks/bench_lammps.py [--n 1000 --alpha 10 --phi 0.3] [--threads 1 2]
       [--lammps-python PATH] [--output benchmarks/results/lammps.json]
"""

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

OPENMM_CHILD = r"""
import json, sys, time
import numpy as np
import openmm_sc  # noqa: F401
from openmm_sc.packing import Packing, RodSimulation
start, steps, repeats = np.load(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
packing = Packing(start["centers"], start["axes"], start["lengths"], start["diameters"], start["box"],
                  float(start["alpha"]))
sim = RodSimulation(packing, platform="CPU")
energy = sim.state(energy=True).getPotentialEnergy()._value
sim.integrator.step(10)
best = float("inf")
for _ in range(repeats):
    begin = time.perf_counter()
    sim.integrator.step(steps)
    best = min(best, time.perf_counter() - begin)
print("RESULT " + json.dumps({"seconds": best, "integrator": type(sim.integrator).__name__,
                              "start_energy": energy,
                              "end_energy": sim.state(energy=True).getPotentialEnergy()._value}))
"""

LAMMPS_CHILD = r"""
import json, sys, time
from lammps import lammps
data, steps, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
dt, damping = float(sys.argv[4]), float(sys.argv[5])
lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
for line in ("units lj", "dimension 3", "boundary p p p", "atom_style body rounded/polyhedron 1 2",
             "atom_modify map array", f"read_data {data}",
             f"pair_style body/rounded/polyhedron {damping} 0.0 0.0 0.0 0.0", "pair_coeff * * 1.0 0.0",
             "comm_modify vel yes", "neighbor 0.3 bin", "neigh_modify every 1 delay 0 check yes",
             f"timestep {dt}", "fix 1 all nve/body", "thermo_modify norm no", "run 0"):
    lmp.command(line)
start_energy = lmp.get_thermo("pe")
lmp.command("run 10")
best = float("inf")
for _ in range(repeats):
    start = time.perf_counter()
    lmp.command(f"run {steps} pre no post no")
    best = min(best, time.perf_counter() - start)
print("RESULT " + json.dumps({"seconds": best, "version": lmp.version(), "start_energy": start_energy,
                              "atoms": lmp.get_natoms(), "end_energy": lmp.get_thermo("pe")}))
"""


def relaxed_start(args):
    """The random start relaxed 300 FIRE steps (CPU platform), saved as ``.npz`` beside the output: its path."""
    import numpy as np

    from openmm_sc.packing import RodSimulation, random_rods

    sim = RodSimulation(random_rods(args.n, args.alpha, args.phi, 1, allow_small_box=True), platform="CPU")
    sim.integrator.step(300)
    packing = sim.packing()
    path = Path(args.output).with_suffix(".start.npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, centers=packing.centers, axes=packing.axes, lengths=packing.lengths,
             diameters=packing.diameters, box=packing.box, alpha=packing.alpha)
    return path


def lammps_data(start, path):
    """Write the rods of ``start`` (:func:`relaxed_start`) as a LAMMPS data file of 2-vertex bodies (unit mass)."""
    import numpy as np

    rods = np.load(start)
    centers, axes, lengths, diameters, box = (rods[key] for key in ("centers", "axes", "lengths", "diameters", "box"))
    n = len(lengths)
    lines = ["LAMMPS data file: openmm-sc rods as 2-vertex rounded/polyhedron bodies", "",
             f"{n} atoms", f"{n} bodies", "1 atom types", ""]
    if np.count_nonzero(box - np.diag(np.diag(box))):
        raise ValueError(f"lammps_data: box = {box.tolist()!r} must be rectangular")
    for axis, name in enumerate("xyz"):
        lines.append(f"0 {float(box[axis, axis])!r} {name}lo {name}hi")
    lines += ["", "Atoms", ""]
    wrapped = np.mod(centers, np.diag(box))
    lines += [f"{k + 1} 1 1 1.0 {float(x)!r} {float(y)!r} {float(z)!r}" for k, (x, y, z) in enumerate(wrapped)]
    lines += ["", "Bodies", ""]
    for k in range(n):
        u, half, d = axes[k], 0.5 * lengths[k], diameters[k]
        # a rod's inertia, with a sphere's about the axis so that the tensor is positive definite
        inertia = (4 * half**2 / 12) * (np.eye(3) - np.outer(u, u)) + (d**2 / 10) * np.eye(3)
        lines += [f"{k + 1} 3 13", "2 1 0",
                  " ".join(repr(float(v)) for v in (inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                                    inertia[0, 1], inertia[0, 2], inertia[1, 2])),
                  " ".join(repr(float(v)) for v in half * u), " ".join(repr(float(v)) for v in -half * u),
                  repr(float(d))]
    Path(path).write_text("\n".join(lines) + "\n")


def child(python, code, *arguments, threads=1):
    """Run ``code`` in a fresh ``python`` with ``threads`` threads; its RESULT dictionary."""
    environment = dict(os.environ, OPENMM_CPU_THREADS=str(threads), OMP_NUM_THREADS="1",
                       OPENBLAS_NUM_THREADS="1")
    done = subprocess.run([python, "-c", code, *map(str, arguments)], capture_output=True, text=True,
                          env=environment, check=False)
    if done.returncode:
        raise RuntimeError(f"child failed ({done.returncode}): {done.stderr[-2000:]}")
    line = [text for text in done.stdout.splitlines() if text.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--alpha", type=float, default=10.0)
    parser.add_argument("--phi", type=float, default=0.3)
    parser.add_argument("--steps", type=int, default=200, help="steps per timed batch")
    parser.add_argument("--repeats", type=int, default=3, help="timed batches per child; the fastest counts")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of children")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="openmm-sc CPU threads")
    parser.add_argument("--lammps-python", default=sys.executable, help="a Python with the lammps module")
    parser.add_argument("--timestep", type=float, default=0.01, help="LAMMPS dt (LJ units, m = k_n = 1)")
    parser.add_argument("--damping", type=float, default=0.5, help="LAMMPS normal damping c_n")
    parser.add_argument("--output", default=str(Path(__file__).parent / "results" / "lammps.json"))
    args = parser.parse_args()

    start = relaxed_start(args)
    data = start.with_suffix(".data")
    lammps_data(start, data)
    best, energies = {}, {}
    for _ in range(args.rounds):
        for threads in args.threads:
            result = child(sys.executable, OPENMM_CHILD, start, args.steps, args.repeats, threads=threads)
            name = f"openmm-sc CPU-{threads}"
            best[name] = min(best.get(name, float("inf")), result["seconds"])
            energies.update(openmm_sc_start=result["start_energy"], openmm_sc_end=result["end_energy"])
        result = child(args.lammps_python, LAMMPS_CHILD, data, args.steps, args.repeats, args.timestep, args.damping)
        best["LAMMPS 1 core"] = min(best.get("LAMMPS 1 core", float("inf")), result["seconds"])
        version = result["version"]
        if result["atoms"] != args.n:
            raise RuntimeError(f"LAMMPS lost rods: {result['atoms']} of {args.n} left")
        energies.update(lammps_start=result["start_energy"], lammps_end=result["end_energy"])
    data.unlink()
    start.unlink()
    rates = {name: args.n * args.steps / seconds for name, seconds in best.items()}
    rows = [{"code": name, "seconds_per_step": best[name] / args.steps, "rod_steps_per_s": rate,
             "ratio_to_lammps": rate / rates["LAMMPS 1 core"]} for name, rate in rates.items()]
    record = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                          "load_average": os.getloadavg()},
              "case": {"n": args.n, "alpha": args.alpha, "phi": args.phi, "seed": 1, "steps": args.steps,
                       "repeats": args.repeats, "rounds": args.rounds},
              "lammps": {"version": version, "timestep": args.timestep, "damping": args.damping},
              "energies": energies, "rows": rows}
    Path(args.output).write_text(json.dumps(record, indent=2) + "\n")
    print(f"N = {args.n}, alpha = {args.alpha}, phi = {args.phi}; LAMMPS {version}; energies {energies}")
    print("| code | ms per step | rod-steps/s | ratio to LAMMPS |\n|---|---|---|---|")
    for row in rows:
        print(f"| {row['code']} | {1e3 * row['seconds_per_step']:.3f} | {row['rod_steps_per_s']:.3g} | "
              f"{row['ratio_to_lammps']:.2f} |")


if __name__ == "__main__":
    main()
