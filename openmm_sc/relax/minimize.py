"""The minimisation service: FIRE, L-BFGS or rigid-body L-BFGS to force balance, with honest reporting.

The criteria and the result are in :mod:`openmm_sc.relax.criteria`.

Double-precision check and polish (GPU platforms)
-------------------------------------------------
On OpenCL and CUDA the residual is only as good as the platform's arithmetic:
in mixed precision OpenMM rounds every particle's force to float, in single
precision the positions are float, and in mixed and double the forces are
64-bit fixed point (2^-32 kJ/mol/nm, so a residual below ~1e-10 reads as 0). A
minimisation there can stop short of the criterion at that floor, with
``"line_search"`` (rigid L-BFGS finds no descent step) or ``"stalled"``
(for ``stall_steps`` steps neither the residual, in units of its tolerance,
fell below 0.9 of its best nor the energy, or the enthalpy at a target
pressure, by more than 1e-12 of itself;
watched only where a polish may follow), or meet the
criterion only as the platform reads it. In either case :func:`minimize`, by
default on a GPU platform, copies the box and positions into a Context of the
same System on the CPU platform (Reference where the CPU platform is missing),
continues there with the same method to the same criterion (no step at all
when the configuration already meets it in double precision), copies the
result back into the GPU Context and reads the GPU's own residual at it
(``floor_max_force``, ``floor_max_torque``). ``converged``, ``max_force`` and
``max_torque`` are then measured in double precision, on the configuration
the GPU Context holds. ``polish=False`` switches this off: a stop at the
floor is then reported with ``converged = False`` and a converged result is
the GPU's own reading. A stop on the step or time limit is never polished.
"""

import time
from dataclasses import dataclass, replace

import numpy as np
import openmm

from openmm_sc._plugin import plugin_load_failures
from openmm_sc._progress import criterion_bar
from openmm_sc.integrators.fire import FIRE_INTEGRATORS
from openmm_sc.model.rods import rod_topology
from openmm_sc.relax.criteria import (
    CRITERIA,
    ConvergenceCriteria,
    MinimizationError,
    MinimizationResult,
    _check,
    check_start,
)
from openmm_sc.relax.rigid_lbfgs import minimize_rigid_lbfgs
from openmm_sc.relax.rod_preconditioner import RodPreconditioning
from openmm_sc.relax.settings import RelaxSettings

GPU_PLATFORMS = ("OpenCL", "CUDA", "HIP")
# Stop reasons of a minimisation that ended at its platform's numerical floor (a polish may finish it).
FLOOR_REASONS = ("line_search", "stalled")
# Steps (FIRE, L-BFGS) or iterations (rigid L-BFGS) without progress that make a stall, by method.
STALL_STEPS = {"fire": 20_000, "lbfgs": 20_000, "rigid-lbfgs": 2_000}


def minimize(context, settings=None, pressure=None, raise_on_failure=False, callback=None):
    """Relax a rod packing to force balance.

    Parameters
    ----------
    context : openmm.Context
        A Context whose System holds a SpherocylinderForce. With
        ``settings.method = "fire"`` its integrator must be a :class:`FIREIntegrator` or
        a :class:`~openmm_sc.integrators.fire.CompiledFIREIntegrator` (the same steps; what
        :class:`~openmm_sc.model.packing.RodSimulation` builds on Reference and CPU);
        its step size and mixing are restarted and the velocities zeroed.
    settings : RelaxSettings, optional
        The minimiser, criteria, limits, polish, progress bar, check interval
        and stall limit (:class:`~openmm_sc.relax.settings.RelaxSettings`; its
        defaults, rigid L-BFGS to the strict residual criterion, otherwise).
        Its ``platform``, ``precision`` and ``fire_parameters`` are those of
        Contexts built elsewhere: this one runs where it was made. With
        ``"fire"`` or ``"lbfgs"`` the convergence is checked every
        ``check_interval`` steps; the quasi-Newton method checks every
        iteration. ``polish`` checks the result in double precision on the
        CPU and finishes there when it falls short (see the module
        docstring): on OpenCL, CUDA and HIP Contexts only (CPU and Reference
        are double precision already), with the residual criteria (not
        ``"paper"``). ``stall_steps`` (default :data:`STALL_STEPS` of the
        method) are the steps (iterations) without progress (see
        :class:`StallWatch`) after which a minimisation that may be polished
        stops as ``"stalled"``; not watched otherwise. Rigid L-BFGS is then
        run in rounds of ``stall_steps`` iterations (its memory restarts
        between rounds) and compared at their ends.
    pressure : float, optional
        Minimise the enthalpy ``H = E + P V`` with the box volume as one more
        coordinate (``"rigid-lbfgs"`` only); the volume is then converged when
        ``|p - P| < volume_tolerance P``.
    raise_on_failure : bool
        Raise :class:`MinimizationError` instead of returning a result with
        ``converged=False``.
    callback : callable, optional
        Called after every convergence check of rigid L-BFGS (``"rigid-lbfgs"``
        only), see :func:`openmm_sc.relax.rigid_lbfgs.minimize_rigid_lbfgs`.

    Returns
    -------
    MinimizationResult
    """
    settings = RelaxSettings() if settings is None else settings
    if not isinstance(settings, RelaxSettings):
        raise TypeError(f"minimize: settings = {settings!r} must be a RelaxSettings")
    method, criteria = settings.method, settings.criteria
    if pressure is not None and method != "rigid-lbfgs":
        raise ValueError(f"minimize: pressure = {pressure!r} needs method='rigid-lbfgs', not {method!r}")
    if callback is not None and method != "rigid-lbfgs":
        raise TypeError(f"minimize: a callback is for method='rigid-lbfgs' only, not {method!r}")
    stall_steps = STALL_STEPS[method] if settings.stall_steps is None else settings.stall_steps
    check_start(context)
    polishing = settings.polish and needs_polish_platform(context)
    run = _MinimizationRun(method, criteria, settings.max_steps, settings.max_time, settings.check_interval,
                           settings.progress, pressure, _quasi_newton_options(settings, callback),
                           stall_steps if polishing else None)
    result = run.on(context)
    if polishing and criteria.criterion != "paper" and (result.converged or result.stop_reason in FLOOR_REASONS):
        result = polish_in_double(context, result, run)
    if raise_on_failure and not result.converged:
        raise MinimizationError(result)
    return result


def _quasi_newton_options(settings, callback):
    """The keywords of :func:`minimize_rigid_lbfgs` that the settings and the callback set."""
    options = {} if callback is None else {"callback": callback}
    if settings.effective_preconditioner == "rod-blocks":
        options["preconditioner"] = RodPreconditioning()
    return options


@dataclass(frozen=True)
class _MinimizationRun:
    """One minimisation's settings, to run on a Context (the GPU's, then the polish's)."""

    method: str
    criteria: ConvergenceCriteria
    max_steps: int
    max_time: float | None
    check_interval: int
    progress: bool
    pressure: float | None
    qn_options: dict
    stall_steps: int | None

    def on(self, context, max_time=None, watch_stall=True):
        """Minimise ``context`` (within ``max_time`` s if given, else this run's limit; stalls watched if asked)."""
        max_time = self.max_time if max_time is None else max_time
        stall_steps = self.stall_steps if watch_stall else None
        if self.method == "rigid-lbfgs":
            return self._rigid_lbfgs_rounds(context, max_time, stall_steps)
        return _minimize_chunks(context, self.method, self.criteria, self.max_steps, max_time, self.check_interval,
                                self.progress, stall_steps)

    def _rigid_lbfgs_rounds(self, context, max_time, stall_steps):
        """Rigid L-BFGS in one call, or in rounds of ``stall_steps`` iterations that stop when they stall."""
        watch, rounds = StallWatch(None if stall_steps is None else 1), []
        while True:
            done = sum(r.steps for r in rounds)
            spent = sum(r.wall_time for r in rounds)
            cap = self.max_steps - done if stall_steps is None else min(stall_steps, self.max_steps - done)
            limit = None if max_time is None else max(max_time - spent, 0.0)
            result = minimize_rigid_lbfgs(context, self.criteria, cap, limit, pressure=self.pressure,
                                          progress=self.progress, **self.qn_options)
            rounds.append(result)
            if result.stop_reason != "max_steps" or done + result.steps >= self.max_steps:
                break
            if watch.stalled(tolerance_units(result, self.criteria), len(rounds), self._objective(context, result)):
                result = replace(result, stop_reason="stalled")
                break
        return replace(result, steps=sum(r.steps for r in rounds), evaluations=sum(r.evaluations for r in rounds),
                       wall_time=sum(r.wall_time for r in rounds))


    def _objective(self, context, result):
        """What the minimisation lowers: the energy, or the enthalpy ``E + P V`` at a target pressure."""
        if self.pressure is None:
            return result.energy
        box = context.getState().getPeriodicBoxVectors(asNumpy=True).value_in_unit(openmm.unit.nanometer)
        return result.energy + self.pressure * float(np.prod(np.diag(np.asarray(box))))


def needs_polish_platform(context):
    """Whether ``context`` runs on a GPU platform (OpenCL, CUDA, HIP), whose floor a polish may pass."""
    return context.getPlatform().getName() in GPU_PLATFORMS


def polish_platform_name():
    """The platform of the double-precision polish: ``"CPU"`` where the plugin runs on it, else ``"Reference"``."""
    names = {openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())}
    return "CPU" if "CPU" in names and "CPU" not in plugin_load_failures() else "Reference"


def _polish_integrator(integrator):
    """An integrator for the polish Context: a FIRE integrator like ``integrator``, else a plain Verlet one."""
    if isinstance(integrator, FIRE_INTEGRATORS):
        return type(integrator)(variant=integrator.variant, **integrator.parameters)
    return openmm.VerletIntegrator(0.001)


def copy_configuration(source, target):
    """Put ``source``'s box and positions into ``target``, place the cap sites again, zero the velocities.

    Parameters
    ----------
    source, target : openmm.Context
        Contexts of the same System (any platforms).
    """
    state = source.getState(getPositions=True)
    target.setPeriodicBoxVectors(*state.getPeriodicBoxVectors())
    target.setPositions(state.getPositions(asNumpy=True))
    target.computeVirtualSites()
    target.setVelocities(np.zeros((target.getSystem().getNumParticles(), 3)))


# The polish's minimiser. FIRE restarted on the CPU from a GPU FIRE configuration reset every ~14 steps and stopped
# at 6.9e-9 after 60,000 steps (OpenCL mixed, N = 300, alpha = 3; benchmarks/polish_floor.py), while the rigid-body
# quasi-Newton method finishes from the same configurations in tens of iterations.
POLISH_METHOD = "rigid-lbfgs"


def polish_in_double(context, first, run):
    """Check a GPU minimisation's result in double precision on the CPU and finish it there if it falls short.

    Parameters
    ----------
    context : openmm.Context
        The GPU Context, at the configuration where ``first`` stopped; left
        at the polished configuration (and box).
    first : MinimizationResult
        The minimisation on the GPU platform (converged as it reads it, or
        stopped at its floor).
    run : _MinimizationRun
        Its settings; the polish uses the same criterion, pressure and step
        limit, and what is left of the time limit, with the method
        :data:`POLISH_METHOD`.

    Returns
    -------
    MinimizationResult
        The outcome and residuals in double precision, with ``steps``,
        ``evaluations`` and ``wall_time`` summed over both stages and the
        ``polish_*`` fields set.
    """
    start = time.perf_counter()
    platform = polish_platform_name()
    double = openmm.Context(context.getSystem(), _polish_integrator(context.getIntegrator()),
                            openmm.Platform.getPlatformByName(platform))
    topology = rod_topology(context.getSystem())
    copy_configuration(context, double)
    handed = _check(double, topology, run.criteria, None, with_contacts=True)
    if first.converged and handed.reason is not None:  # it holds in double precision as it is
        del double
        return replace(first, max_force=handed.max_force, max_torque=handed.max_torque, energy=handed.energy,
                       mean_contact_force=handed.mean_contact_force, relative_residual=handed.relative_residual,
                       wall_time=first.wall_time + time.perf_counter() - start,
                       **_polish_fields(platform, first, handed, None, time.perf_counter() - start))
    _restore_constraints(double, context.getIntegrator().getConstraintTolerance())
    remaining = None if run.max_time is None else max(run.max_time - first.wall_time, 0.0)
    second = replace(run, method=POLISH_METHOD).on(double, max_time=remaining, watch_stall=False)
    copy_configuration(double, context)
    floor = _check(context, topology, run.criteria, None)
    held = _held_configuration_check(context, double, topology, run.criteria)
    del double
    converged, reason = second.converged, second.stop_reason
    if converged and held.reason is None:
        converged, reason = False, "position_rounding"
    wall = time.perf_counter() - start
    return MinimizationResult(
        converged, reason, first.steps + second.steps, held.energy, held.max_force, held.max_torque,
        second.kinetic_energy, first.wall_time + wall, first.method, first.evaluations + second.evaluations,
        held.mean_contact_force, held.relative_residual, second.target_pressure,
        **_polish_fields(platform, first, handed, second, wall, floor))


def _polish_fields(platform, first, handed, second, wall, floor=None):
    """The ``polish_*`` fields of a result: the GPU stage, the double check at the handover, the polish."""
    fields = dict(polish_platform=platform, polish_wall_time=wall, gpu_stop_reason=first.stop_reason,
                  max_force_before_polish=first.max_force, max_torque_before_polish=first.max_torque,
                  double_max_force_before_polish=handed.max_force, double_max_torque_before_polish=handed.max_torque,
                  floor_max_force=first.max_force if floor is None else floor.max_force,
                  floor_max_torque=first.max_torque if floor is None else floor.max_torque)
    if second is not None:
        fields.update(polished=second.steps > 0, polish_method=POLISH_METHOD, polish_steps=second.steps,
                      polish_evaluations=second.evaluations,
                      max_force_after_polish=second.max_force, max_torque_after_polish=second.max_torque)
    return fields


def _restore_constraints(context, tolerance):
    """Put the rods back at their constraint lengths (GPU constraints drift by ~1e-8 nm) before the polish.

    A FIRE start off the constraints is projected back by the first step, which
    raises the energy; the uphill guard then undoes the step, every step.
    """
    context.applyConstraints(tolerance)
    context.computeVirtualSites()


def _held_configuration_check(context, double, topology, criteria):
    """The residual, in double precision, of the configuration the GPU Context holds after the copy back.

    In single precision the GPU Context stores float positions, so the polished
    configuration comes back rounded; this is what a caller then reads and stores.
    """
    copy_configuration(context, double)
    return _check(double, topology, criteria, None, with_contacts=True)


def tolerance_units(check, criteria):
    """The residual of a check in units of its tolerance (``< 1`` meets the criterion); nan for ``"paper"``.

    ``"residual"``: ``max(max_force / force_tolerance, max_torque / torque_tolerance)``;
    ``"relative"``: ``relative_residual / relative_tolerance``; ``"both"``: the larger.
    """
    return criteria.residual_in_tolerances(check.max_force, check.max_torque, check.relative_residual)


class StallWatch:
    """Whether a minimisation has reached its floor: neither its residual nor its energy falls any more.

    Progress is a residual below ``factor`` times its best, or an energy
    below the one at the last progress by more than ``energy_drop |E|``. A
    stall is ``steps`` steps without progress. (Far from the floor, during a
    rearrangement, the largest residual may stay put for a long time while the
    energy still falls; at the floor neither moves beyond its rounding.)

    Parameters
    ----------
    steps : int or None
        Steps without progress that make a stall (None: never).
    factor : float
        A new best residual must be below ``factor`` times the old one.
    energy_drop : float
        Relative energy decrease that counts as progress.
    """

    def __init__(self, steps, factor=0.9, energy_drop=1e-12):
        self.steps, self.factor, self.energy_drop = steps, factor, energy_drop
        self.best, self.best_step, self.energy = float("inf"), 0, float("inf")

    def stalled(self, value, step, energy=float("nan")):
        """Record the residual ``value`` (nan is ignored) and ``energy`` at ``step``; True once it has stalled."""
        if self.steps is None or not np.isfinite(value):
            return False
        if value < self.factor * self.best or energy < self.energy - self.energy_drop * abs(energy):
            self.best_step, self.energy = step, min(energy, self.energy) if np.isfinite(energy) else self.energy
            self.best = min(value, self.best)
        return step - self.best_step >= self.steps


def _minimize_chunks(context, method, criteria, max_steps, max_time, check_interval, progress, stall_steps=None):
    """FIRE or OpenMM's L-BFGS in chunks of ``check_interval`` steps, checking in between."""
    topology = rod_topology(context.getSystem())
    start = time.perf_counter()
    if method == "fire":
        integrator = context.getIntegrator()
        if not isinstance(integrator, FIRE_INTEGRATORS):
            raise TypeError("minimize: method='fire' needs a Context built with openmm_sc.FIREIntegrator "
                            "or openmm_sc.CompiledFIREIntegrator")
        integrator.restart()
        context.setVelocities(np.zeros((context.getSystem().getNumParticles(), 3)))
    stepper = _fire_chunk if method == "fire" else _lbfgs_chunk
    bar = criterion_bar(progress, "minimize")
    steps, previous = 0, None
    watch = StallWatch(stall_steps)
    while True:
        check = _check(context, topology, criteria, previous)
        reason = check.reason
        if reason is None and watch.stalled(tolerance_units(check, criteria), steps, check.energy):
            reason = "stalled"
        if bar is not None:
            bar.show(tolerance_units(check, criteria), steps, energy=f"{check.energy:.3e}",
                     force=f"{check.max_force:.2e}", torque=f"{check.max_torque:.2e}")
        if reason is None and steps >= max_steps:
            reason = "max_steps"
        if reason is None and max_time is not None and time.perf_counter() - start > max_time:
            reason = "max_time"
        if reason is not None:
            break
        previous = check.energy
        chunk = min(check_interval, max_steps - steps)
        steps += stepper(context, chunk, criteria)
    if bar is not None:
        bar.close(met=reason == criteria.criterion)
    if np.isnan(check.mean_contact_force) and reason != "not_finite":
        check = _check(context, topology, criteria, None, with_contacts=True)
    return MinimizationResult(reason in CRITERIA, reason, steps, check.energy, check.max_force, check.max_torque,
                              check.kinetic_energy, time.perf_counter() - start, method, steps,
                              check.mean_contact_force, check.relative_residual)


def _fire_chunk(context, steps, criteria):
    context.getIntegrator().step(steps)
    return steps


def _lbfgs_chunk(context, steps, criteria):
    # OpenMM's tolerance is the root-mean-square force component; aim below the per-rod criterion.
    openmm.LocalEnergyMinimizer.minimize(context, 0.1 * criteria.force_tolerance, steps)
    return steps


