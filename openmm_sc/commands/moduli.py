"""``openmm-sc moduli``: bulk and shear moduli of stored packings by quasi-static strain steps."""

from openmm_sc.minimize import ConvergenceCriteria
from openmm_sc.moduli import bulk_modulus, shear_modulus, write_moduli
from openmm_sc.store import packing_names, read_packing

NAME = "moduli"
HELP = ("bulk modulus K (compression steps, p = p_0 + K gamma) and shear modulus mu (affine shear, "
        "sigma = -P_xy = sigma_0 + mu gamma) of packings; writes /packings/<name>/moduli/{bulk,shear}")


def add_arguments(parser):
    """Options of ``moduli``."""
    parser.add_argument("file", help="HDF5 file of packings")
    parser.add_argument("--name", action="append", help="packing (repeatable; all packings by default)")
    parser.add_argument("--bulk", action="store_true", help="compute K (default: both when neither is given)")
    parser.add_argument("--shear", action="store_true", help="compute mu (default: both when neither is given)")
    parser.add_argument("--strain-step", type=float, default=1e-5, help="strain per step d gamma (default 1e-5)")
    parser.add_argument("--steps", type=int, default=8, help="number of steps; the fit has steps + 1 points")
    parser.add_argument("--platform", default="Reference", help="OpenMM platform")
    parser.add_argument("--precision", choices=["single", "mixed", "double"], help="GPU precision")
    parser.add_argument("--method", choices=["rigid-lbfgs", "fire", "lbfgs"], default="rigid-lbfgs")
    parser.add_argument("--force-tolerance", type=float, default=1e-9, help="max net force per rod (k_n d)")
    parser.add_argument("--torque-tolerance", type=float, default=1e-9, help="max torque per rod (k_n d^2)")
    parser.add_argument("--max-steps", type=int, default=500_000, help="step limit per minimisation")


def _line(name, result, symbol):
    flags = []
    if not result.converged:
        flags.append("NOT CONVERGED")
    if result.contacts_changed:
        flags.append(f"contacts changed (+{result.contacts_gained} -{result.contacts_lost})")
    if not result.linear:
        flags.append("NOT LINEAR")
    return (f"{name:<32} {symbol:>3} {result.modulus:>12.5e} {result.modulus_error:>10.2e} "
            f"{result.modulus_side:>12.5e} {result.modulus_end:>12.5e} {result.intercept:>12.5e} "
            f"{result.relative_residual:>9.2e} {result.n_points:>3d}  {', '.join(flags) or 'ok'}")


def run(args):
    """Compute, store and print the moduli; exit status 2 if a minimisation did not converge."""
    names = args.name or packing_names(args.file)
    if not names:
        raise KeyError(f"{args.file} holds no packings")
    do_bulk, do_shear = (args.bulk, args.shear) if (args.bulk or args.shear) else (True, True)
    criteria = ConvergenceCriteria("residual", args.force_tolerance, args.torque_tolerance)
    options = dict(strain_step=args.strain_step, steps=args.steps, platform=args.platform, criteria=criteria,
                   max_steps=args.max_steps, method=args.method, precision=args.precision)
    print(f"{'name':<32} {'':>3} {'modulus':>12} {'error':>10} {'side':>12} {'end':>12} {'stress_0':>12} "
          f"{'rel.res.':>9} {'pts':>3}  flags")
    status = 0
    for name in names:
        packing = read_packing(args.file, name)
        bulk = bulk_modulus(packing, **options) if do_bulk else None
        shear = shear_modulus(packing, **options) if do_shear else None
        write_moduli(args.file, name, bulk=bulk, shear=shear)
        for result, symbol in ((bulk, "K"), (shear, "mu")):
            if result is not None:
                print(_line(name, result, symbol))
                if not result.converged:
                    status = 2
    return status
