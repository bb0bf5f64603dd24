"""``openmm-sc pack``: make one force-balanced packing and store it."""

import json

import numpy as np

from openmm_sc.cli.failures import EXIT_NOT_CONVERGED, EXIT_OK
from openmm_sc.cli.options import (
    add_packing_arguments,
    add_progress_argument,
    check_box_fits,
    compression_settings_from,
    relax_settings_from,
    show_progress,
)
from openmm_sc.io.store import check_writable, open_file, packing_name, plain_value, write_packing
from openmm_sc.protocols.compression import PRESSURE_METHODS, random_packing
from openmm_sc.protocols.quench import UNJAMMED_PRESSURE, mark_quench

# The parameters that change the packing ``pack`` makes, stored as JSON in its ``pack_parameters`` attribute.
PACK_PARAMETERS = ("n", "alpha", "phi", "seed", "pressure", "pressure_method", "pressure_tolerance", "box_lengths",
                   "allow_small_box", "method", "criterion", "force_tolerance", "torque_tolerance", "max_steps",
                   "max_time", "platform", "precision", "polish", "preconditioner")

NAME = "pack"
HELP = "make a random packing at (alpha, phi) or at a pressure, relax it, write it to HDF5"


def add_arguments(parser):
    """Options of ``pack``."""
    parser.add_argument("--n", type=int, required=True, help="number of rods")
    parser.add_argument("--alpha", type=float, required=True, help="aspect ratio l/d")
    parser.add_argument("--phi", type=float, required=True, help="volume fraction (the start, with --pressure)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--out", required=True, help="HDF5 file to write (added to if it exists; a packing of the "
                        "same name is replaced only with --overwrite)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a packing of the same name, with its analysis and moduli")
    parser.add_argument("--name", help="packing name in the file (default from the state point)")
    parser.add_argument("--pressure", type=float, help="target pressure p (k_n/d); tunes phi")
    parser.add_argument("--pressure-method", choices=PRESSURE_METHODS, default=None,
                        help="route to the target pressure (default: enthalpy with rigid-lbfgs, as the sweep; "
                             "bisection with FIRE)")
    add_packing_arguments(parser)
    parser.add_argument("--max-time", type=float, help="wall-time limit per minimisation (s)")
    add_progress_argument(parser)


def default_name(args):
    """A packing name from the state point (:func:`openmm_sc.io.store.packing_name`, as the sweep names it)."""
    return packing_name(args.alpha, args.n, args.seed, phi=args.phi, pressure=args.pressure)


def pack_parameters(args):
    """The parameters of this packing (:data:`PACK_PARAMETERS`), with ``phi`` the start's volume fraction.

    ``preconditioner`` is the one that runs (:attr:`~openmm_sc.relax.settings.RelaxSettings.effective_preconditioner`).
    """
    parameters = {key: getattr(args, key) for key in PACK_PARAMETERS}
    parameters["preconditioner"] = relax_settings_from(args).effective_preconditioner
    return parameters


def _described(parameters):
    ordered = [key for key in PACK_PARAMETERS if key in parameters] + sorted(set(parameters) - set(PACK_PARAMETERS))
    return ", ".join(f"{key} = {parameters[key]}" for key in ordered)


def _differences(stored, requested):
    differ = [f"{key} {stored.get(key)} -> {value}" for key, value in requested.items()
              if key in stored and stored[key] != value]
    return "differing: " + ", ".join(differ) if differ else "the same parameters"


def _stored_parameters(attributes):
    """What a stored packing was made with: its ``pack_parameters``, else what its attributes say."""
    if "pack_parameters" in attributes:
        return json.loads(attributes["pack_parameters"])
    known = {"n": "n", "alpha": "alpha", "phi": "phi_start", "seed": "seed", "pressure": "target_pressure",
             "pressure_method": "pressure_method", "method": "method", "platform": "platform"}
    return {key: attributes[stored] for key, stored in known.items() if stored in attributes}


def refuse_to_replace(path, name, requested):
    """Raise FileExistsError, naming both parameter sets, if ``path`` already holds packing ``name``."""
    try:
        with open_file(path) as h5:
            if f"packings/{name}" not in h5:
                return
            attributes = {key: plain_value(value) for key, value in h5[f"packings/{name}"].attrs.items()}
            groups = [group for group in ("analysis", "moduli") if group in h5[f"packings/{name}"]]
    except FileNotFoundError:
        return
    lost = f" and its {' and '.join(groups)}" if groups else ""
    stored = _stored_parameters(attributes)
    raise FileExistsError(f"{path} already holds packing {name}; this run would replace it{lost} "
                          f"({_differences(stored, requested)}): give --overwrite, or another --name or --out. "
                          f"Stored: {_described(stored)}. Requested: {_described(requested)}")


def run(args):
    """Make, store and summarise the packing; exit status 3 if it did not converge."""
    name = args.name or default_name(args)
    requested = pack_parameters(args)
    check_writable(args.out)
    if not args.overwrite:
        refuse_to_replace(args.out, name, requested)
    check_box_fits(args.n, args.alpha, args.phi, args.pressure, args)
    packing = random_packing(args.n, args.alpha, args.phi, args.seed, pressure=args.pressure,
                             relax=relax_settings_from(args, progress=show_progress(args)),
                             compression=compression_settings_from(args, args.pressure_method))
    packing.metadata.update(criterion=args.criterion, force_tolerance=args.force_tolerance,
                            torque_tolerance=args.torque_tolerance, box_lengths=args.box_lengths,
                            allow_small_box=args.allow_small_box, pressure_tolerance=args.pressure_tolerance,
                            max_steps=args.max_steps, pack_parameters=json.dumps(requested, sort_keys=True))
    if args.pressure is None:  # the quench: a random start at phi, minimised at fixed volume
        mark_quench(packing, args.method)
    write_packing(args.out, name, packing)
    meta = packing.metadata
    status = "converged" if meta["converged"] else "NOT CONVERGED"
    print(f"packing {name} -> {args.out}")
    print(f"  N = {packing.n}, alpha = {packing.alpha:g}, phi = {packing.phi:.6f}, p = {meta['pressure']:.6g}"
          + ("" if np.isnan(meta["target_pressure"]) else f" (target {meta['target_pressure']:g})"))
    print(f"  {status} ({meta['stop_reason']}) after {meta['steps']} steps in {meta['wall_time']:.1f} s; "
          f"E = {meta['energy']:.6g}, max force {meta['max_force']:.2e}, max torque {meta['max_torque']:.2e}")
    if meta.get("polish_platform", "none") != "none":
        print(f"  {polish_summary(meta)}")
    if meta.get("jammed") is False:
        print(f"  unjammed: the quench relaxed every overlap (residual p = {meta['residual_pressure']:.2g} <= "
              f"{UNJAMMED_PRESSURE:g}); p = 0 is stored; phi = {args.phi:g} lies below this start's jamming point")
    if meta["stop_reason"] == "min_volume":
        print("  the box reached the smallest the minimum image allows (2 (l + d)): use more rods")
    return EXIT_OK if meta["converged"] else EXIT_NOT_CONVERGED


def polish_summary(meta):
    """One line on the double-precision check and polish of a packing's (last) minimisation (its metadata)."""
    line = (f"checked in double precision on {meta['polish_platform']}: the {meta['precision']} run stopped "
            f"({meta['gpu_stop_reason']}) at {meta['max_force_before_polish']:.2e} / "
            f"{meta['max_torque_before_polish']:.2e} as it reads it, {meta['double_max_force_before_polish']:.2e} / "
            f"{meta['double_max_torque_before_polish']:.2e} in double")
    if meta["polish_runs"]:
        line += (f"; polished {meta['polish_runs']} of {meta['pressure_rounds'] + 1} minimisations "
                 f"({meta['polish_steps']} steps, {meta['polish_wall_time']:.1f} s)")
    return line + f"; its own residual at the result {meta['floor_max_force']:.2e} / {meta['floor_max_torque']:.2e}"
