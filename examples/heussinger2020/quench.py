"""The paper's own experiment: ladders of fixed-volume quenches per alpha, run cheapest first and resumable.

Per alpha a ladder of volume fractions (:data:`QUENCH_LADDERS`) runs from a
dense state down towards jamming; at every rung :data:`QUENCH_SEEDS` random
starts are quenched (:mod:`openmm_sc.protocols.quench`: the start at the
rung's phi, minimised at fixed volume by the rigid-body quasi-Newton method to
the criterion ``both``) and strained for ``K`` and ``mu``, each as one task of the sweep's store
(:func:`openmm_sc.ensembles.run_task`: one file per packing, a finished task
skipped on a rerun). ``N`` follows the reproduction's N rule at the rung's
phi (:func:`heussinger2020.config.rods_for_box`, ``2(l+d)``): the box does not
change during a quench, so the rule holds at the end as at the start.

The pressure is measured, and a rung below a seed's jamming point leaves that
seed unjammed (``p <= UNJAMMED_PRESSURE``, stored as ``p = 0``). After each
rung the jammed fraction is recorded in ``<store>/ladders.json``; a rung
without a jammed packing ends its ladder there (the lower rungs would be
unjammed too), and the record says how far the ladder got. Nothing finished
is lost: killed at any point, the same command resumes with the next
unfinished task.

The rungs were first chosen from the compression's phi(p), so that the
measured ``p`` spans about 1e-2 to 1e-4; the lowest rungs were then added one
by one until the mean ``dz`` over the rods with contacts fell below 0.3 and the
next rung left seeds unjammed. At alpha = 10 the quench and the compression
reach a given p at about the same phi; at alpha = 15 the quench's p at
phi = 0.322 (6.9e-4) is twice the compression's at 0.321; at alpha = 40 the
quench reaches a given p at a lower phi (2.9e-4 at 0.11, against 0.1206 under
compression). p falls about linearly in phi down to a few 1e-5, and the next
rung below holds unjammed seeds: with 3 seeds a fixed-phi ladder does not
reach p = 1e-5.
"""

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from heussinger2020.config import ARCHIVE_PRECONDITIONER, STRAIN_PER_PRESSURE, rods_for_box
from openmm_sc import CompressionSettings
from openmm_sc.ensembles import StatePoint, TaskSettings, run_task, task_path, task_state
from openmm_sc.io.store import packing_attributes
from openmm_sc.protocols.quench import UNJAMMED_PRESSURE, is_jammed

QUENCH_LADDERS = {
    10.0: (0.50, 0.46, 0.44, 0.43, 0.425, 0.422, 0.42),
    15.0: (0.38, 0.35, 0.335, 0.327, 0.322, 0.317, 0.314),
    40.0: (0.14, 0.12, 0.11, 0.105, 0.102, 0.100, 0.098, 0.096),
    20.0: (0.29, 0.26, 0.25, 0.245, 0.24, 0.236, 0.233, 0.23),
}
"""The rungs per alpha, in the order the alphas run (alpha = 40 before 20: the claims over alpha need its lever arm)."""
QUENCH_SEEDS = 3
RUNG_SEEDS = {(40.0, 0.105): 5, (10.0, 0.422): 6, (20.0, 0.233): 12, (20.0, 0.23): 6, (40.0, 0.096): 6}
"""Rungs with more seeds than :data:`QUENCH_SEEDS`: the fresh-packing check's rung
(:data:`heussinger2020.quench_checks.FRESH`), whose row's seed spread is the check's yardstick, and the
rungs nearest jamming where only some of three starts jam (two of three at alpha = 10, phi = 0.422 and
alpha = 40, phi = 0.096; one of three at alpha = 20, phi = 0.233 and 0.23), so that their rows hold at
least three jammed packings."""
LADDER_RECORD = "ladders.json"
# A quench task's minimisation stops after this wall time (s) and is reported as not converged; measured at
# alpha = 40, phi = 0.105, N = 2672: 124 s.
QUENCH_MAX_TIME = 1500.0


def quench_task_settings(minimiser="rigid-lbfgs"):
    """The sweep settings of a quench task: the ``2(l+d)`` box rule, the minimiser, and the moduli.

    ``minimiser`` is ``"rigid-lbfgs"`` (to ``both``) or ``"fire-paper"`` (FIRE with the paper's stop rule, then
    rigid-lbfgs to ``both`` in FIRE's basin; :attr:`openmm_sc.ensembles.TaskSettings.minimiser`). The moduli
    strain by ``1e-4 p`` per step (:data:`heussinger2020.config.STRAIN_PER_PRESSURE`), ``p`` the quench's
    measured pressure, as the compression's table does at its target pressure.
    """
    base = TaskSettings()
    return TaskSettings(compression=CompressionSettings(allow_small_box=True),
                        relax=base.relax.replace(max_time=QUENCH_MAX_TIME, preconditioner=ARCHIVE_PRECONDITIONER),
                        moduli=True,
                        strain_per_pressure=STRAIN_PER_PRESSURE, minimiser=minimiser)


@dataclass(frozen=True)
class QuenchConfig:
    """The quench ladders: rungs per alpha, seeds, the box rule of N and the task settings.

    Attributes
    ----------
    ladders : dict
        ``{alpha: (phi, ...)}`` in the order run, densest rung first.
    seeds : int
        Random starts per rung (seeds 0 .. seeds-1).
    rung_seeds : dict
        ``{(alpha, phi): seeds}`` for the rungs that have more.
    box_rule : str
        The N rule's minimum box edge (:func:`heussinger2020.config.minimum_box_edge`).
    settings : TaskSettings
        Every task's settings.
    """

    ladders: dict = field(default_factory=lambda: dict(QUENCH_LADDERS))
    seeds: int = QUENCH_SEEDS
    rung_seeds: dict = field(default_factory=lambda: dict(RUNG_SEEDS))
    box_rule: str = "2(l+d)"
    settings: TaskSettings = field(default_factory=quench_task_settings)

    def point(self, alpha, phi, seed):
        """The task of one quench: N from the rule at ``phi``."""
        return StatePoint(float(alpha), rods_for_box(alpha, phi=phi, box_rule=self.box_rule), int(seed),
                          phi=float(phi))

    def seeds_at(self, alpha, phi):
        """The number of random starts at the rung ``(alpha, phi)``."""
        return int(self.rung_seeds.get((float(alpha), float(phi)), self.seeds))

    def points(self):
        """Every quench, in the order run: alpha by alpha, rung by rung, seed by seed."""
        return [self.point(a, phi, s) for a, rungs in self.ladders.items() for phi in rungs
                for s in range(self.seeds_at(a, phi))]


def quench_jammed(store, point):
    """Whether a finished quench task holds a pressure (None while unfinished or failed)."""
    try:
        attributes = packing_attributes(task_path(store, point), point.name)
    except (OSError, KeyError):
        return None
    if not bool(attributes.get("converged", False)):
        return None
    return is_jammed(float(attributes.get("pressure", math.nan)))


def read_ladders(store):
    """The ladder record of a store (``{}`` before the first rung finishes)."""
    path = Path(store) / LADDER_RECORD
    return json.loads(path.read_text()) if path.exists() else {}


def _write_ladders(store, record):
    path = Path(store) / LADDER_RECORD
    path.with_suffix(".tmp").write_text(json.dumps(record, indent=1, sort_keys=True))
    path.with_suffix(".tmp").replace(path)


def run_ladders(config, store, alphas=None, log=print):
    """Run (or resume) the quench ladders into ``store``, one task at a time; the ladder record after each rung.

    Parameters
    ----------
    config : QuenchConfig
        What to run.
    store : str or Path
        The store directory.
    alphas : sequence of float, optional
        Only these ladders (in the config's order).
    log : callable or None
        Called with one line per task.

    Returns
    -------
    dict
        The ladder record: per alpha the rungs finished, the jammed fraction
        per rung and, where the ladder ended early, why.
    """
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    for alpha, rungs in _chosen_ladders(config, alphas):
        for phi in rungs:
            for seed in range(config.seeds_at(alpha, phi)):
                point = config.point(alpha, phi, seed)
                start = time.perf_counter()
                report = run_task(store, point, config.settings)
                if log is not None:
                    log(f"{point.name}: {report.status}{' ' + report.error if report.error else ''} "
                        f"({time.perf_counter() - start:.0f} s)")
            entry = _store_entry(store, alpha, ladder_entry(config, store, alpha))
            if entry["stopped"]:
                break
    return read_ladders(store)


def ladder_entry(config, store, alpha):
    """One alpha's ladder record from what ``store`` holds: the rungs whose every task has finished, in order.

    A finished task is converged (jammed or not) or failed for good (:func:`quench_jammed` None after it ran:
    counted as not jammed). The rungs stop at the first with an unfinished task, or after the first with no
    jammed packing (``stopped`` says so; the ladder runs no lower rung).
    """
    rungs = config.ladders[alpha]
    entry = {"rungs": list(rungs), "finished": [], "jammed_fraction": {}, "stopped": None}
    for phi in rungs:
        points = [config.point(alpha, phi, s) for s in range(config.seeds_at(alpha, phi))]
        if not all(_task_finished(store, point) for point in points):
            break
        jammed = [bool(quench_jammed(store, point)) for point in points]
        entry["finished"].append(phi)
        entry["jammed_fraction"][f"{phi:g}"] = float(np.mean(jammed))
        if not any(jammed):
            entry["stopped"] = f"no jammed packing at phi = {phi:g}; the lower rungs were not run"
            break
    return entry


def update_ladder_record(config, store, alphas=None):
    """Write the ladder record of ``store`` afresh from its task files (every alpha of ``config``, or ``alphas``)."""
    for alpha, _ in _chosen_ladders(config, alphas):
        _store_entry(store, alpha, ladder_entry(config, store, alpha))
    return read_ladders(store)


def _chosen_ladders(config, alphas):
    chosen = None if alphas is None else {float(a) for a in alphas}
    return [(alpha, rungs) for alpha, rungs in config.ladders.items() if chosen is None or float(alpha) in chosen]


def _task_finished(store, point):
    state = task_state(task_path(store, point), point)[0]
    return state in ("complete", "failed")


def _store_entry(store, alpha, entry):
    """Put one alpha's entry into the record on disk, read afresh (ladders of other alphas may run beside)."""
    record = read_ladders(store)
    record[f"{alpha:g}"] = entry
    _write_ladders(store, record)
    return entry


def quench_packings(packings):
    """A store's packings read as quenches: ``protocol = "quench"``, ``p = 0`` where unjammed.

    Parameters
    ----------
    packings : pandas.DataFrame
        From :func:`openmm_sc.io.table.read_store` of a quench store.

    Returns
    -------
    pandas.DataFrame
        With ``p`` (and ``pressure``) set to 0 where ``p <= UNJAMMED_PRESSURE``
        (the protocol's definition; a relaxed packing's virial is rounding) and
        ``jammed`` added.
    """
    if not len(packings):
        return packings.assign(protocol=[], jammed=[])
    p = packings["p"].to_numpy(dtype=float)
    jammed = np.isfinite(p) & (p > UNJAMMED_PRESSURE)
    frame = packings.assign(protocol="quench", jammed=jammed, p=np.where(jammed, p, 0.0))
    if "pressure" in frame.columns:
        frame = frame.assign(pressure=np.where(jammed, frame["pressure"].to_numpy(dtype=float), 0.0))
    return frame
