"""Sweeps over state points on Dask: one idempotent, resumable task per packing.

A *store* is a directory. Each task (one state point ``(alpha, phi or p, N,
seed)``) owns one HDF5 file ``<store>/<name>.h5``, with ``name`` as in
``openmm-sc pack`` (``alpha10_phi0.4_n300_seed0``, ``alpha10_p0.001_n300_seed0``).
The file has the layout of :mod:`openmm_sc.store` (``/packings/<name>`` with
``analysis`` and ``moduli/bulk``, ``moduli/shear``), and the task's own record
as attributes of the root group:

- ``task_status``: ``"running"``, ``"complete"`` or ``"failed"``;
  ``task_error`` and ``task_traceback`` say why a task failed;
- ``stage_packing``, ``stage_analysis``, ``stage_moduli``: set when that stage
  has been written; ``task_parameters``: the state point and every setting,
  as JSON; ``point_alpha``, ``point_phi``, ``point_pressure``, ``point_n``,
  ``point_seed``: the state point (NaN where it does not apply);
- ``version`` (openmm-sc), ``openmm_version``, ``python_version``,
  ``numpy_version``, ``host``, ``created``, ``finished``, ``task_wall_time``.

A task is *complete* when ``task_status == "complete"`` and every stage it
was asked for is present. Every write goes through
:func:`openmm_sc.store.atomic_update`, so a task killed at any point leaves
its file as it was after the last finished stage (or no file at all), and at
worst a stray ``<name>.h5.*.partial``, which the rerun of that task removes. A rerun
skips complete tasks, resumes an unfinished one from its last finished stage
(a packing already written is not made again), retries failed ones (unless
told not to), and moves a corrupt file aside to ``<name>.h5.corrupt`` before
redoing it. A stored packing made with other parameters is never overwritten
silently: the task fails with a message unless ``overwrite=True``. A task that
raises records the error in its file and returns; the sweep goes on.

The index ``<store>/index.json`` (written atomically by the client after each
task and at the end) lists every task of every sweep into this store with its
file, state point, status, error and wall time. The files are the truth:
:func:`index_store` rebuilds the index from them, and
:func:`openmm_sc.table.read_store` scans the files, not the index.

On a cluster the store must be on a file system that the workers share.
"""

import json
import math
import os
import platform as _platform
import socket
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np

from openmm_sc.store import plain_value

INDEX_NAME = "index.json"
STAGES = ("packing", "analysis", "moduli")

# Settings whose change makes an existing stage invalid (the others are limits and platforms).
_PACKING_KEYS = ("alpha", "phi", "pressure", "n", "seed", "phi_start", "diameters", "box_lengths", "allow_small_box",
                 "pressure_tolerance", "max_pressure_rounds", "method", "criterion", "force_tolerance",
                 "torque_tolerance", "spring_constant", "parallel_threshold")
_ANALYSIS_KEYS = ("spring_constant", "parallel_threshold")
_MODULI_KEYS = ("strain_step", "moduli_steps")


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
        """The packing's name, as ``openmm-sc pack`` makes it."""
        point = f"p{self.pressure:g}" if self.pressure is not None else f"phi{self.phi:g}"
        return f"alpha{self.alpha:g}_{point}_n{self.n}_seed{self.seed}"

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
    from openmm_sc.analysis import random_contact_phi

    return float(min(random_contact_phi(8.0, alpha), 0.64))


@dataclass(frozen=True)
class TaskSettings:
    """How every task of a sweep makes, analyses and strains its packing.

    Attributes
    ----------
    diameters : tuple of float
        Species' diameters (bidisperse 1 and 1.4 by default).
    box_lengths : float
        Minimum box edge in rod lengths; see :func:`openmm_sc.packing.random_rods`.
    allow_small_box : bool
        Accept boxes down to ``2 (l + d)`` (tiny test packings).
    pressure_tolerance : float
        Relative tolerance of the pressure protocol.
    max_pressure_rounds : int
        Most minimisations of the pressure protocol.
    method : {"fire", "lbfgs"}
        Minimiser.
    platform : str
        OpenMM platform.
    precision : str, optional
        GPU precision.
    criterion : {"residual", "paper"}
        Convergence criterion.
    force_tolerance, torque_tolerance : float
        Residual force and torque per rod.
    max_steps : int
        Step limit of each minimisation.
    max_time : float, optional
        Wall-time limit of each minimisation (s).
    spring_constant : float
        ``k_n``.
    parallel_threshold : float
        ``theta_thres`` (rad).
    moduli : bool
        Also measure ``K`` and ``mu``.
    strain_step : float
        Strain per step of the moduli.
    moduli_steps : int
        Strain steps of each modulus.
    """

    diameters: tuple = (1.0, 1.4)
    box_lengths: float = 3.0
    allow_small_box: bool = False
    pressure_tolerance: float = 0.05
    max_pressure_rounds: int = 40
    method: str = "rigid-lbfgs"
    platform: str = "Reference"
    precision: str | None = None
    criterion: str = "both"
    force_tolerance: float = 1e-9
    torque_tolerance: float = 1e-9
    max_steps: int = 2_000_000
    max_time: float | None = None
    spring_constant: float = 1.0
    parallel_threshold: float = 0.01
    moduli: bool = False
    strain_step: float = 1e-5
    moduli_steps: int = 8

    def criteria(self):
        """The :class:`~openmm_sc.minimize.ConvergenceCriteria` of these settings."""
        from openmm_sc.minimize import ConvergenceCriteria

        return ConvergenceCriteria(self.criterion, self.force_tolerance, self.torque_tolerance)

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
        ``"complete"`` (done now), ``"skipped"`` (was complete), or ``"failed"``.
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


def task_path(store, point):
    """The file of a task: ``<store>/<name>.h5``."""
    return Path(store) / f"{point.name}.h5"


def task_parameters(point, settings):
    """The state point and settings of a task as one plain dictionary (stored as JSON)."""
    values = {**asdict(point), **asdict(settings)}
    values["phi_start"] = point.start_phi
    values["diameters"] = [float(d) for d in settings.diameters]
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
        with h5py.File(path, "r") as h5:
            attrs = {key: plain_value(value) for key, value in h5.attrs.items()}
            if "task_status" not in attrs:
                return "corrupt", "not a task file (no task_status attribute)", set()
            stages = {stage for stage in STAGES if attrs.get(f"stage_{stage}", False)}
            for stage in stages:
                group = f"packings/{Path(path).stem}" + ("" if stage == "packing" else
                                                         "/analysis" if stage == "analysis" else "/moduli")
                if group not in h5:
                    return "corrupt", f"stage {stage} marked done but {group} is missing", set()
            stored = json.loads(attrs.get("task_parameters", "{}"))
    except Exception as error:  # h5py raises OSError, KeyError, RuntimeError ... for damaged files
        return "corrupt", f"{type(error).__name__}: {error}", set()
    if point is not None and settings is not None:
        requested = task_parameters(point, settings)
        keys = {"packing": _PACKING_KEYS, "analysis": _ANALYSIS_KEYS, "moduli": _MODULI_KEYS}
        differ = [entry for stage in stages for entry in _conflicts(stored, requested, keys[stage])]
        if differ:
            return "conflict", "stored with other parameters (" + "; ".join(sorted(set(differ))) + ")", stages
        needed = set(settings.stages)
    else:
        needed = set(STAGES[:2])
    if attrs["task_status"] == "failed":
        return "failed", str(attrs.get("task_error", "")), stages
    if attrs["task_status"] == "complete" and needed <= stages:
        return "complete", "", stages
    return "unfinished", "stages missing: " + ", ".join(sorted(needed - stages)), stages


def _environment():
    import openmm

    from openmm_sc.store import software_version

    return {"version": software_version(), "openmm_version": openmm.__version__,
            "python_version": _platform.python_version(), "numpy_version": np.__version__,
            "h5py_version": h5py.__version__, "host": socket.gethostname()}


def _nan(value):
    return float("nan") if value is None else float(value)


def _write_root(path, delete=(), **attributes):
    from openmm_sc.store import atomic_update

    with atomic_update(path) as h5:
        for key in delete:
            if key in h5.attrs:
                del h5.attrs[key]
        for key, value in attributes.items():
            h5.attrs[key] = value


def _start(path, point, settings, fresh):
    parameters = task_parameters(point, settings)
    attributes = {**_environment(), "task_status": "running", "task_parameters": json.dumps(parameters),
                  "point_alpha": float(point.alpha), "point_phi": _nan(point.phi),
                  "point_pressure": _nan(point.pressure), "point_n": int(point.n), "point_seed": int(point.seed),
                  "point_phi_start": point.start_phi, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if fresh:
        attributes["created"] = attributes["started"]
    _write_root(path, delete=("task_error", "task_traceback"), **attributes)


def _make_packing(point, settings):
    from openmm_sc.protocol import random_packing

    return random_packing(point.n, point.alpha, point.start_phi, point.seed, diameters=tuple(settings.diameters),
                          box_lengths=settings.box_lengths, allow_small_box=settings.allow_small_box,
                          pressure=point.pressure, pressure_tolerance=settings.pressure_tolerance,
                          max_pressure_rounds=settings.max_pressure_rounds, method=settings.method,
                          platform=settings.platform, precision=settings.precision, criteria=settings.criteria(),
                          max_steps=settings.max_steps, max_time=settings.max_time)


def _moduli_options(settings):
    return dict(strain_step=settings.strain_step, steps=settings.moduli_steps, platform=settings.platform,
                precision=settings.precision, criteria=settings.criteria(), method=settings.method,
                max_steps=settings.max_steps, max_time=settings.max_time, spring_constant=settings.spring_constant,
                parallel_threshold=settings.parallel_threshold)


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
        state, detail, stages = task_state(path, point, settings)
        if state != "complete" or overwrite:
            for stray in path.parent.glob(f"{path.name}.*.partial"):  # left by a run killed mid-write
                stray.unlink(missing_ok=True)
                report.notes.append(f"removed {stray.name}, left by an interrupted write")
        if state == "complete" and not overwrite:
            report.status = "skipped"
            return report
        if state == "failed" and not retry_failed and not overwrite:
            report.error = f"failed before (not retried): {detail}"
            return report
        if state == "conflict" and not overwrite:
            report.error = f"{path.name}: {detail}; use another store or overwrite"
            return report
        if state == "corrupt":
            os.replace(path, path.with_name(path.name + ".corrupt"))
            report.notes.append(f"corrupt file moved to {path.name}.corrupt ({detail})")
            stages = set()
        elif overwrite and path.exists():
            path.unlink()
            stages = set()
        fresh = not path.exists()
        _start(path, point, settings, fresh)
        report.stages_run = _run_stages(path, point, settings, stages)
        with h5py.File(path, "r") as h5:
            report.converged = bool(h5[f"packings/{point.name}"].attrs.get("converged", False))
        _write_root(path, task_status="complete", finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    task_wall_time=time.perf_counter() - start)
        report.status = "complete"
    except Exception as error:
        report.error = f"{type(error).__name__}: {error}"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            _write_root(path, task_status="failed", task_error=report.error, task_traceback=traceback.format_exc(),
                        finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        except Exception as second:  # the file itself may be what failed
            report.notes.append(f"could not record the failure in {path.name}: {type(second).__name__}: {second}")
    finally:
        report.wall_time = time.perf_counter() - start
    return report


def _run_stages(path, point, settings, done):
    from openmm_sc.analysis import analyze_packing, write_analysis
    from openmm_sc.store import read_packing, write_packing

    name, ran = point.name, []
    if "packing" in done:
        packing = read_packing(path, name)
    else:
        packing = _make_packing(point, settings)
        write_packing(path, name, packing)
        _write_root(path, delete=("stage_analysis", "stage_moduli"), stage_packing=True)
        done = {"packing"}
        ran.append("packing")
    if "analysis" not in done:
        analysis = analyze_packing(packing, spring_constant=settings.spring_constant,
                                   parallel_threshold=settings.parallel_threshold)
        write_analysis(path, name, analysis)
        _write_root(path, stage_analysis=True)
        ran.append("analysis")
    if settings.moduli and "moduli" not in done:
        from openmm_sc.moduli import bulk_modulus, shear_modulus, write_moduli

        options = _moduli_options(settings)
        write_moduli(path, name, bulk=bulk_modulus(packing, **options), shear=shear_modulus(packing, **options))
        _write_root(path, stage_moduli=True)
        ran.append("moduli")
    return ran


def state_points(alphas, n, seeds=1, phis=None, pressures=None, seed_start=0, phi_start=None):
    """The state points of a sweep: every alpha with every phi (or pressure) and seed.

    Parameters
    ----------
    alphas : sequence of float
        Aspect ratios.
    n : int
        Rods per packing.
    seeds : int
        Packings per state point (seeds ``seed_start, ..., seed_start + seeds - 1``).
    phis : sequence of float, optional
        Volume fractions (fixed-phi protocol).
    pressures : sequence of float, optional
        Target pressures (pressure protocol); give exactly one of ``phis`` and ``pressures``.
    seed_start : int
        First seed.
    phi_start : float, optional
        Starting volume fraction of the pressure protocol.

    Returns
    -------
    list of StatePoint
    """
    if (phis is None) == (pressures is None):
        raise ValueError("state_points: give exactly one of phis and pressures")
    if not (isinstance(seeds, int | np.integer) and seeds >= 1):
        raise ValueError(f"state_points: seeds = {seeds!r} must be a positive integer")
    points = []
    for alpha in alphas:
        for value in (phis if phis is not None else pressures):
            for seed in range(seed_start, seed_start + seeds):
                if phis is not None:
                    points.append(StatePoint(float(alpha), int(n), int(seed), phi=float(value)))
                else:
                    points.append(StatePoint(float(alpha), int(n), int(seed), pressure=float(value),
                                             phi_start=phi_start))
    return points


@dataclass
class SweepReport:
    """What a sweep did.

    Attributes
    ----------
    store : str
        The store directory.
    tasks : list of TaskReport
        One per state point, in the order given.
    wall_time : float
        Seconds for the whole sweep.
    """

    store: str
    tasks: list
    wall_time: float = 0.0

    def count(self, status):
        """Number of tasks with this status."""
        return sum(task.status == status for task in self.tasks)

    @property
    def failed(self):
        """The failed tasks."""
        return [task for task in self.tasks if task.status == "failed"]

    @property
    def ok(self):
        """Whether no task failed."""
        return not self.failed

    def summary(self):
        """One line: counts of complete, skipped and failed tasks and the wall time."""
        return (f"{len(self.tasks)} tasks: {self.count('complete')} done, {self.count('skipped')} already complete, "
                f"{self.count('failed')} failed, in {self.wall_time:.1f} s; store {self.store}")


def _write_json_atomic(path, data):
    path = Path(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".partial")
    try:
        with os.fdopen(handle, "w") as stream:
            json.dump(data, stream, indent=1, sort_keys=True, default=str)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def _read_index(store):
    path = Path(store) / INDEX_NAME
    try:
        with open(path) as stream:
            data = json.load(stream)
        return data if isinstance(data, dict) and isinstance(data.get("tasks"), dict) else {"tasks": {}}
    except (OSError, ValueError):
        return {"tasks": {}}


def _index_entry(report):
    return {"file": Path(report.file).name, "status": report.status, "point": report.point, "error": report.error,
            "wall_time": report.wall_time, "stages_run": report.stages_run, "converged": report.converged,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def update_index(store, reports):
    """Add task reports to ``<store>/index.json`` (atomically; other entries are kept).

    Parameters
    ----------
    store : str or Path
        The store directory.
    reports : iterable of TaskReport
        The tasks to record; a skipped task keeps its earlier entry.
    """
    from openmm_sc.store import software_version

    index = _read_index(store)
    for report in reports:
        entry = _index_entry(report)
        if report.status == "skipped":
            entry = {**index["tasks"].get(report.name, {}), "file": entry["file"], "point": entry["point"]}
            entry["status"] = "complete"
        index["tasks"][report.name] = entry
    index["version"] = software_version()
    index["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    _write_json_atomic(Path(store) / INDEX_NAME, index)


def index_store(store):
    """Rebuild ``<store>/index.json`` from the task files.

    Parameters
    ----------
    store : str or Path
        The store directory.

    Returns
    -------
    dict
        The index: ``{"tasks": {name: {"file", "status", "error", "point"}}, ...}``.
    """
    from openmm_sc.store import software_version

    store = Path(store)
    tasks = {}
    for path in sorted(store.glob("*.h5")):
        state, detail, stages = task_state(path)
        entry = {"file": path.name, "status": "complete" if state == "complete" else state, "error": detail,
                 "stages": sorted(stages)}
        try:
            with h5py.File(path, "r") as h5:
                entry["point"] = json.loads(plain_value(h5.attrs["task_parameters"]))
        except Exception:  # corrupt or foreign file: the status says so
            entry["point"] = {}
        tasks[path.stem] = entry
    index = {"tasks": tasks, "version": software_version(), "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    _write_json_atomic(store / INDEX_NAME, index)
    return index


def _unique(points):
    seen, unique = set(), []
    for point in points:
        if point.name not in seen:
            seen.add(point.name)
            unique.append(point)
    return unique


def run_sweep(points, store, settings=None, scheduler=None, client=None, n_workers=None, threads_per_worker=1,
              processes=True, progress=True, overwrite=False, retry_failed=True, log=print):
    """Run one task per state point on Dask distributed and index the results.

    Parameters
    ----------
    points : iterable of StatePoint
        The packings (duplicates by name are dropped).
    store : str or Path
        The store directory (created if missing).
    settings : TaskSettings, optional
        Settings shared by every task.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); an embedded
        ``LocalCluster`` by default.
    client : distributed.Client, optional
        Use this client instead (it is not closed).
    n_workers : int, optional
        Workers of the embedded cluster (Dask's default otherwise).
    threads_per_worker : int
        Threads per worker of the embedded cluster.
    processes : bool
        Whether the embedded cluster's workers are processes (threads otherwise).
    progress : bool
        Show a progress bar (tqdm).
    overwrite : bool
        Redo complete tasks and tasks made with other parameters.
    retry_failed : bool
        Redo tasks whose files record a failure.
    log : callable or None
        Called with one line for every failure and note.

    Returns
    -------
    SweepReport
    """
    from distributed import Client, LocalCluster, as_completed

    settings = TaskSettings() if settings is None else settings
    points = _unique(points)
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    reports = {}
    todo = []
    for point in points:
        state, _, _ = task_state(task_path(store, point), point, settings)
        if state == "complete" and not overwrite:
            reports[point.name] = TaskReport(point.name, str(task_path(store, point)), "skipped", asdict(point))
        else:
            todo.append(point)
    cluster = own_client = None
    try:
        if client is None and todo:
            if scheduler is None:
                import logging

                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                                       processes=processes, dashboard_address=":0", silence_logs=logging.WARNING)
                own_client = client = Client(cluster)
            else:
                own_client = client = Client(scheduler)
        futures = {client.submit(run_task, str(store), point, settings, overwrite, retry_failed,
                                 key=f"openmm-sc-task-{point.name}", pure=False): point for point in todo}
        bar = None
        if progress and todo:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="packing", desc="sweep")
            if log is print:
                log = tqdm.write
        for future in as_completed(futures) if futures else ():
            point = futures[future]
            try:
                report = future.result()
            except Exception as error:  # a worker died or the task could not run at all
                report = TaskReport(point.name, str(task_path(store, point)), "failed", asdict(point),
                                    f"{type(error).__name__}: {error}")
            reports[point.name] = report
            update_index(store, [report])
            if log is not None:
                if report.status == "failed":
                    log(f"sweep: {report.name} failed: {report.error}")
                for note in report.notes:
                    log(f"sweep: {report.name}: {note}")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=sum(r.status == "failed" for r in reports.values()))
        if bar is not None:
            bar.close()
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
    update_index(store, [reports[p.name] for p in points if reports[p.name].status == "skipped"])
    return SweepReport(str(store), [reports[p.name] for p in points], time.perf_counter() - start)

