"""``openmm-sc pack``: make one force-balanced packing and store it."""

import numpy as np

from openmm_sc.minimize import ConvergenceCriteria
from openmm_sc.protocol import random_packing
from openmm_sc.store import write_packing

NAME = "pack"
HELP = "make a random packing at (alpha, phi) or at a pressure, relax it, write it to HDF5"


def add_arguments(parser):
    """Options of ``pack``."""
    parser.add_argument("--n", type=int, required=True, help="number of rods")
    parser.add_argument("--alpha", type=float, required=True, help="aspect ratio l/d")
    parser.add_argument("--phi", type=float, required=True, help="volume fraction (the start, with --pressure)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--out", required=True, help="HDF5 file to write (added to if it exists)")
    parser.add_argument("--name", help="packing name in the file (default from the state point)")
    parser.add_argument("--pressure", type=float, help="target pressure p (k_n/d); tunes phi")
    add_packing_arguments(parser)
    parser.add_argument("--progress", action="store_true", help="show a progress bar")


def add_packing_arguments(parser):
    """Options shared by every command that makes packings: box rule, pressure tolerance, platform, minimiser."""
    parser.add_argument("--pressure-tolerance", type=float, default=0.05, help="relative tolerance on p")
    parser.add_argument("--box-lengths", type=float, default=3.0, help="minimum box edge in rod lengths")
    parser.add_argument("--allow-small-box", action="store_true", help="relax the box rule to 2 (l + d)")
    parser.add_argument("--platform", default="Reference", help="OpenMM platform")
    parser.add_argument("--precision", choices=["single", "mixed", "double"], help="GPU precision")
    parser.add_argument("--method", choices=["rigid-lbfgs", "fire", "lbfgs"], default="rigid-lbfgs")
    parser.add_argument("--criterion", choices=["both", "residual", "relative", "paper"], default="both")
    parser.add_argument("--force-tolerance", type=float, default=1e-9, help="max net force per rod (k_n d)")
    parser.add_argument("--torque-tolerance", type=float, default=1e-9, help="max torque per rod (k_n d^2)")
    parser.add_argument("--max-steps", type=int, default=2_000_000, help="step limit per minimisation")


def default_name(args):
    """A packing name from the state point."""
    point = f"p{args.pressure:g}" if args.pressure is not None else f"phi{args.phi:g}"
    return f"alpha{args.alpha:g}_{point}_n{args.n}_seed{args.seed}"


def run(args):
    """Make, store and summarise the packing; exit status 2 if it did not converge."""
    criteria = ConvergenceCriteria(args.criterion, args.force_tolerance, args.torque_tolerance)
    packing = random_packing(args.n, args.alpha, args.phi, args.seed, box_lengths=args.box_lengths,
                             allow_small_box=args.allow_small_box, pressure=args.pressure,
                             pressure_tolerance=args.pressure_tolerance, method=args.method,
                             platform=args.platform, precision=args.precision, criteria=criteria,
                             max_steps=args.max_steps, progress=args.progress)
    name = args.name or default_name(args)
    write_packing(args.out, name, packing)
    meta = packing.metadata
    status = "converged" if meta["converged"] else "NOT CONVERGED"
    print(f"packing {name} -> {args.out}")
    print(f"  N = {packing.n}, alpha = {packing.alpha:g}, phi = {packing.phi:.6f}, p = {meta['pressure']:.6g}"
          + ("" if np.isnan(meta["target_pressure"]) else f" (target {meta['target_pressure']:g})"))
    print(f"  {status} ({meta['stop_reason']}) after {meta['steps']} steps in {meta['wall_time']:.1f} s; "
          f"E = {meta['energy']:.6g}, max force {meta['max_force']:.2e}, max torque {meta['max_torque']:.2e}")
    return 0 if meta["converged"] else 2
