"""The paper's protocol: a quench at fixed volume, from a random start at the state point's volume fraction.

Heussinger's packings are made by minimising the energy of uniformly random
centres and isotropic axes at the target ``phi``, in a fixed box ("the
associated volume fractions are chosen to approach the jamming threshold";
the particles "do not move much during minimization"). :func:`quench` does
exactly that: :func:`openmm_sc.model.packing.random_rods` at ``phi``, then one
minimisation at fixed box. Its pressure is *measured*, not imposed; the
compression of :mod:`openmm_sc.protocols.compression` is the other protocol.

Minimisers (:data:`QUENCH_MINIMISERS`):

- ``"rigid-lbfgs"`` (the default): the rigid-body quasi-Newton method to the
  criterion ``both`` (residual and relative);
- ``"fire-paper"``: FIRE with the paper's stop rule (``criterion="paper"``:
  ``Delta E < 1e-6`` between checks and ``E_kin/N < 1e-12``), then, unless
  ``polish_basin=False``, the quasi-Newton method to ``both`` from where FIRE
  stopped: the force balance of the basin FIRE found. From the same start FIRE
  ends in another minimum than the quasi-Newton method (lower energy, fewer
  contacts), so the minimiser is part of the protocol.

A quench below jamming relaxes every overlap: the residual pressure is the
minimiser's rounding (about 1e-13 measured). Such a packing is *unjammed*:
``jammed = False`` and ``pressure = 0`` in its metadata, with the residual
kept as ``residual_pressure``. A packing counts as jammed when its pressure
exceeds :data:`UNJAMMED_PRESSURE` (1e-9 k_n/d, four decades under the lowest
pressure of the paper's Fig. 3 and four above the residual of a relaxed one).
"""

import numpy as np

from openmm_sc.model.packing import RodSimulation, random_rods
from openmm_sc.protocols.compression import CompressionSettings, check_state_point_fits
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.minimize import minimize
from openmm_sc.relax.settings import RelaxSettings

UNJAMMED_PRESSURE = 1e-9
QUENCH_MINIMISERS = ("rigid-lbfgs", "fire-paper")


def quench_relax_settings(minimiser="rigid-lbfgs", relax=None):
    """The relaxation of a quench: ``relax`` with the minimiser's method and criterion.

    Parameters
    ----------
    minimiser : {"rigid-lbfgs", "fire-paper"}
        See the module docstring.
    relax : RelaxSettings, optional
        Platform, limits and tolerances to keep; the defaults otherwise.

    Returns
    -------
    RelaxSettings
    """
    relax = RelaxSettings() if relax is None else relax
    if minimiser not in QUENCH_MINIMISERS:
        raise ValueError(f"quench: minimiser = {minimiser!r}; use one of {QUENCH_MINIMISERS}")
    criteria = relax.criteria
    if minimiser == "fire-paper":
        return relax.replace(method="fire", preconditioner=None, criteria=ConvergenceCriteria(
            "paper", criteria.force_tolerance, criteria.torque_tolerance))
    return relax.replace(method="rigid-lbfgs", criteria=ConvergenceCriteria(
        "both", criteria.force_tolerance, criteria.torque_tolerance))


def is_jammed(pressure):
    """Whether a quenched packing holds a pressure: ``p > UNJAMMED_PRESSURE`` (k_n/d)."""
    return bool(np.isfinite(pressure) and pressure > UNJAMMED_PRESSURE)


def mark_quench(packing, minimiser="rigid-lbfgs"):
    """Record a fixed-volume packing as a quench, in place: ``protocol``, ``minimiser``, ``jammed``, ``pressure``.

    ``pressure`` becomes 0 where the packing is unjammed (:func:`is_jammed`); the
    virial's value stays as ``residual_pressure``.

    Returns
    -------
    Packing
        The same packing.
    """
    residual = float(packing.metadata.get("pressure", np.nan))
    jammed = is_jammed(residual)
    packing.metadata.update(protocol="quench", minimiser=minimiser, jammed=jammed,
                            pressure=residual if jammed else 0.0, residual_pressure=residual)
    return packing


def quench(n, alpha, phi, seed, minimiser="rigid-lbfgs", relax=None, start=None, polish_basin=True):
    """Make a packing by the paper's protocol: a random start at ``phi``, minimised at fixed volume.

    Parameters
    ----------
    n, alpha, phi, seed
        Rods, aspect ratio ``l/d``, volume fraction and seed of the random
        start (:func:`openmm_sc.model.packing.random_rods`).
    minimiser : {"rigid-lbfgs", "fire-paper"}
        :data:`QUENCH_MINIMISERS`, see the module docstring.
    relax : RelaxSettings, optional
        Platform, tolerances and limits; the method and criterion come from ``minimiser``.
    start : CompressionSettings, optional
        The species' diameters and the box rule of the start (its defaults otherwise).
    polish_basin : bool
        With ``"fire-paper"``: minimise FIRE's end to the criterion ``both`` by
        the quasi-Newton method.

    Returns
    -------
    Packing
        ``metadata``: the minimisation's result (``converged``, ``stop_reason``,
        ``steps``, ``evaluations``, ``wall_time``, ``energy`` ...), ``protocol``
        (``"quench"``), ``minimiser``, ``phi``, ``jammed``, ``pressure`` (0
        when unjammed), ``residual_pressure`` (the virial's), and with a
        polished FIRE run ``fire_steps``, ``fire_energy``, ``fire_pressure``,
        ``fire_converged``.

    Raises
    ------
    BoxTooSmallError
        Before any work, when the box at ``phi`` breaks the box rule; it names the fewest rods that fit.
    ValueError
        For a bad state point or minimiser.
    """
    settings = quench_relax_settings(minimiser, relax)
    start = CompressionSettings() if start is None else start
    rules = (start.diameters, start.box_lengths, start.allow_small_box)
    if isinstance(n, int | np.integer) and n >= 2 and 0 < phi < 1 and np.isfinite(alpha) and alpha >= 0:
        check_state_point_fits(n, alpha, phi, None, *rules)
    sim = RodSimulation(random_rods(n, alpha, phi, seed, *rules), platform=settings.platform,
                        precision=settings.precision, fire_parameters=settings.fire_parameters)
    result = minimize(sim.context, settings)
    extra = {}
    if minimiser == "fire-paper" and polish_basin:
        extra = {"fire_steps": int(result.steps), "fire_energy": float(result.energy),
                 "fire_pressure": float(sim.pressure()), "fire_converged": bool(result.converged)}
        result = minimize(sim.context, quench_relax_settings("rigid-lbfgs", relax))
    metadata = {**result.as_dict(), **extra, "phi_start": float(phi), "target_pressure": np.nan,
                "pressure": float(sim.pressure()), "platform": settings.platform, "precision": sim.precision}
    return mark_quench(sim.packing(**metadata), minimiser)
