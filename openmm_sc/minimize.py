"""The minimisation service: FIRE or L-BFGS to force balance, with honest reporting.

Convergence criteria (docs/model.md, "Minimisation and convergence criteria"):

- ``"residual"`` (default, the strict one): the largest net force on any rod
  is below ``force_tolerance`` and the largest torque below
  ``torque_tolerance`` (units ``k_n d`` and ``k_n d^2``);
- ``"paper"``: the relative energy change between two checks,
  ``|E - E_prev| / max(|E|, 1e-300)``, is below ``energy_tolerance`` (1e-6)
  and ``E_kin / N < kinetic_tolerance`` (1e-12), with N the number of rods.

A packing with no overlaps at all (``E / N < 1e-20``) meets either criterion
since its forces vanish. A run that stops on the step or time limit is
reported with ``converged = False``, never as success.
"""

import time
from dataclasses import asdict, dataclass

import numpy as np
import openmm

from openmm_sc.fire import FIREIntegrator
from openmm_sc.rods import rod_topology


@dataclass(frozen=True)
class MinimizationResult:
    """What a minimisation did.

    Attributes
    ----------
    converged : bool
        Whether the requested criterion was met.
    stop_reason : str
        ``"residual"``, ``"paper"``, ``"max_steps"``, ``"max_time"`` or ``"not_finite"``.
    steps : int
        Integrator steps (FIRE) or L-BFGS rounds times their iteration cap.
    energy : float
        Final potential energy (kJ/mol).
    max_force : float
        Largest net force on a rod (kJ/mol/nm).
    max_torque : float
        Largest torque on a rod about its centre (kJ/mol).
    kinetic_energy : float
        Final kinetic energy (kJ/mol).
    wall_time : float
        Seconds spent.
    method : str
        ``"fire"`` or ``"lbfgs"``.
    """

    converged: bool
    stop_reason: str
    steps: int
    energy: float
    max_force: float
    max_torque: float
    kinetic_energy: float
    wall_time: float
    method: str

    def as_dict(self):
        """The result as a plain dictionary (for HDF5 attributes and JSON)."""
        return asdict(self)


class MinimizationError(RuntimeError):
    """Raised by :func:`minimize` with ``raise_on_failure=True`` when it did not converge."""

    def __init__(self, result):
        super().__init__(
            f"minimize: did not converge ({result.stop_reason} after {result.steps} steps; "
            f"max force {result.max_force:.3g}, max torque {result.max_torque:.3g}, energy {result.energy:.6g})")
        self.result = result


def rod_residuals(state, topology):
    """Net force and torque on every rod from an OpenMM State.

    Parameters
    ----------
    state : openmm.State
        With positions and forces.
    topology : RodTopology
        From :func:`openmm_sc.rods.rod_topology`.

    Returns
    -------
    forces : numpy.ndarray, shape (N, 3)
        ``F_i = f_a + f_b`` over the rod's real particles (kJ/mol/nm).
    torques : numpy.ndarray, shape (N, 3)
        ``tau_i = sum (x_k - R_i) x f_k`` over the real particles (kJ/mol).
    """
    x = state.getPositions(asNumpy=True).value_in_unit(openmm.unit.nanometer)
    f = state.getForces(asNumpy=True).value_in_unit(openmm.unit.kilojoule_per_mole / openmm.unit.nanometer)
    a, b = topology.real1, topology.real2
    single = a == b
    fb = np.where(single[:, None], 0.0, f[b])
    net = f[a] + fb
    centre = 0.5 * (x[a] + x[b])
    torque = np.cross(x[a] - centre, f[a]) + np.cross(x[b] - centre, fb)
    return net, torque


@dataclass(frozen=True)
class ConvergenceCriteria:
    """Tolerances of :func:`minimize` (see the module docstring)."""

    criterion: str = "residual"
    force_tolerance: float = 1e-9
    torque_tolerance: float = 1e-9
    energy_tolerance: float = 1e-6
    kinetic_tolerance: float = 1e-12

    def __post_init__(self):
        if self.criterion not in ("residual", "paper"):
            raise ValueError(f"ConvergenceCriteria: criterion = {self.criterion!r}; use 'residual' or 'paper'")
        for name in ("force_tolerance", "torque_tolerance", "energy_tolerance", "kinetic_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ConvergenceCriteria: {name} = {getattr(self, name)} must be positive")


def _check(context, topology, criteria, previous_energy):
    state = context.getState(getEnergy=True, getPositions=True, getForces=True)
    energy = state.getPotentialEnergy().value_in_unit(openmm.unit.kilojoule_per_mole)
    kinetic = state.getKineticEnergy().value_in_unit(openmm.unit.kilojoule_per_mole)
    forces, torques = rod_residuals(state, topology)
    max_force = float(np.max(np.linalg.norm(forces, axis=1), initial=0.0))
    max_torque = float(np.max(np.linalg.norm(torques, axis=1), initial=0.0))
    n = max(topology.n_rods, 1)
    if not (np.isfinite(energy) and np.isfinite(max_force) and np.isfinite(max_torque)):
        return "not_finite", energy, kinetic, max_force, max_torque
    if criteria.criterion == "residual":
        if max_force < criteria.force_tolerance and max_torque < criteria.torque_tolerance:
            return "residual", energy, kinetic, max_force, max_torque
    elif previous_energy is not None:
        change = abs(energy - previous_energy) / max(abs(energy), 1e-300)
        if (change < criteria.energy_tolerance or energy / n < 1e-20) and kinetic / n < criteria.kinetic_tolerance:
            return "paper", energy, kinetic, max_force, max_torque
    return None, energy, kinetic, max_force, max_torque


def minimize(context, method="fire", criteria=None, max_steps=1_000_000, max_time=None, check_interval=200,
             progress=False, raise_on_failure=False):
    """Relax a rod packing to force balance.

    Parameters
    ----------
    context : openmm.Context
        A Context whose System holds a SpherocylinderForce. With
        ``method="fire"`` its integrator must be a :class:`FIREIntegrator`;
        its step size and mixing are restarted and the velocities zeroed.
    method : {"fire", "lbfgs"}
        FIRE on the Context's FIREIntegrator, or OpenMM's LocalEnergyMinimizer.
    criteria : ConvergenceCriteria, optional
        Tolerances; the strict residual criterion with 1e-9 by default.
    max_steps : int
        Step limit (FIRE steps; L-BFGS iterations).
    max_time : float, optional
        Wall-time limit (s).
    check_interval : int
        Steps between convergence checks.
    progress : bool
        Show a tqdm progress bar of the residual force.
    raise_on_failure : bool
        Raise :class:`MinimizationError` instead of returning a result with
        ``converged=False``.

    Returns
    -------
    MinimizationResult
    """
    criteria = ConvergenceCriteria() if criteria is None else criteria
    if method not in ("fire", "lbfgs"):
        raise ValueError(f"minimize: method = {method!r}; use 'fire' or 'lbfgs'")
    if not (isinstance(max_steps, int | np.integer) and max_steps > 0):
        raise ValueError(f"minimize: max_steps = {max_steps!r} must be a positive integer")
    topology = rod_topology(context.getSystem())
    start = time.perf_counter()
    if method == "fire":
        integrator = context.getIntegrator()
        if not isinstance(integrator, FIREIntegrator):
            raise TypeError("minimize: method='fire' needs a Context built with openmm_sc.FIREIntegrator")
        integrator.restart()
        context.setVelocities(np.zeros((context.getSystem().getNumParticles(), 3)))
    stepper = _fire_chunk if method == "fire" else _lbfgs_chunk
    bar = _progress_bar(progress, max_steps)
    steps, previous, reason = 0, None, None
    while True:
        reason, energy, kinetic, max_force, max_torque = _check(context, topology, criteria, previous)
        if bar is not None:
            bar.n = steps
            bar.set_postfix(energy=f"{energy:.3e}", force=f"{max_force:.2e}", torque=f"{max_torque:.2e}")
        if reason is None and steps >= max_steps:
            reason = "max_steps"
        if reason is None and max_time is not None and time.perf_counter() - start > max_time:
            reason = "max_time"
        if reason is not None:
            break
        previous = energy
        chunk = min(check_interval, max_steps - steps)
        steps += stepper(context, chunk, criteria)
    if bar is not None:
        bar.close()
    result = MinimizationResult(reason in ("residual", "paper"), reason, steps, energy, max_force, max_torque,
                                kinetic, time.perf_counter() - start, method)
    if raise_on_failure and not result.converged:
        raise MinimizationError(result)
    return result


def _fire_chunk(context, steps, criteria):
    context.getIntegrator().step(steps)
    return steps


def _lbfgs_chunk(context, steps, criteria):
    # OpenMM's tolerance is the root-mean-square force component; aim below the per-rod criterion.
    openmm.LocalEnergyMinimizer.minimize(context, 0.1 * criteria.force_tolerance, steps)
    return steps


def _progress_bar(enabled, total):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", desc="minimize")
