"""The reproduction run of the paper at its own aspect ratios: configuration, run, stability, report.

One :class:`ReproductionConfig` names the state points (alpha in
{10, 15, 20, 40}, target pressures 1e-2 to 1e-5, three seeds each, and the
"beyond the paper" points at p = 1e-6), the rule for N, and the settings of
every task. :func:`run_reproduction` runs them as one resumable sweep
(:func:`openmm_sc.ensembles.run_sweep`: one file per packing, finished tasks
skipped on a rerun), cheapest state points first, then the stability analysis
of the packings at each alpha's lowest grid pressure and beyond points, and of the hypostatic ones
(:func:`stability_hook`).
:func:`write_report` turns the store into ``summary.csv``, ``excluded.csv``,
``stability.csv``, ``packings.csv``, the figures (as ``openmm-sc plot`` draws them) and the
Markdown page with the claim table (:mod:`heussinger2020.claims`).

N rule: the smallest multiple of :data:`N_MULTIPLE` for which the cubic box
at the *expected jammed* volume fraction has an edge of at least
``2 (l_max + d_max)`` (``box_rule="2(l+d)"``, the default: the minimum-image
limit, ``l_max = 1.4 alpha`` the longer rods' length), or of at least 3
lengths of the longer rods (``box_rule="3l"``, the paper's "box at least 3
rod lengths", 2.6 times as many rods at alpha = 10 and 3.1 times at alpha =
40). The default is the smaller box because that is what the 2-core machine
can run at alpha = 40; its effect is measured at alpha = 10 by the same run
with ``--box-rule 3l`` into a second store (docs/reproduction.md). The box shrinks as the
pressure protocol compresses, so the check must hold at the final ``phi``,
not the start's; the expected jammed ``phi`` is :func:`jammed_phi_estimate`,
:data:`PHI_MARGIN` times the random-contact ``phi`` of Eq. (9) at ``z = 8``
(measured: ``phi = 0.437`` at alpha = 10, p = 1e-3, i.e. 1.46 times
``phi_rc(8) = 0.299``; with a margin of 1.6 the packings at p = 1e-2 compressed
into the minimum-image limit, so the margin is 2). :func:`box_check` reports the edge actually reached.
"""

import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from openmm_sc import CompressionSettings, ConvergenceCriteria, RelaxSettings
from openmm_sc.analysis.observables import random_contact_phi
from openmm_sc.analysis.stability import INERTIA_INCONSISTENT, stability_analysis
from openmm_sc.ensembles import DaskCluster, StatePoint, TaskSettings, run_sweep, task_path, task_state
from openmm_sc.io.store import (
    compact_copy,
    read_attributes,
    read_checkpoint,
    read_packing,
    write_stability,
    write_zero_band_counts,
)
from openmm_sc.model.rods import spherocylinder_volume

PAPER_ALPHAS = (10.0, 15.0, 20.0, 40.0)
PAPER_PRESSURES = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 1e-5)
BEYOND = {10.0: (1e-6,), 40.0: (1e-6,)}
PHI_MARGIN = 2.0
# Longer rods than this were not measured when the margin was set: at p = 1e-2, phi alpha was 5.1 at alpha = 10 and
# 6.5 at alpha = 15 (1.70 and 1.98 times phi_rc), and alpha = 20 compressed into the minimum-image limit of the
# margin rule (N = 2304). Above it the estimate is at least LONG_ROD_PHI_ALPHA / alpha.
MEASURED_ALPHA_MAX = 15.0
LONG_ROD_PHI_ALPHA = 10.0
# phi alpha of the p = 1e-2 packings as measured (seed means): alpha = 40 at 10 / alpha compressed into the
# minimum-image limit (N = 6336), so above MEASURED_ALPHA_MAX the estimate is also at least EXTRAPOLATION_MARGIN times
# the line through these in ln(alpha), extrapolated (10.4 at alpha = 40; alpha = 20 keeps 10 / alpha).
DENSEST_PHI_ALPHA = {10.0: 5.08, 15.0: 6.50, 20.0: 7.71}
EXTRAPOLATION_MARGIN = 1.25
# The N of the lowest pressures: the same rule, but at the phi such a packing can reach. phi falls as p falls (or stays
# within 0.3 %: alpha = 15 and 20 at 1e-5 against 1e-4), so the phi measured at the alpha's p = 1e-4 grid point (alpha
# = 40: 0.1052, three seeds) bounds it from above; with a margin of 1.1 the box of alpha = 40 below 1e-4
# (N = 2944 instead of the grid's 8144, whose rule serves p = 1e-2 at phi of about 0.31) is still 1.05 times the
# minimum-image limit at the phi = 0.1003 its N = 8144 packings reached at 1e-6. Why it matters: at N = 8144 a packing
# at 1e-6 had not converged after 930,717 evaluations, at N = 2944 one converged in 566,031; the grid's
# 1e-5 point moved to N = 2944 before any of its packings had finished (its effect on the packings is
# measured at 1e-4: the finite-size checks of docs/reproduction.md).
LOW_PRESSURE_PHI = {40.0: (1e-4, 1.1 * 0.1052)}
N_MULTIPLE = 16
DIAMETERS = (1.0, 1.4)
NEMATIC_LIMIT = 0.1
# The stability analysis's zero band (the stability analysis default), and the narrower ones at which a verdict
# that rests only on extra zero modes is counted again (the Hessian's noise is about 1e-10 away from band pairs).
ZERO_BAND = 1e-7
NARROWER_ZERO_BANDS = (1e-8, 1e-9)
# The moduli's strain step over the target pressure: 1e-7 at p = 1e-3, where the main job's packing (alpha = 10,
# N = 1000) kept its contacts in steps of 1e-7 and gained one in steps of 1e-6 (benchmarks/results/main_job.json).
STRAIN_PER_PRESSURE = 1e-4
ARCHIVE_PRECONDITIONER = "none"
"""The rigid-body quasi-Newton method's preconditioner of every reproduction task: the scalar L-BFGS scaling alone,
with which the archived packings were made (the library's default is now the per-rod blocks, which reach other
minima from the same start)."""


def jammed_phi_estimate(alpha, margin=PHI_MARGIN):
    """The volume fraction the N rule assumes for jammed packings.

    Parameters
    ----------
    alpha : float
        Aspect ratio.
    margin : float
        Factor over the random-contact estimate.

    Returns
    -------
    float
        ``min(0.85, margin phi_rc(z = 8, alpha))``, ``phi_rc`` of Eq. (9); the cap
        only matters for short rods (alpha < 3), which reach phi of about 0.8 at p = 1e-2.
        Above :data:`MEASURED_ALPHA_MAX` at least ``LONG_ROD_PHI_ALPHA / alpha``
        (``phi alpha`` grew with alpha faster than the margin rule allows) and at least
        :func:`extrapolated_densest_phi` times :data:`EXTRAPOLATION_MARGIN`.
    """
    phi = margin * random_contact_phi(8.0, alpha)
    if alpha > MEASURED_ALPHA_MAX:
        phi = max(phi, LONG_ROD_PHI_ALPHA / alpha, EXTRAPOLATION_MARGIN * extrapolated_densest_phi(alpha))
    return float(min(0.85, phi))


def extrapolated_densest_phi(alpha, measured=None):
    """The p = 1e-2 volume fraction extrapolated from the measured ``phi alpha`` (dimensionless).

    ``phi alpha = a + b ln(alpha)``, fitted by least squares to :data:`DENSEST_PHI_ALPHA`
    (the seed means of the reproduction's p = 1e-2 packings), divided by ``alpha``.
    """
    measured = DENSEST_PHI_ALPHA if measured is None else measured
    alphas = np.array(sorted(measured), dtype=float)
    slope, intercept = np.polyfit(np.log(alphas), [measured[a] for a in alphas], 1)
    return float((intercept + slope * math.log(alpha)) / alpha)


def _mean_rod_volume(alpha, diameters=DIAMETERS):
    d = np.asarray(diameters, dtype=float)
    return float(np.mean(spherocylinder_volume(alpha * d, d)))


def minimum_box_edge(alpha, box_rule="3l", diameters=DIAMETERS):
    """The smallest box edge the rule allows (d): ``3 l_max`` or ``2 (l_max + d_max)``."""
    l_max, d_max = alpha * max(diameters), max(diameters)
    if box_rule == "3l":
        return 3.0 * l_max
    if box_rule == "2(l+d)":
        return 2.0 * (l_max + d_max)
    raise ValueError(f"minimum_box_edge: box_rule = {box_rule!r} must be '3l' or '2(l+d)'")


def rods_for_box(alpha, phi=None, box_rule="3l", diameters=DIAMETERS, multiple=N_MULTIPLE):
    """The number of rods ``N`` of the N rule (module docstring).

    Parameters
    ----------
    alpha : float
        Aspect ratio.
    phi : float, optional
        Volume fraction at which the box must be large enough; :func:`jammed_phi_estimate` by default.
    box_rule : {"3l", "2(l+d)"}
        The minimum edge, :func:`minimum_box_edge`.
    diameters : tuple of float
        The species (50:50).
    multiple : int
        ``N`` is rounded up to a multiple of this.

    Returns
    -------
    int
        The smallest multiple of ``multiple`` with ``(N <V_sc> / phi)^(1/3) >= edge_min``.
    """
    phi = jammed_phi_estimate(alpha) if phi is None else float(phi)
    needed = phi * minimum_box_edge(alpha, box_rule, diameters) ** 3 / _mean_rod_volume(alpha, diameters)
    return int(multiple * math.ceil(needed / multiple))


def box_edge(n, alpha, phi, diameters=DIAMETERS):
    """Edge of the cubic box of ``n`` rods (50:50) at volume fraction ``phi`` (d)."""
    return float((n * _mean_rod_volume(alpha, diameters) / phi) ** (1 / 3))


def packing_cost(point):
    """The ordering key of a state point: ``N (1 + log10(1e-2 / p))``, cheap first.

    A heuristic: a packing's work grows with ``N`` and with the decades of
    pressure below 1e-2 the protocol has to go down (more rounds, slower FIRE
    near jamming).
    """
    depth = max(0.0, math.log10(1e-2 / point.pressure))
    return point.n * (1.0 + depth)


@dataclass(frozen=True)
class ReproductionConfig:
    """The reproduction run: state points, the N rule and the settings of every task.

    Attributes
    ----------
    alphas, pressures : tuple of float
        The paper's aspect ratios and target pressures.
    seeds : int
        Packings per state point (seeds 0 .. seeds-1).
    beyond : dict
        ``{alpha: pressures}`` of the "beyond the paper" state points.
    box_rule : {"3l", "2(l+d)"}
        The N rule's minimum box edge.
    n : dict, optional
        ``{alpha: N}`` overriding the rule (tiny test runs).
    low_pressure_phi : dict
        ``{alpha: (pressure, phi)}``: this alpha's points at target pressures
        below ``pressure`` take N from the rule at the volume fraction ``phi``
        instead of the grid's estimate (:data:`LOW_PRESSURE_PHI`; the grid's N
        at alphas not in it).
    settings : TaskSettings
        Minimiser (``method``: the project's default ``"rigid-lbfgs"``; any name
        :func:`openmm_sc.relax.minimize.minimize` accepts, e.g. ``"fire"``),
        platform, criterion, tolerances, moduli.
    stability_max_n : int
        The stability analysis runs up to this N (:func:`openmm_sc.analysis.stability.stability_analysis`
        with ``method="auto"``: dense Hessian up to 600 rods, coloured sparse Hessian
        and shift-invert up to 2000, above that the sparse Hessian's mode counts by
        inertia only). 8200 takes alpha = 40 under the ``2(l+d)`` rule
        (N = 8144); the sparse route was measured at N = 4480 (alpha = 10 tiled:
        410 force evaluations, 2.6 GB, about 8 CPU-minutes).
    zero_band : float
        The stability analysis's zero band (``zero_tolerance``, ``k_n`` units).
    narrower_zero_bands : tuple of float
        Where a packing is unstable by that band only through extra zero modes
        (no negative mode), its modes are counted again at these bands: pre-stress
        modes have eigenvalues of the order of the contact forces, about ``p``, so
        near jamming they can fall into a band fixed for larger pressures.
    nematic_limit : float
        ``S`` at or above which a packing counts as ordered.
    """

    alphas: tuple = PAPER_ALPHAS
    pressures: tuple = PAPER_PRESSURES
    seeds: int = 3
    beyond: dict = field(default_factory=lambda: dict(BEYOND))
    box_rule: str = "2(l+d)"
    n: dict = field(default_factory=dict)
    low_pressure_phi: dict = field(default_factory=lambda: dict(LOW_PRESSURE_PHI))
    settings: TaskSettings = field(default_factory=lambda: TaskSettings(
        relax=TaskSettings().relax.replace(preconditioner=ARCHIVE_PRECONDITIONER), moduli=True,
        strain_per_pressure=STRAIN_PER_PRESSURE))
    stability_max_n: int = 8200
    zero_band: float = ZERO_BAND
    narrower_zero_bands: tuple = NARROWER_ZERO_BANDS
    nematic_limit: float = NEMATIC_LIMIT

    def rods(self, alpha, pressure=None):
        """``N`` at this alpha (and target pressure): the override, or :func:`rods_for_box`.

        A point below the pressure of its alpha's entry in ``low_pressure_phi``
        takes the rule at that entry's volume fraction; every other point the
        rule at the grid's estimate.
        """
        if alpha in self.n:
            return int(self.n[alpha])
        return rods_for_box(alpha, phi=self.low_pressure_bound(alpha, pressure), box_rule=self.box_rule,
                            diameters=self.settings.compression.diameters)

    def low_pressure_bound(self, alpha, pressure):
        """The volume fraction the N rule takes at ``(alpha, pressure)`` from ``low_pressure_phi``, or None."""
        below, phi = self.low_pressure_phi.get(alpha, (0.0, None))
        return phi if pressure is not None and float(pressure) < below * (1.0 - 1e-9) else None

    def task_settings(self):
        """The sweep's settings (the box rule applied)."""
        compression = self.settings.compression
        small = self.box_rule != "3l" or compression.allow_small_box
        return self.settings.replace(compression=compression.replace(allow_small_box=small))

    def points(self, beyond=True):
        """Every state point and seed, cheapest first (:func:`packing_cost`; ties by alpha, then seed)."""
        pairs = [(a, p) for a in self.alphas for p in self.pressures]
        if beyond:
            pairs += [(float(a), p) for a, values in self.beyond.items() for p in values]
        points = [StatePoint(float(a), self.rods(a, p), seed, pressure=float(p)) for a, p in dict.fromkeys(pairs)
                  for seed in range(self.seeds)]
        return sorted(points, key=lambda q: (packing_cost(q), q.alpha, -q.pressure, q.seed))


def tiny_config(**changes):
    """A tiny reproduction for tests: alpha = 1, N = 64, p = 1e-2 and 3e-3, 2 seeds, Reference.

    The N rule with ``2(l+d)`` gives this N; alpha = 2 to 3 would need N of
    100 to 200 for the minimum-image limit, and already alpha = 1.5 (N = 96)
    took 8 minutes per packing on the loaded 2-core machine, against 20 s to
    1 minute at alpha = 1. Tolerances are loosened to 1e-7 and the moduli
    take 2 strain steps. The minimiser is FIRE with the absolute residual
    criterion, as when the test store ``tests/data/reproduction_tiny`` was made
    (a store refuses tasks of other settings). The nematic limit is 0.3: the largest eigenvalue of
    ``Q`` of 64 random axes is itself about 0.1 on average (it falls as ``N^-1/2``), so
    0.1 would call isotropic tiny packings ordered.
    """
    relax = RelaxSettings(method="fire", criteria=ConvergenceCriteria("residual", 1e-7, 1e-7), max_steps=400_000)
    settings = TaskSettings(compression=CompressionSettings(allow_small_box=True), relax=relax, moduli=True,
                            moduli_steps=2)
    values = dict(alphas=(1.0,), pressures=(1e-2, 3e-3), seeds=2, beyond={}, box_rule="2(l+d)",
                  settings=settings, stability_max_n=200, nematic_limit=0.3)
    values.update(changes)
    return ReproductionConfig(**values)


def run_reproduction(config, store, n_workers=None, client=None, progress=None, log=print, beyond=True,
                     stability=True):
    """Run (or resume) the reproduction into ``store``: the sweep, then :func:`stability_hook`.

    Parameters
    ----------
    config : ReproductionConfig
        What to run.
    store : str or Path
        The store directory; a rerun skips every finished task.
    n_workers, client, progress, log
        See :func:`openmm_sc.ensembles.run_sweep`.
    beyond : bool
        Include the "beyond the paper" state points.
    stability : bool
        Run the stability analysis afterwards.

    Returns
    -------
    (SweepReport, list of dict)
        The sweep's report and the stability rows.
    """
    report = run_sweep(config.points(beyond), store, config.task_settings(),
                       DaskCluster(client=client, n_workers=n_workers), progress=progress, log=log)
    rows = stability_hook(config, store) if stability else []
    return report, rows


# --- the archive: the store in git, without the contact tables ------------------------------------------------


def archive_store(store, archive):
    """Copy every task file of ``store`` that is new or changed into ``archive`` as a compact copy.

    The archive (committed, so that the run resumes on a
    fresh checkout) holds :func:`openmm_sc.io.store.compact_copy` copies: packing,
    analysis attributes, moduli, stability and task record, without the
    per-contact tables. A file is copied again when the store's is newer.

    Returns
    -------
    list of Path
        The archive files written.
    """
    def changed(source, target):
        return not target.exists() or target.stat().st_mtime < source.stat().st_mtime

    return _copy_task_files(store, archive, compact_copy, changed)


def restore_store(archive, store):
    """Copy the archive's task files that ``store`` lacks, or holds with less progress, into it.

    The run then skips finished tasks and resumes unfinished ones, a packing
    from the archived checkpoint (``/checkpoints/<name>``, see
    :mod:`openmm_sc.relax.checkpoint`). A store file is replaced only when it is
    not complete and the archive's is further along (:func:`task_progress`:
    more stages, or the same stages and a checkpoint of more evaluations).

    Returns
    -------
    list of Path
        The store files restored.
    """
    def behind(source, target):
        if not target.exists():
            return True
        held = task_progress(target)
        return not held[0] and held < task_progress(source)

    return _copy_task_files(archive, store, shutil.copy2, behind)


def task_progress(path):
    """How far a task file is: ``(complete, stages done, checkpoint evaluations)``, lowest for a damaged file.

    The checkpoint's evaluations count only before the packing stage
    (-1 without a checkpoint).
    """
    state, _, stages = task_state(path)
    if state == "corrupt":
        return (False, -1, -1)
    stored = None if "packing" in stages else read_checkpoint(path, Path(path).stem)
    return (state == "complete", len(stages), -1 if stored is None else stored[0].evaluations)


def _copy_task_files(source_dir, target_dir, copy, wanted):
    """``copy(source, target)`` every ``*.h5`` of ``source_dir`` into ``target_dir`` where ``wanted``; the targets."""
    target_dir, copied = Path(target_dir), []
    target_dir.mkdir(parents=True, exist_ok=True)
    for source in sorted(Path(source_dir).glob("*.h5")):
        target = target_dir / source.name
        if wanted(source, target):
            copy(source, target)
            copied.append(target)
    return copied


# --- beyond the paper: stability at the lowest pressures, the smallest dz ------------------------------------

STABILITY_COLUMNS = ("alpha", "target_pressure", "n", "seed", "name", "status", "dz", "n_degrees_of_freedom",
                     "n_contacts", "n_zero_modes", "n_expected_zero_modes", "n_negative_modes", "n_prestress_modes",
                     "stable", "method", "inertia_check", "hessian", "narrower_bands", "stable_at_narrowest_band")


def _stability_pressures(config):
    """Per alpha, the target pressures whose packings are analysed: the lowest of the grid, and the beyond points."""
    pressures = {float(a): {min(config.pressures)} for a in config.alphas}
    for alpha, values in config.beyond.items():
        pressures.setdefault(float(alpha), set()).update(float(v) for v in values)
    return {alpha: sorted(values, reverse=True) for alpha, values in pressures.items()}


def _stability_row(point, status, attributes=None, dz=math.nan, bands=None, current=True):
    """One row of ``stability.csv``.

    ``stable`` is "unknown" where the counts were flagged inconsistent, the Hessian was not the analytic one
    (rows stored before it, ``hessian`` missing: finite differences) or the row is not ``current`` (another zero
    band). ``narrower_bands`` holds the counts at the
    narrower zero bands (:func:`narrower_band_text`), "" where none were taken, and ``stable_at_narrowest_band``
    the verdict at the narrowest of them.
    """
    row = {"alpha": point.alpha, "target_pressure": point.pressure, "n": point.n, "seed": point.seed,
           "name": point.name, "status": status, "dz": dz}
    for key in STABILITY_COLUMNS[7:-2]:
        row[key] = (attributes or {}).get(key, math.nan)
    row["narrower_bands"] = narrower_band_text(bands)
    row["stable_at_narrowest_band"] = _stable_at_narrowest(bands, row["n_expected_zero_modes"])
    if attributes is not None and "hessian" not in attributes:
        row["hessian"] = "finite-difference"

    stale = attributes is not None and (not current or not _analytic(attributes))
    if row["inertia_check"] == INERTIA_INCONSISTENT or stale:
        row["stable"] = "unknown"
    return row


def _stable_at_narrowest(bands, expected):
    """At the narrowest of the narrower bands: no negative mode and no zero mode beyond ``expected`` ('' if none)."""
    if not bands:
        return ""
    order = int(np.argmin(np.atleast_1d(bands["zero_tolerance"])))
    zero, negative = np.atleast_1d(bands["n_zero_modes"])[order], np.atleast_1d(bands["n_negative_modes"])[order]
    return bool(negative == 0 and zero <= expected)


def narrower_band_text(bands):
    """The mode counts at narrower zero bands as text: ``"1e-08: 3561 zero, 0 negative; ..."`` ('' for None)."""
    if not bands:
        return ""
    counts = zip(np.atleast_1d(bands["zero_tolerance"]), np.atleast_1d(bands["n_zero_modes"]),
                 np.atleast_1d(bands["n_negative_modes"]), strict=True)
    return "; ".join(f"{band:g}: {int(zero)} zero, {int(negative)} negative" for band, zero, negative in counts)


def _analytic(attributes):
    """Whether a stored stability result used the analytic Hessian (finite differences are noise-bound at large L)."""
    return attributes.get("hessian") == "analytic"


def _current(attributes, zero_band=ZERO_BAND):
    """Whether a stored stability result used the analytic Hessian and the run's zero band."""
    band = float(attributes.get("zero_tolerance", math.nan))
    return _analytic(attributes) and math.isclose(band, zero_band, rel_tol=1e-9)


def only_extra_zero_modes(attributes):
    """Unstable by the zero band only through zero modes beyond the expected ones, with no negative mode."""
    return (attributes.get("n_negative_modes") == 0
            and attributes.get("n_zero_modes", 0) > attributes.get("n_expected_zero_modes", 0))


def _narrower_bands(config, path, point, attributes, stored, compute):
    """The counts at ``config.narrower_zero_bands`` of a point unstable only through extra zero modes.

    ``point`` is the packing's ``StatePoint``. The counts are read from
    ``/packings/<name>/analysis/stability/bands`` where stored at these bands,
    else computed (with ``compute``, up to ``config.stability_max_n`` rods) and
    stored (:func:`openmm_sc.io.store.write_zero_band_counts`); None where not
    needed or not available.
    """
    if not config.narrower_zero_bands or not only_extra_zero_modes(attributes):
        return None
    wanted = [float(band) for band in config.narrower_zero_bands]
    if stored is not None and np.allclose(np.atleast_1d(stored["zero_tolerance"]), wanted, rtol=1e-9, atol=0):
        return stored
    if not compute or point.n > config.stability_max_n:
        return None

    packing = read_packing(path, point.name)
    results = [stability_analysis(packing, zero_tolerance=band, method="auto") for band in config.narrower_zero_bands]
    counts = {"zero_tolerance": wanted,
              "n_zero_modes": [r.n_zero_modes for r in results],
              "n_negative_modes": [r.n_negative_modes for r in results]}
    write_zero_band_counts(path, point.name, counts)
    return counts


def stability_hook(config, store, compute=True):
    """The stability analysis at the lowest pressures and of the hypostatic packings.

    Every finished packing at each alpha's lowest grid pressure and beyond points is analysed, and so is every
    hypostatic packing (dz < 0) at the other pressures.

    Results go to ``/packings/<name>/analysis/stability`` of the task's file
    (:func:`openmm_sc.io.store.write_stability`); a packing that already has one
    from the analytic Hessian at the run's zero band is not analysed again, so a
    rerun resumes (one from the finite differences is analysed again). A
    packing unstable only through extra zero modes is counted again at the
    narrower bands (``config.narrower_zero_bands``; ``.../stability/bands``). Packings with more than
    ``config.stability_max_n`` rods are skipped (the sparse route's
    factorisation grows much faster than N), and so are unfinished tasks.

    Parameters
    ----------
    config : ReproductionConfig
        The run.
    store : str or Path
        Its store.
    compute : bool
        Analyse packings that lack the group (False: only read what is there).

    Returns
    -------
    list of dict
        One row per packing (:data:`STABILITY_COLUMNS`).
    """
    settings, rows, wanted = config.task_settings(), [], _stability_pressures(config)
    for alpha in sorted(wanted):
        pressures = sorted({*config.pressures, *wanted[alpha]}, reverse=True)
        for pressure, seed in ((pressure, seed) for pressure in pressures for seed in range(config.seeds)):
            point = StatePoint(alpha, config.rods(alpha, pressure), seed, pressure=pressure)
            path = task_path(store, point)
            finished = task_state(path, point, settings)[0] == "complete"
            if not finished:
                if pressure in wanted[alpha]:
                    rows.append(_stability_row(point, "no finished packing"))
                continue
            group = f"packings/{point.name}/analysis"
            groups = read_attributes(path)
            dz = float(groups[group].get("dz", math.nan))
            # Elsewhere on the grid only the hypostatic packings (z below z_c = 8 + 2 f): are they stable?
            if pressure not in wanted[alpha] and not dz < 0:
                continue
            stored = groups.get(f"{group}/stability")
            if stored is not None and _current(stored, config.zero_band):
                bands = _narrower_bands(config, path, point, stored, groups.get(f"{group}/stability/bands"), compute)
                rows.append(_stability_row(point, "done", stored, dz, bands))
            elif point.n > config.stability_max_n:
                rows.append(_stability_row(point, f"skipped: N > {config.stability_max_n}", dz=dz))
            elif compute:
                result = stability_analysis(read_packing(path, point.name), zero_tolerance=config.zero_band,
                                            method="auto")
                write_stability(path, point.name, result)
                bands = _narrower_bands(config, path, point, result.attributes(), None, compute)
                rows.append(_stability_row(point, "done", result.attributes(), dz, bands))
            elif stored is not None:
                stale = (f"zero band {stored.get('zero_tolerance')}" if _analytic(stored)
                         else "finite-difference Hessian")
                rows.append(_stability_row(point, f"stale: {stale}", stored, dz, current=False))
            else:
                rows.append(_stability_row(point, "not analysed", dz=dz))
    return rows


def smallest_dz(included):
    """The smallest ``dz`` of the included packings per alpha, with its packing's pressure and name.

    Returns
    -------
    list of dict
        ``alpha``, ``dz``, ``p``, ``target_pressure``, ``name``, sorted by alpha.
    """
    rows = []
    if not len(included):
        return rows
    for alpha, group in included.groupby("alpha"):
        best = group.loc[group["dz"].astype(float).idxmin()]
        rows.append({"alpha": float(alpha), "dz": float(best["dz"]), "p": float(best["p"]),
                     "target_pressure": float(best["target_pressure"]), "name": best["name"]})
    return rows


def box_check(included, config):
    """The smallest box edge reached per alpha and N, in units of the rule's minimum (>= 1: the rule holds).

    Returns
    -------
    list of dict
        ``alpha``, ``n``, ``phi_max``, ``edge``, ``edge_over_l_max``, ``edge_over_rule``.
    """
    rows = []
    if not len(included):
        return rows
    for (alpha, n), group in included.groupby(["alpha", "n"]):
        phi_max, n = float(group["phi"].astype(float).max()), int(n)
        edge = box_edge(n, float(alpha), phi_max, config.settings.compression.diameters)
        rows.append({"alpha": float(alpha), "n": n, "phi_max": phi_max, "edge": edge,
                     "edge_over_l_max": edge / (float(alpha) * max(config.settings.compression.diameters)),
                     "edge_over_rule": edge / minimum_box_edge(float(alpha), config.box_rule,
                                                               config.settings.compression.diameters)})
    return rows
