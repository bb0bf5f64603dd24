"""Both protocols side by side on the page: the quench's ladders, the claim table per protocol, the checks.

The compression (the reproduction's sweep: a random start at the
random-contact phi, the enthalpy minimised at a target pressure, so the box
shrinks) and the quench (the paper's: a random start at the state point's
phi, minimised at fixed volume; :mod:`heussinger2020.quench`) are summarised
and judged separately, by the same rules (:mod:`heussinger2020.claims`).
The checks of the quench (the minimiser, the paired starts, a fresh packing)
are read from ``<quench archive>/checks.json`` where they have been run
(:mod:`heussinger2020.quench_checks`, :func:`~heussinger2020.quench_checks.read_checks`).
"""

import math
from pathlib import Path

import numpy as np

from heussinger2020.claims import RATTLER_CONVENTION, evaluate_claims
from heussinger2020.quench import QUENCH_SEEDS, UNJAMMED_PRESSURE, QuenchConfig, quench_packings, read_ladders
from heussinger2020.summary import split_packings, state_point_summary
from heussinger2020.tables import markdown_table

PROTOCOLS = ("quench", "compression")
FIRE_PROTOCOL = "quench (FIRE)"
"""The claim column of the quench ladders minimised with the paper's FIRE (``--minimiser fire-paper``)."""
FIRE_POINTS_PER_ALPHA = 5
"""State points a FIRE ladder needs at every alpha before the verdicts are read from :data:`FIRE_PROTOCOL`."""


def read_quench(store, nematic_limit, pressure_tolerance):
    """A quench store's packings (as quenches), the ones that count, the excluded ones and the state points.

    Returns
    -------
    (pandas.DataFrame, pandas.DataFrame, list of dict, pandas.DataFrame)
        Every packing, the counted ones, the excluded entries, the state-point summary.
    """
    import pandas as pd

    from openmm_sc.io.table import read_store

    if store is None or not Path(store).is_dir() or not any(Path(store).glob("*.h5")):
        empty = pd.DataFrame()
        return empty, empty, [], state_point_summary(empty)
    packings, _ = read_store(store, warn=False)
    packings = quench_packings(packings)
    included, excluded = split_packings(packings, nematic_limit, pressure_tolerance)
    if len(included):
        included = included.assign(protocol="quench")
    return packings, included, excluded, state_point_summary(included)


def claims_by_protocol(included_by_protocol):
    """``{protocol: [ClaimResult, ...]}`` for each protocol's counted packings (the rules of the claims module)."""
    return {name: evaluate_claims(frame) for name, frame in included_by_protocol.items()}


def ladder_rows(packings, config=None):
    """One row per rung of the quench ladders: N, seeds finished, jammed fraction, and the jammed ones' p and dz.

    Parameters
    ----------
    packings : pandas.DataFrame
        Every quench packing (:func:`read_quench`).
    config : QuenchConfig, optional
        The ladders (rungs not yet run are listed with 0 seeds).
    """
    config = QuenchConfig() if config is None else config
    rows = []
    for alpha, rungs in config.ladders.items():
        for phi in rungs:
            mine = packings[(packings["alpha"] == alpha) & (np.abs(packings["target_phi"] - phi) < 1e-9)] \
                if len(packings) else packings
            jammed = mine[mine["jammed"].astype(bool)] if len(mine) else mine
            p = jammed["p"].to_numpy(dtype=float) if len(jammed) else np.array([])
            dz = jammed["dz"].to_numpy(dtype=float) if len(jammed) else np.array([])
            rows.append({"alpha": alpha, "phi": phi, "n": config.point(alpha, phi, 0).n, "seeds": len(mine),
                         "jammed_fraction": len(jammed) / len(mine) if len(mine) else math.nan,
                         "p_min": float(p.min()) if len(p) else math.nan,
                         "p_max": float(p.max()) if len(p) else math.nan,
                         "dz_min": float(dz.min()) if len(dz) else math.nan,
                         "dz_mean": float(dz.mean()) if len(dz) else math.nan})
    return rows


def verdict_statement(claims):
    """A plain statement of which claims hold for which protocol (the claim tables' verdicts).

    Claims decided (``agree`` or ``disagree``) in every column are grouped by the columns where they agree;
    the rest are listed as not decided, with each column's verdict.
    """
    names = [result.claim for result in next(iter(claims.values()))]
    columns = list(claims)
    groups, undecided = {}, []
    for index, name in enumerate(names):
        verdicts = {column: claims[column][index].verdict for column in columns}
        if all(v in ("agree", "disagree") for v in verdicts.values()):
            groups.setdefault(tuple(c for c in columns if verdicts[c] == "agree"), []).append(name)
        else:
            undecided.append(f"{name} ({', '.join(f'{c}: {v}' for c, v in verdicts.items())})")

    def title(agree):
        if len(agree) == len(columns):
            return f"Hold for every column ({', '.join(columns)})"
        return f"Hold for {' and '.join(agree)} only" if agree else "Hold for none"

    order = sorted(groups, key=lambda agree: (-len(agree), [columns.index(c) for c in agree]))
    lines = [f"- {title(agree)}: {'; '.join(groups[agree])}." for agree in order]
    lines.append(f"- Not decided (no power, or too few data) in at least one column: "
                 f"{'; '.join(undecided) if undecided else 'none'}.")
    return "\n".join(lines)


def fresh_rows(checks, packings):
    """The fresh packing's values judged against its rung's row: seeds 0-2 (every rung's), and all the rung's seeds.

    Parameters
    ----------
    checks : dict
        :func:`read_checks`: its ``fresh`` rows hold the fresh packing's values.
    packings : pandas.DataFrame
        Every quench packing (:func:`read_quench`).

    Returns
    -------
    list of dict
        Per quantity and row: the value, the row's seeds, mean and seed spread
        (standard deviation, ``ddof = 1``) and whether the value lies within
        :data:`~heussinger2020.quench_checks.FRESH_SPREADS` spreads of the mean.
    """
    from heussinger2020.quench_checks import FRESH_SPREADS

    rows = []
    for entry in checks.get("fresh", []):
        alpha, phi = entry["alpha"], entry["phi"]
        rung = packings[(packings["alpha"] == alpha) & (np.abs(packings["target_phi"] - phi) < 1e-9)
                        & packings["jammed"].astype(bool)] if packings is not None and len(packings) else None
        for seeds in dict.fromkeys((QUENCH_SEEDS, QuenchConfig().seeds_at(alpha, phi))):
            values = rung[rung["seed"] < seeds][entry["quantity"]].to_numpy(dtype=float) if rung is not None else []
            mean = float(np.mean(values)) if len(values) else math.nan
            spread = float(np.std(values, ddof=1)) if len(values) > 1 else math.nan
            rows.append({**{key: entry[key] for key in ("alpha", "phi", "n", "seed", "quantity", "value")},
                         "row_seeds": f"0-{seeds - 1} ({len(values)} jammed)", "row_mean": mean,
                         "seed_spread": spread,
                         "spreads_off": abs(entry["value"] - mean) / spread if spread > 0 else math.nan,
                         "within_3_spreads": bool(abs(entry["value"] - mean) <= FRESH_SPREADS * spread)
                         if math.isfinite(spread) else None})
    return rows


def _checks_text(checks, packings=None):
    checks = {**checks, "fresh": fresh_rows(checks, packings)}
    parts = []
    for title, key, columns in (
            ("Minimiser check: FIRE with the paper's stop rule (then the quasi-Newton method to `both` in FIRE's "
             "basin) against rigid-lbfgs, from the same starts", "minimiser",
             ["alpha", "phi", "n", "seed", "minimiser", "converged", "p", "z", "z_end_fraction", "f", "dz",
              "energy", "steps"]),
            ("Paired starts: the same random start quenched at its phi, and compressed by the enthalpy at the "
             "quench's measured p", "paired",
             ["alpha", "phi_start", "n", "seed", "route", "converged", "phi", "p", "z", "z_end_fraction", "f",
              "dz"]),
            ("Fresh packing in the quench protocol (a seed no row uses)", "fresh",
             ["alpha", "phi", "n", "seed", "quantity", "value", "row_seeds", "row_mean", "seed_spread", "spreads_off",
              "within_3_spreads"]),
            ("The moduli's strain step: the compression's seed-0 packing at p = 1e-3 strained at the table's step "
             "(1e-4 p) and the paper's (1e-5); `python examples/heussinger2020 strain-check`", "strain",
             ["alpha", "n", "step_name", "strain_step", "K", "K_fit_error", "K_contacts_changed", "mu",
              "mu_fit_error", "mu_contacts_changed", "converged"])):
        rows = checks.get(key, [])
        table = markdown_table(rows, columns) if rows else "Not run yet (see below for the command)."
        parts.append(f"### {title}\n\n{table}")
    return "\n\n".join(parts)


FIGURE_CAPTIONS = {
    "protocols_end_fraction": "z_e/z at jamming against alpha: the quench by rigid-lbfgs (filled circles) and by "
                              "the paper's FIRE (triangles, where its ladders have run) and the compression (open "
                              "squares), bootstrap errors; the paper's alpha^-2 and the random-contact line of each "
                              "counting convention drawn and named.",
    "protocols_f0": "f_0 against alpha, both protocols (the quench by either minimiser), with the paper's alpha^-2.",
    "protocols_pressure": "p against dz (over the rods with contacts), colour alpha, symbol protocol; t = 1 and "
                          "t = 1.5 drawn.",
    "protocols_f_dz": "f against dz, both protocols.",
    "protocols_bulk": "K against dz (over the rods with contacts), both protocols, with the paper's K = 0.0015 dz; "
                      "the quench strained by 1e-4 of its measured p per step.",
}


MINIMISER_QUANTITIES = ("z", "z_end_fraction", "f", "p")


def minimiser_statement(checks, packings):
    """Whether FIRE (the paper's stop rule) moved the observables beyond the seed spread of the rung, in words.

    For each start of the minimiser check, FIRE's value minus rigid-lbfgs's, against the standard deviation
    over the rung's rigid-lbfgs seeds.
    """
    rows = checks.get("minimiser", [])
    if not rows or packings is None or not len(packings):
        return ("The minimiser check has not run yet, so whether the paper's minimiser would move these verdicts "
                "is open.")
    beyond, total, parts = 0, 0, []
    by_start = {}
    for row in rows:
        by_start.setdefault((row["alpha"], row["phi"], row["seed"]), {})[row["minimiser"]] = row
    for (alpha, phi, seed), pair in sorted(by_start.items()):
        if {"fire-paper", "rigid-lbfgs"} - set(pair):
            continue
        rung = packings[(packings["alpha"] == alpha) & (np.abs(packings["target_phi"] - phi) < 1e-9)]
        for quantity in MINIMISER_QUANTITIES:
            spread = float(np.std(rung[quantity].to_numpy(dtype=float), ddof=1)) if len(rung) > 1 else math.nan
            shift = pair["fire-paper"][quantity] - pair["rigid-lbfgs"][quantity]
            total += 1
            beyond += bool(math.isfinite(spread) and abs(shift) > spread)
        parts.append(f"alpha = {alpha:g}, phi = {phi:g}, seed {seed}")
    return (f"Minimiser check ({'; '.join(parts)}): FIRE moved {beyond} of {total} values of "
            f"{', '.join(MINIMISER_QUANTITIES)} by more than one seed spread of the rung. "
            + ("Where it does, the paper's claims belong to FIRE's packings." if beyond else
               "Within the seed spread, the minimiser does not decide the verdicts."))


def _rung_seeds_text():
    from heussinger2020.quench_checks import FRESH

    def why(alpha, phi):
        if (alpha, phi) == FRESH[:2]:
            return "the fresh-packing check's row"
        return "near jamming, where only some starts jam"

    more = QuenchConfig().rung_seeds
    return "; ".join(f"{n} at alpha = {a:g}, phi = {phi:g}, {why(a, phi)}" for (a, phi), n in
                     more.items()) or "every rung alike"


def _quench_points_text(summary):
    if summary is None or not len(summary):
        return "No jammed quench packing yet."
    return markdown_table(summary.to_dict("records"), ["alpha", "target_phi", "n", "seeds", "p", "z", "z_nonrattler",
                                                       "dz", "dz_nonrattler", "z_e_fraction", "f", "n_rattlers",
                                                       "nematic_order"])


def _figures_text(figures):
    return "\n\n".join(f"![{name}]({path})\n\n*{FIGURE_CAPTIONS.get(name, name)}*"
                       for name, path in figures.items())


def fire_coverage(fire_summary, alphas):
    """The alphas of ``alphas`` whose FIRE ladder has at least :data:`FIRE_POINTS_PER_ALPHA` state points."""
    if fire_summary is None or not len(fire_summary):
        return []
    counts = fire_summary.groupby("alpha").size()
    return [float(a) for a in alphas if counts.get(float(a), 0) >= FIRE_POINTS_PER_ALPHA]


def verdict_minimiser_text(fire_summary, alphas):
    """Which minimiser's quench the verdicts on the paper's claims are read from, and why."""
    covered = fire_coverage(fire_summary, alphas)
    if len(covered) == len(alphas):
        return (f"The verdicts on the paper's claims are the `{FIRE_PROTOCOL}` column's: FIRE with the paper's stop "
                "rule is the paper's minimiser, and the minimiser check below finds that it moves the observables "
                "beyond the seed spread. The rigid-lbfgs quench and the compression stand beside it.")
    have = ", ".join(f"{a:g}" for a in covered) or "none"
    return (f"The quench ladders with the paper's FIRE cover alpha = {have} so far (each needs "
            f"{FIRE_POINTS_PER_ALPHA} state points; of {', '.join(f'{a:g}' for a in alphas)}). Until they cover "
            "every alpha, the quench verdicts are the rigid-lbfgs quench's, which is not quite the paper's "
            "experiment wherever the minimiser check below finds FIRE moving a value beyond the seed spread.")


def _fire_text(fire, commands):
    """The FIRE ladders' section: the command, the ladder table and the state points ('' without a store)."""
    if not fire or fire.get("store") in (None, "None"):
        return ""
    packings, summary = fire.get("packings"), fire.get("summary")
    ladders = [row for row in (ladder_rows(packings) if packings is not None and len(packings) else []) if row["seeds"]]
    table = markdown_table(ladders, ["alpha", "phi", "n", "seeds", "jammed_fraction", "p_min", "p_max", "dz_min",
                                     "dz_mean"]) if ladders else "No FIRE quench has finished yet."
    return f"""### The quench with the paper's FIRE

The same ladders and starts, each minimised by FIRE with the paper's stop rule and then by rigid-lbfgs to `both`
in the basin FIRE found (store `{fire['store']}`; resumable, archived in `examples/heussinger2020/data/quench-fire`):

    {commands['fire']}

{table}

{_quench_points_text(summary)}
"""


def protocols_markdown(claims, quench_packings_frame, quench_store, checks, commands, figures=None, summary=None,
                       fire=None):
    """The page's section on the two protocols.

    Parameters
    ----------
    claims : dict
        :func:`claims_by_protocol`.
    quench_packings_frame : pandas.DataFrame
        Every quench packing.
    quench_store : str
        Where they were read from.
    checks : dict
        :func:`read_checks`.
    commands : dict
        ``run``, ``archive``, ``checks`` and ``fresh``: the commands to print.
    figures : dict, optional
        ``{name: path relative to the page}`` of :func:`heussinger2020.figures.write_figures`.
    summary : pandas.DataFrame, optional
        The quench's state points (:func:`read_quench`).
    fire : dict, optional
        The FIRE ladders: ``packings``, ``store`` and ``summary`` as for the quench.
    """
    from heussinger2020.claims import claims_markdown

    ladders = ladder_rows(quench_packings_frame)
    table = markdown_table(ladders, ["alpha", "phi", "n", "seeds", "jammed_fraction", "p_min", "p_max", "dz_min",
                                     "dz_mean"])
    record = read_ladders(quench_store) if quench_store and Path(quench_store).is_dir() else {}
    stopped = [f"alpha = {a}: {e['stopped']}" for a, e in record.items() if e.get("stopped")]
    return f"""## The paper's protocol: the quench, beside the compression

The paper makes each packing by a quench at fixed volume: a random start at the state point's phi, minimised
in a fixed box. The reproduction's grid above compresses instead (a random start at the random-contact phi of
Eq. (9), the enthalpy minimised at the target pressure, so the box shrinks). Both are run here and judged
separately by the same rules. The quench runs as ladders of phi per alpha, {QuenchConfig().seeds} seeds per rung
({_rung_seeds_text()}), N by the same N rule at the rung's phi, rigid-lbfgs to the criterion `both`, then
strained for K and mu by 1e-4 of the measured p per step (store `{quench_store}`):

    {commands['run']}

(resumable: the same command skips every finished packing; `{commands['archive']}` archives the store). A
packing whose pressure is below {UNJAMMED_PRESSURE:g} is unjammed (the quench relaxed every overlap) and is
stored with p = 0; a rung without a jammed packing ends its ladder.
{' '.join(stopped) or 'No ladder has ended early.'}

{table}

The quench's state points (the jammed packings; `summary.csv` holds them with `protocol = quench`), z and dz over
all rods and over the rods with contacts:

{_quench_points_text(summary)}

### The claims, per protocol

Rules (`examples/heussinger2020/claims.py`, tested on synthetic packings with a known answer in
`tests/test_claims.py`, written before the quench's data): values at jamming (f_0, z_e/z at jamming, z_0, K_0)
are the dz = 0 intercepts of lines through each alpha's 3 lowest-dz state points, never means pooled over
pressures; every exponent, intercept and offset has a seeded bootstrap error over packings (a packing carries
its x and its y, so the errors of both variables enter); each fit weighs its points by the effective variance
of the seed spreads of y and x, never by the spread of a control variable (the compression's p around its
target); an exponent whose 2-sigma interval also holds the paper's exponent +- 1 is reported as **no power**.
Rattlers: {RATTLER_CONVENTION}. `summary.csv` gives z and dz over all rods (`z`, `dz`) and over the rods with
contacts (`z_nonrattler`, `dz_nonrattler`). The scan's own acceptance range of the collapse (s(a) <= 2 s_min)
accepts wrong exponents on synthetic data; it is printed but does not judge.

{claims_markdown(claims)}

{_figures_text(figures or {})}

Which claims hold for which protocol:

{verdict_statement(claims)}

{verdict_minimiser_text((fire or {}).get("summary"), list(QuenchConfig().ladders))}
{minimiser_statement(checks, quench_packings_frame)}

{_fire_text(fire, commands)}

{_checks_text(checks, quench_packings_frame)}

Checks command (resumable, into the quench archive's `checks.json`):

    {commands['checks']}

Fresh-packing check (a seed that no row uses, at an alpha = 40 rung):

    {commands['fresh']}
"""
