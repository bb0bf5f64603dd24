"""Options shared by the subcommands: the minimiser, the packing rules, the progress bar.

Each ``add_*`` function adds one family of options to a parser; the matching
``*_from(args)`` turns the parsed options back into the objects the library
takes. To add an option to every command that minimises, add it to
:data:`MINIMIZER_OPTIONS` (and read it in :func:`relax_settings_from`).
"""

import argparse
import sys

import openmm

from openmm_sc.model.packing import BoxTooSmallError
from openmm_sc.protocols.compression import CompressionSettings, check_state_point_fits
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.settings import PRECONDITIONERS, RelaxSettings

MINIMIZER_METHODS = ["rigid-lbfgs", "fire", "lbfgs"]
CRITERIA = ["both", "residual", "relative", "paper"]
PRECISIONS = ["single", "mixed", "double"]



class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help that shows each option's default, unless it has none (None, False) or its help already says it."""

    def _get_help_string(self, action):
        text = action.help or ""
        unset = action.default is None or action.default is False or action.default is argparse.SUPPRESS
        if unset or "default" in text or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def available_platforms():
    """The names of the OpenMM platforms this installation can use."""
    return [openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())]


def platform_name(name):
    """An argparse type: ``name`` if it is an available OpenMM platform, else a usage error listing them."""
    available = available_platforms()
    if name not in available:
        raise argparse.ArgumentTypeError(f"no OpenMM platform {name!r} here; available: {', '.join(available)}")
    return name


def positive_float(text):
    """An argparse type: a finite number above zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


# (flags, argparse keywords): the options of every command that minimises.
MINIMIZER_OPTIONS = [
    (("--platform",), dict(default="Reference", type=platform_name, help="OpenMM platform")),
    (("--precision",), dict(choices=PRECISIONS, help="GPU precision")),
    (("--method",), dict(choices=MINIMIZER_METHODS, default="rigid-lbfgs", help="minimiser")),
    (("--preconditioner",), dict(choices=PRECONDITIONERS, default=None,
                                 help="rigid-lbfgs: the per-rod contact-stiffness blocks (rod-blocks, the default) or "
                                      "the scalar L-BFGS scaling alone (none); other methods take none")),
    (("--criterion",), dict(choices=CRITERIA, default="both",
                                   help="convergence criterion (both: the absolute residual and the one relative "
                                        "to the mean contact force)")),
    (("--force-tolerance",), dict(type=float, default=1e-9, help="max net force per rod (k_n d)")),
    (("--torque-tolerance",), dict(type=float, default=1e-9, help="max torque per rod (k_n d^2)")),
    (("--polish",), dict(action=argparse.BooleanOptionalAction, default=True,
                         help="on OpenCL/CUDA, finish a minimisation that stops at the platform's numerical floor "
                              "in double precision on the CPU (default: on; --no-polish reports such a stop as not "
                              "converged)")),
]


def add_minimizer_arguments(parser, max_steps):
    """Platform, precision, minimiser, criterion, tolerances and the step limit (default ``max_steps``)."""
    for flags, keywords in MINIMIZER_OPTIONS:
        parser.add_argument(*flags, **keywords)
    parser.add_argument("--max-steps", type=int, default=max_steps, help="step limit per minimisation")


def add_packing_arguments(parser, max_steps=2_000_000):
    """Options of every command that makes packings: box rule, pressure tolerance, and the minimiser's."""
    parser.add_argument("--pressure-tolerance", type=float, default=0.05, help="relative tolerance on p")
    parser.add_argument("--box-lengths", type=float, default=3.0, help="minimum box edge in rod lengths")
    parser.add_argument("--allow-small-box", action="store_true", help="relax the box rule to 2 (l + d)")
    add_minimizer_arguments(parser, max_steps)


def check_box_fits(n, alpha, phi, pressure, args):
    """Refuse, before any work, a state point whose box breaks the box rule; the message names the options.

    See :func:`openmm_sc.protocols.compression.check_state_point_fits`.

    Raises
    ------
    ValueError
        Naming ``--n`` and its value, the box, the rule and the fewest rods that fit. A state point out of range
        (``n < 2``, ``phi`` outside (0, 1), ``alpha`` negative, a pressure not above zero) is left to the
        library, which names it.
    """
    if not (n >= 2 and 0 < phi < 1 and 0 <= alpha < float("inf")) or (pressure is not None and not pressure > 0):
        return
    try:
        check_state_point_fits(n, alpha, phi, pressure, box_lengths=args.box_lengths,
                               allow_small_box=args.allow_small_box)
    except BoxTooSmallError as error:
        point = f"alpha = {alpha:g}, " + (f"p = {pressure:g} (from phi = {phi:g})" if pressure is not None
                                          else f"phi = {phi:g}")
        where = (f" at phi = {error.phi:.4g}, the least a packing at p = {pressure:g} ends at (the random-contact "
                 "phi at z = 8)" if pressure is not None and error.phi != phi else "")
        if error.minimum_image:
            rule = "2 (l + d), the minimum image"
        else:
            rule = f"--box-lengths {args.box_lengths:g} rod lengths (--allow-small-box relaxes it to 2 (l + d))"
        raise ValueError(f"--n {n} is too few rods for {point}: the box edge{where} would be {error.edge:.4g} d, "
                         f"below {error.required:.4g} d = {rule}; the fewest rods that fit are --n "
                         f"{error.fewest_rods}") from None


def criteria_from(args):
    """The :class:`~openmm_sc.relax.minimize.ConvergenceCriteria` of the parsed options."""
    return ConvergenceCriteria(args.criterion, args.force_tolerance, args.torque_tolerance)


def relax_settings_from(args, progress=False):
    """The :class:`~openmm_sc.relax.settings.RelaxSettings` of the parsed minimiser options (and ``--max-time``)."""
    return RelaxSettings(method=args.method, criteria=criteria_from(args), platform=args.platform,
                         precision=args.precision, max_steps=args.max_steps, max_time=getattr(args, "max_time", None),
                         polish=args.polish, progress=progress, preconditioner=args.preconditioner)


def compression_settings_from(args, pressure_method=None):
    """The :class:`~openmm_sc.protocols.compression.CompressionSettings` of the parsed packing options."""
    return CompressionSettings(box_lengths=args.box_lengths, allow_small_box=args.allow_small_box,
                               pressure_tolerance=args.pressure_tolerance, pressure_method=pressure_method)


def add_progress_argument(parser):
    """``--progress`` / ``--no-progress``; by default a bar only when stderr is a terminal (not when piped)."""
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="show a progress bar (default: only on a terminal)")


def show_progress(args):
    """Whether to show a progress bar: the option if given, else whether stderr is a terminal."""
    return sys.stderr.isatty() if args.progress is None else bool(args.progress)
