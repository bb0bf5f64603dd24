"""The task state machine of a sweep: one idempotent, resumable task per packing, in its own file.

A task's file ``<store>/<name>.h5`` moves through the states that
:func:`task_state` reads from it: ``missing`` -> ``unfinished`` (stages
``packing``, ``analysis``, ``moduli`` written one by one) -> ``complete``, or
``failed`` (the error recorded), ``corrupt`` (moved aside and redone) or
``conflict`` (made with other parameters; never overwritten silently).
:func:`run_task` takes a task from any state to ``complete`` or ``failed``.
The file layout, the task record (root attributes) included, is
:mod:`openmm_sc.io.store`'s; see :mod:`openmm_sc.ensembles` for the whole picture.
"""

import json
import math
import os
import platform as _platform
import socket
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import h5py
import numpy as np
import openmm

from openmm_sc.analysis.observables import analyze_packing, random_contact_phi
from openmm_sc.io.checkpoint_file import FileCheckpoint
from openmm_sc.io.store import (
    checkpoint_group,
    packing_attributes,
    packing_name,
    read_packing,
    read_task_record,
    software_version,
    write_analysis,
    write_moduli,
    write_packing,
    write_task_record,
)
from openmm_sc.protocols.compression import CompressionSettings, random_packing
from openmm_sc.protocols.moduli import bulk_modulus, shear_modulus
from openmm_sc.protocols.quench import QUENCH_MINIMISERS, is_jammed, quench
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.settings import RelaxSettings

STAGES = ("packing", "analysis", "moduli")

# Settings whose change makes an existing stage invalid (the others are limits and platforms).
_PACKING_KEYS = ("alpha", "phi", "pressure", "n", "seed", "phi_start", "diameters", "box_lengths", "allow_small_box",
                 "pressure_tolerance", "max_pressure_rounds", "method", "criterion", "force_tolerance",
                 "torque_tolerance", "spring_constant", "parallel_threshold", "minimiser")
# Settings recorded only where they differ from their defaults (a stored task without the key had the default);
# the first six make an existing packing invalid too.
_OPTIONAL_KEYS = ("energy_tolerance", "kinetic_tolerance", "relative_tolerance", "volume_tolerance",
                  "fire_parameters", "preconditioner", "check_interval", "stall_steps")
_PACKING_OPTIONAL_KEYS = _OPTIONAL_KEYS[:6]
# What a stored task without the key was made with, where that is fixed whatever the settings' default is now.
_STORED_DEFAULTS = {"preconditioner": "none"}
_ANALYSIS_KEYS = ("spring_constant", "parallel_threshold")
_MODULI_KEYS = ("strain_step", "moduli_steps", "strain_per_pressure")


@dataclass(frozen=True)
class StatePoint:
    """One packing of a sweep.

    Attributes
    ----------
    alpha : float
        Aspect ratio ``l/d``.
    n : int
        Number of rods.
    seed : int
        Seed of the random start.
    phi : float, optional
        Volume fraction (fixed-phi protocol).
    pressure : float, optional
        Target pressure ``p`` (pressure protocol); exactly one of ``phi`` and
        ``pressure`` is given.
    phi_start : float, optional
        Starting volume fraction of the pressure protocol; by default
        :func:`default_phi_start`.
    """

    alpha: float
    n: int
    seed: int
    phi: float | None = None
    pressure: float | None = None
    phi_start: float | None = None

    def __post_init__(self):
        if (self.phi is None) == (self.pressure is None):
            raise ValueError(f"StatePoint: give exactly one of phi and pressure (phi = {self.phi!r}, "
                             f"pressure = {self.pressure!r})")

    @property
    def name(self):
        """The packing's name, by the rule ``openmm-sc pack`` uses (:func:`openmm_sc.io.store.packing_name`)."""
        return packing_name(self.alpha, self.n, self.seed, phi=self.phi, pressure=self.pressure)

    @property
    def start_phi(self):
        """The volume fraction of the random start."""
        if self.phi is not None:
            return float(self.phi)
        return float(self.phi_start) if self.phi_start is not None else default_phi_start(self.alpha)


def default_phi_start(alpha):
    """Starting volume fraction of the pressure protocol: the random-contact ``phi`` at ``z = 8``, at most 0.64.

    Parameters
    ----------
    alpha : float
        Aspect ratio.

    Returns
    -------
    float
        ``min(phi_rc(z=8, alpha), 0.64)``, with ``phi_rc`` of Eq. (9); the cap
        keeps short rods (for which Eq. (9) approaches 1) near random close packing.
    """
    return float(min(random_contact_phi(8.0, alpha), 0.64))


def sweep_relax_settings():
    """The relaxation of a sweep task by default: :class:`RelaxSettings` with the ``"both"`` criterion."""
    return RelaxSettings(criteria=ConvergenceCriteria("both"))


@dataclass(frozen=True)
class TaskSettings:
    """How every task of a sweep makes, analyses and strains its packing.

    Attributes
    ----------
    compression : CompressionSettings
        The random start's species and box rule (bidisperse 1 and 1.4, three
        rod lengths by default) and the pressure protocol's tolerance and
        rounds (:class:`~openmm_sc.protocols.compression.CompressionSettings`).
        Its route to a pressure is the sweep's own, see
        :data:`SWEEP_PRESSURE_METHOD`, so ``pressure_method`` and
        ``ladder_pressures`` must stay unset.
    relax : RelaxSettings
        How every minimisation runs: the minimiser, the OpenMM platform and
        GPU precision, the convergence criteria (``"both"`` to 1e-9 by
        default), limits and polish
        (:class:`~openmm_sc.relax.settings.RelaxSettings`).
    spring_constant, parallel_threshold : float
        ``k_n`` and ``theta_thres`` (rad) of the force.
    moduli : bool
        Also measure ``K`` and ``mu``.
    strain_step : float
        Strain per step of the moduli.
    strain_per_pressure : float, optional
        If given, the strain step is ``strain_per_pressure * p`` instead of
        ``strain_step`` (the strain that keeps the contact network unchanged
        shrinks with the overlaps, which scale with ``p``): ``p`` is the
        target pressure of a pressure task, and the measured pressure of a
        fixed-phi task's packing (an unjammed one, whose pressure is the
        minimiser's rounding, ``p <= UNJAMMED_PRESSURE`` of
        :mod:`openmm_sc.protocols.quench`, keeps ``strain_step``).
    moduli_steps : int
        Strain steps of each modulus.
    minimiser : {"rigid-lbfgs", "fire-paper"}
        How a fixed-phi task (a quench) minimises its random start
        (:data:`openmm_sc.protocols.quench.QUENCH_MINIMISERS`): ``relax`` as
        it is (``"rigid-lbfgs"``, the default), or FIRE with the paper's stop
        rule, then ``relax``'s method to its criterion in the basin FIRE found
        (``"fire-paper"``, :func:`openmm_sc.protocols.quench.quench`). Pressure
        tasks take only the default.
    checkpoint_interval : float, optional
        Seconds of wall time between checkpoints of a pressure task's
        enthalpy minimisation (``/checkpoints/<name>`` of the task file, see
        :mod:`openmm_sc.relax.checkpoint`); an interrupted packing stage resumes
        from the last one. None: no checkpoints. Not a conflict key: it
        changes how often the state is saved, not the packing's parameters.
    """

    compression: CompressionSettings = field(default_factory=CompressionSettings)
    relax: RelaxSettings = field(default_factory=sweep_relax_settings)
    spring_constant: float = 1.0
    parallel_threshold: float = 0.01
    moduli: bool = False
    strain_step: float = 1e-5
    moduli_steps: int = 8
    strain_per_pressure: float | None = None
    minimiser: str = "rigid-lbfgs"
    checkpoint_interval: float | None = 600.0

    def __post_init__(self):
        if self.compression.pressure_method is not None or self.compression.ladder_pressures is not None:
            raise ValueError(f"TaskSettings: compression.pressure_method = {self.compression.pressure_method!r} "
                             "must stay unset: a sweep reaches its pressures by its own route "
                             f"({SWEEP_PRESSURE_METHOD}, else bisection)")
        if self.minimiser not in QUENCH_MINIMISERS:
            raise ValueError(f"TaskSettings: minimiser = {self.minimiser!r}; use one of {QUENCH_MINIMISERS}")

    def strain_step_at(self, point, pressure=None):
        """The moduli's strain step for this state point (dimensionless): see ``strain_per_pressure``.

        Parameters
        ----------
        point : StatePoint
            The task.
        pressure : float, optional
            The packing's measured pressure (reduced units), for a fixed-phi
            task. Without it, a fixed-phi task with ``strain_per_pressure``
            has no step yet: None (set by the packing it makes).
        """
        if self.strain_per_pressure is None:
            return float(self.strain_step)
        if point.pressure is not None:
            return float(self.strain_per_pressure) * float(point.pressure)
        if pressure is None:
            return None
        return float(self.strain_per_pressure) * float(pressure) if is_jammed(pressure) else float(self.strain_step)

    def replace(self, **changes):
        """These settings with ``changes`` (field names and values), checked again."""
        return replace(self, **changes)

    @property
    def stages(self):
        """The stages a task must finish."""
        return STAGES if self.moduli else STAGES[:2]


@dataclass
class TaskReport:
    """What one task did.

    Attributes
    ----------
    name : str
        The packing's name.
    file : str
        Its file.
    status : str
        ``"complete"`` (done now), ``"skipped"`` (was complete), ``"refused"`` (its file
        was made with other parameters and is left as it is) or ``"failed"``.
    point : dict
        The state point.
    error : str
        Why it failed (empty otherwise).
    stages_run : list of str
        The stages this run computed (resumed tasks skip finished ones).
    wall_time : float
        Seconds this run spent.
    notes : list of str
        Anything worth telling (a corrupt file moved aside ...).
    converged : bool or None
        Whether the packing's minimisation converged (None if unknown).
    checkpoint_resumes : int
        How many times this run's packing minimisation had resumed from a
        checkpoint (0: it ran from the random start, or no packing was made).
    """

    name: str
    file: str
    status: str
    point: dict
    error: str = ""
    stages_run: list = field(default_factory=list)
    wall_time: float = 0.0
    notes: list = field(default_factory=list)
    converged: bool | None = None
    checkpoint_resumes: int = 0


def task_path(store, point):
    """The file of a task: ``<store>/<name>.h5``."""
    return Path(store) / f"{point.name}.h5"


def task_parameters(point, settings):
    """The state point and settings of a task as one plain dictionary (stored as JSON).

    One flat level of keys, the same for every stored task: the state point's
    fields, then ``diameters``, ``box_lengths``, ``allow_small_box``,
    ``pressure_tolerance``, ``max_pressure_rounds`` (of ``settings.compression``),
    ``method``, ``platform``, ``precision``, ``criterion``, ``force_tolerance``,
    ``torque_tolerance``, ``max_steps``, ``max_time`` (of ``settings.relax``),
    ``spring_constant``, ``parallel_threshold``, ``moduli``, ``strain_step``
    (the one at this point; None for a fixed-phi task whose step follows its
    measured pressure), ``moduli_steps``, ``polish``,
    ``strain_per_pressure`` and ``checkpoint_interval``. The settings of
    :data:`_OPTIONAL_KEYS` (the other tolerances of the criteria, the FIRE
    parameters, the preconditioner, the check interval and the stall limit) and ``minimiser``
    are added only where they differ from their defaults, so a task made
    with the defaults has the keys every stored task has.
    """
    compression, relax = settings.compression, settings.relax
    criteria = relax.criteria
    values = {**asdict(point), "phi_start": point.start_phi,
              "diameters": [float(d) for d in compression.diameters], "box_lengths": compression.box_lengths,
              "allow_small_box": compression.allow_small_box, "pressure_tolerance": compression.pressure_tolerance,
              "max_pressure_rounds": compression.max_pressure_rounds, "method": relax.method,
              "platform": relax.platform, "precision": relax.precision, "criterion": criteria.criterion,
              "force_tolerance": criteria.force_tolerance, "torque_tolerance": criteria.torque_tolerance,
              "max_steps": relax.max_steps, "max_time": relax.max_time, "spring_constant": settings.spring_constant,
              "parallel_threshold": settings.parallel_threshold, "moduli": settings.moduli,
              "strain_step": settings.strain_step_at(point), "moduli_steps": settings.moduli_steps,
              "polish": relax.polish, "strain_per_pressure": settings.strain_per_pressure,
              "checkpoint_interval": settings.checkpoint_interval}
    if settings.minimiser != "rigid-lbfgs":
        values["minimiser"] = settings.minimiser
    defaults, default_criteria = RelaxSettings(), ConvergenceCriteria()
    for key in _OPTIONAL_KEYS:
        owner, default = (criteria, default_criteria) if hasattr(criteria, key) else (relax, defaults)
        value = relax.effective_preconditioner if key == "preconditioner" else getattr(owner, key)
        if value != _STORED_DEFAULTS.get(key, getattr(default, key)):
            values[key] = value
    return values


def _conflicts(stored, requested, keys):
    differ = []
    for key in keys:
        a, b = stored.get(key), requested.get(key)
        if isinstance(a, float) and isinstance(b, float) and math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0):
            continue
        if isinstance(a, list | tuple) and isinstance(b, list | tuple) and list(a) == list(b):
            continue
        if a != b:
            differ.append(f"{key}: stored {a!r}, requested {b!r}")
    return differ


def task_state(path, point=None, settings=None):
    """Where a task stands, from its file.

    Parameters
    ----------
    path : str or Path
        The task's file.
    point : StatePoint, optional
        With ``settings``, check the stored parameters against these.
    settings : TaskSettings, optional
        The requested settings (which stages are needed, which parameters must agree).

    Returns
    -------
    state : str
        ``"missing"``, ``"complete"``, ``"unfinished"`` (some stages missing),
        ``"failed"``, ``"corrupt"`` (unreadable, or not a task file) or
        ``"conflict"`` (made with other parameters).
    detail : str
        The reason, for the last four.
    stages : set of str
        The stages present.
    """
    path = Path(path)
    if not path.exists():
        return "missing", "", set()
    try:
        attrs, stages, checkpointed = _stored_stages(path)
    except ValueError as error:
        return "corrupt", str(error), set()
    if point is not None and settings is not None:
        differ = _stage_conflicts(json.loads(attrs.get("task_parameters", "{}")), task_parameters(point, settings),
                                  stages)
        if differ:
            return "conflict", "stored with other parameters (" + "; ".join(differ) + ")", stages
        needed = set(settings.stages)
    else:
        needed = set(STAGES[:2])
    if attrs["task_status"] == "failed":
        return "failed", str(attrs.get("task_error", "")), stages
    if attrs["task_status"] == "complete" and needed <= stages:
        return "complete", "", stages
    detail = "stages missing: " + ", ".join(sorted(needed - stages))
    if "packing" not in stages and checkpointed:
        detail += " (the packing resumes from a checkpoint)"
    return "unfinished", detail, stages


def _stage_group(name, stage):
    return f"packings/{name}" + {"packing": "", "analysis": "/analysis", "moduli": "/moduli"}[stage]


def _stored_stages(path):
    """The task record, the stages it marks done and whether it holds a packing checkpoint.

    ValueError if the file is damaged or not a task file.
    """
    groups = {stage: _stage_group(path.stem, stage) for stage in STAGES}
    try:
        attrs, present = read_task_record(path, [*groups.values(), checkpoint_group(path.stem)])
    except Exception as error:  # h5py raises OSError, KeyError, RuntimeError ... for damaged files
        raise ValueError(f"{type(error).__name__}: {error}") from error
    if "task_status" not in attrs:
        raise ValueError("not a task file (no task_status attribute)")
    stages = {stage for stage in STAGES if attrs.get(f"stage_{stage}", False)}
    for stage in stages:
        if groups[stage] not in present:
            raise ValueError(f"stage {stage} marked done but {groups[stage]} is missing")
    try:
        json.loads(attrs.get("task_parameters", "{}"))
    except ValueError as error:
        raise ValueError(f"task_parameters is not JSON: {error}") from error
    return attrs, stages, checkpoint_group(path.stem) in present


def _stage_conflicts(stored, requested, stages):
    keys = {"packing": _PACKING_KEYS + _PACKING_OPTIONAL_KEYS, "analysis": _ANALYSIS_KEYS, "moduli": _MODULI_KEYS}
    return sorted({entry for stage in stages for entry in _conflicts(stored, requested, keys[stage])})


def _environment():

    return {"version": software_version(), "openmm_version": openmm.__version__,
            "python_version": _platform.python_version(), "numpy_version": np.__version__,
            "h5py_version": h5py.__version__, "host": socket.gethostname()}


def _nan(value):
    return float("nan") if value is None else float(value)


def _start(path, point, settings, fresh):
    parameters = task_parameters(point, settings)
    attributes = {**_environment(), "task_status": "running", "task_parameters": json.dumps(parameters),
                  "point_alpha": float(point.alpha), "point_phi": _nan(point.phi),
                  "point_pressure": _nan(point.pressure), "point_n": int(point.n), "point_seed": int(point.seed),
                  "point_phi_start": point.start_phi, "started": _now()}
    if fresh:
        attributes["created"] = attributes["started"]
    write_task_record(path, delete=("task_error", "task_traceback"), **attributes)


# The sweep's route to a target pressure: the enthalpy at P alone, as every stored task so far was made. The ladder
# (random_packing's pressure_method="ladder") would change the packings without changing a task's
# settings, so a stored task would no longer be what its record says; switching needs a TaskSettings field.
SWEEP_PRESSURE_METHOD = {"rigid-lbfgs": "enthalpy"}


def _pressure_method(point, settings):
    return SWEEP_PRESSURE_METHOD.get(settings.relax.method) if point.pressure is not None else None


def packing_checkpoint(path, point, settings):
    """The :class:`~openmm_sc.relax.checkpoint.FileCheckpoint` of a task's packing stage, or None.

    Only a pressure task made by the enthalpy route (rigid L-BFGS) has one,
    and only with ``settings.checkpoint_interval`` set. Its key is the
    packing's parameters (:data:`_PACKING_KEYS` of :func:`task_parameters`, as
    JSON), so a checkpoint left by a task of other parameters is not resumed.
    """
    if settings.checkpoint_interval is None or _pressure_method(point, settings) != "enthalpy":
        return None
    parameters = task_parameters(point, settings)
    key = json.dumps({name: parameters[name] for name in _PACKING_KEYS + _PACKING_OPTIONAL_KEYS if name in parameters},
                     sort_keys=True)
    return FileCheckpoint(path, point.name, settings.checkpoint_interval, key)


def _make_packing(point, settings, checkpoint=None):
    if settings.minimiser != "rigid-lbfgs":
        if point.pressure is not None:
            raise ValueError(f"TaskSettings: minimiser = {settings.minimiser!r} is for fixed-phi tasks; "
                             f"{point.name} has a target pressure")
        return quench(point.n, point.alpha, point.start_phi, point.seed, minimiser=settings.minimiser,
                      relax=settings.relax, start=settings.compression)
    compression = settings.compression.replace(pressure_method=_pressure_method(point, settings))
    return random_packing(point.n, point.alpha, point.start_phi, point.seed, pressure=point.pressure,
                          relax=settings.relax, compression=compression, checkpoint=checkpoint)


def _moduli_options(settings, point, packing):
    pressure = float(packing.metadata.get("pressure", math.nan))
    step = settings.strain_step_at(point, pressure if math.isfinite(pressure) else 0.0)
    return dict(strain_step=step, steps=settings.moduli_steps, relax=settings.relax,
                spring_constant=settings.spring_constant, parallel_threshold=settings.parallel_threshold)


def run_task(store, point, settings=None, overwrite=False, retry_failed=True):
    """Make, minimise, analyse (and optionally strain) one packing into its own file.

    Idempotent: a complete task is skipped; an unfinished one resumes after
    its last finished stage. Never raises for a failure of the physics: the
    error is recorded in the file (``task_status = "failed"``) and in the
    report.

    Parameters
    ----------
    store : str or Path
        The store directory.
    point : StatePoint
        The packing to make.
    settings : TaskSettings, optional
        How to make it (the defaults otherwise).
    overwrite : bool
        Redo the task from scratch even if complete or made with other parameters.
    retry_failed : bool
        Redo a task whose file records a failure (otherwise report it as failed again).

    Returns
    -------
    TaskReport
    """
    settings = TaskSettings() if settings is None else settings
    start = time.perf_counter()
    path = task_path(store, point)
    report = TaskReport(point.name, str(path), "failed", asdict(point))
    try:
        done = _prepare(path, point, settings, overwrite, retry_failed, report)
        if done is not None:
            _start(path, point, settings, fresh=not path.exists())
            report.stages_run = _run_stages(path, point, settings, done, report)
            report.converged = bool(packing_attributes(path, point.name).get("converged", False))
            write_task_record(path, task_status="complete", finished=_now(), task_wall_time=time.perf_counter() - start)
            report.status = "complete"
    except Exception as error:
        _record_failure(path, report, error)
    finally:
        report.wall_time = time.perf_counter() - start
    return report


def _now():
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _prepare(path, point, settings, overwrite, retry_failed, report):
    """Decide what a task does from its state: the stages already done, or None (skipped or refused)."""
    state, detail, stages = task_state(path, point, settings)
    if state != "complete" or overwrite:
        for stray in path.parent.glob(f"{path.name}.*.partial"):  # left by a run killed mid-write
            stray.unlink(missing_ok=True)
            report.notes.append(f"removed {stray.name}, left by an interrupted write")
    if state == "complete" and not overwrite:
        report.status = "skipped"
        return None
    if state == "failed" and not retry_failed and not overwrite:
        report.error = f"failed before (not retried): {detail}"
        return None
    if state == "conflict" and not overwrite:
        report.status = "refused"
        report.error = f"{path.name}: {detail}; use another store or overwrite"
        return None
    if state == "corrupt":
        os.replace(path, path.with_name(path.name + ".corrupt"))
        report.notes.append(f"corrupt file moved to {path.name}.corrupt ({detail})")
        return set()
    if overwrite and path.exists():
        path.unlink()
        return set()
    return stages


def _record_failure(path, report, error):
    report.error = f"{type(error).__name__}: {error}"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_task_record(path, task_status="failed", task_error=report.error, task_traceback=traceback.format_exc(),
                          finished=_now())
    except Exception as second:  # the file itself may be what failed
        report.notes.append(f"could not record the failure in {path.name}: {type(second).__name__}: {second}")


def _checkpointed_packing(path, point, settings, report):
    """Make the packing, resuming from the task file's checkpoint if it holds one; the notes say what happened."""
    checkpoint = packing_checkpoint(path, point, settings)
    try:
        return _make_packing(point, settings, checkpoint)
    finally:
        if checkpoint is not None:
            _note_checkpoint(checkpoint, report)


def _note_checkpoint(checkpoint, report):
    if checkpoint.discarded:
        report.notes.append(checkpoint.discarded)
    if checkpoint.loaded is not None:
        report.checkpoint_resumes = checkpoint.loaded.resumes + 1
        report.notes.append(f"packing resumed from a checkpoint at {checkpoint.loaded.evaluations} evaluations "
                            f"(resume {report.checkpoint_resumes}; the L-BFGS memory restarted)")
    if checkpoint.saves:
        report.notes.append(f"saved {checkpoint.saves} packing checkpoints")


def _run_stages(path, point, settings, done, report):

    name, ran = point.name, []
    if "packing" in done:
        packing = read_packing(path, name)
    else:
        packing = _checkpointed_packing(path, point, settings, report)
        # One atomic update: the packing, its stage mark and the checkpoint's deletion (never one without the others).
        write_packing(path, name, packing, task_record={"stage_packing": True},
                      delete_record=("stage_analysis", "stage_moduli"))
        done = {"packing"}
        ran.append("packing")
    if "analysis" not in done:
        analysis = analyze_packing(packing, spring_constant=settings.spring_constant,
                                   parallel_threshold=settings.parallel_threshold)
        write_analysis(path, name, analysis)
        write_task_record(path, stage_analysis=True)
        ran.append("analysis")
    if settings.moduli and "moduli" not in done:

        options = _moduli_options(settings, point, packing)
        write_moduli(path, name, bulk=bulk_modulus(packing, **options), shear=shear_modulus(packing, **options))
        write_task_record(path, stage_moduli=True)
        ran.append("moduli")
    return ran
