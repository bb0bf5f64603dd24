"""The quench protocol: a random start at phi minimised at fixed volume; unjammed by name; small boxes refused."""

import h5py
import numpy as np
import pytest

from openmm_sc.cli import main
from openmm_sc.model.packing import BoxTooSmallError, random_rods
from openmm_sc.protocols.compression import CompressionSettings
from openmm_sc.protocols.quench import UNJAMMED_PRESSURE, quench, quench_relax_settings
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.settings import RelaxSettings

# Short rods in a small box: alpha = 1, N = 64 (tolerances 1e-7 keep it to seconds on Reference).
RELAX = RelaxSettings(criteria=ConvergenceCriteria("residual", 1e-7, 1e-7))
START = CompressionSettings(allow_small_box=True)


def test_a_dense_quench_is_jammed_at_the_start_s_volume_fraction():
    packing = quench(64, 1.0, 0.72, 0, relax=RELAX, start=START)
    meta = packing.metadata
    assert meta["converged"] and meta["jammed"] and meta["protocol"] == "quench"
    assert meta["pressure"] > 1e3 * UNJAMMED_PRESSURE
    assert packing.phi == pytest.approx(0.72, rel=1e-9)  # fixed volume: the box is the start's
    start = random_rods(64, 1.0, 0.72, 0, allow_small_box=True)
    assert np.allclose(packing.box, start.box)


def test_a_quench_below_jamming_is_unjammed_with_zero_pressure():
    meta = quench(64, 1.0, 0.4, 0, relax=RELAX, start=START).metadata
    assert meta["converged"] and meta["jammed"] is False
    assert meta["pressure"] == 0.0 and meta["residual_pressure"] <= UNJAMMED_PRESSURE


def test_fire_with_the_paper_s_stop_rule_is_polished_in_its_own_basin():
    meta = quench(64, 1.0, 0.72, 0, minimiser="fire-paper", relax=RELAX, start=START).metadata
    assert meta["fire_steps"] > 0 and meta["minimiser"] == "fire-paper"
    assert meta["converged"] and meta["jammed"]
    # the polish only balances the forces of FIRE's minimum: its energy falls by little
    assert meta["energy"] <= meta["fire_energy"] * (1 + 1e-9)
    assert meta["energy"] >= 0.9 * meta["fire_energy"]


def test_minimisers_and_their_criteria():
    assert quench_relax_settings("fire-paper").criteria.criterion == "paper"
    assert quench_relax_settings("fire-paper").method == "fire"
    assert quench_relax_settings().criteria.criterion == "both"
    with pytest.raises(ValueError, match="minimiser = 'newton'"):
        quench(64, 1.0, 0.72, 0, minimiser="newton")


def test_a_box_below_the_minimum_image_is_refused_with_the_fewest_rods_that_fit():
    with pytest.raises(BoxTooSmallError) as refused:
        quench(100, 40.0, 0.1, 0, start=START)
    assert refused.value.fewest_rods > 100
    assert str(refused.value.fewest_rods) in str(refused.value)
    # that many rods fit
    random_rods(refused.value.fewest_rods, 40.0, 0.1, 0, allow_small_box=True)


def test_cli_pack_without_pressure_is_the_quench_and_names_an_unjammed_packing(tmp_path, capsys):
    out = tmp_path / "q.h5"
    status = main(["pack", "--n", "64", "--alpha", "1", "--phi", "0.4", "--seed", "0", "--out", str(out),
                   "--allow-small-box", "--criterion", "residual", "--force-tolerance", "1e-7",
                   "--torque-tolerance", "1e-7"])
    assert status == 0
    assert "unjammed" in capsys.readouterr().out
    with h5py.File(out, "r") as h5:
        attrs = h5["packings/alpha1_phi0.4_n64_seed0"].attrs
        assert attrs["protocol"] == "quench" and not attrs["jammed"] and attrs["pressure"] == 0.0


def test_a_ladder_runs_cheapest_first_stops_below_jamming_and_resumes(tmp_path):
    """Rungs 0.72 (jammed), 0.4 (unjammed), 0.3: the ladder ends at 0.4, records it, and a rerun redoes nothing."""
    from heussinger2020.quench import QuenchConfig, quench_packings, read_ladders, run_ladders, update_ladder_record
    from openmm_sc.ensembles import TaskSettings
    from openmm_sc.io.table import read_store

    relax = TaskSettings().relax.replace(criteria=ConvergenceCriteria("both", 1e-7, 1e-7))
    config = QuenchConfig(ladders={1.0: (0.72, 0.4, 0.3)}, seeds=2,
                          settings=TaskSettings(compression=START, relax=relax))
    lines = []
    record = run_ladders(config, tmp_path, log=lines.append)
    entry = record["1"]
    assert entry["finished"] == [0.72, 0.4] and entry["jammed_fraction"] == {"0.72": 1.0, "0.4": 0.0}
    assert "0.4" in entry["stopped"] and read_ladders(tmp_path) == record
    assert len(lines) == 4 and not list(tmp_path.glob("*phi0.3_*"))
    packings = quench_packings(read_store(tmp_path, warn=False)[0])
    assert set(packings["protocol"]) == {"quench"}
    assert (packings[packings["target_phi"] == 0.4]["p"] == 0).all()
    again = []
    run_ladders(config, tmp_path, log=again.append)
    assert all("skipped" in line for line in again)
    # A record clobbered by another process (a stale copy of other alphas) is rebuilt from the task files alone.
    (tmp_path / "ladders.json").write_text('{"1": {"finished": [], "rungs": [], "jammed_fraction": {}}, "9": {}}')
    rebuilt = update_ladder_record(config, tmp_path)
    assert rebuilt["1"] == entry and rebuilt["9"] == {}
    # A rung with an unfinished task ends the record there.
    (tmp_path / f"alpha1_phi0.4_n{config.point(1.0, 0.4, 1).n}_seed1.h5").unlink()
    assert update_ladder_record(config, tmp_path)["1"]["finished"] == [0.72]


def test_the_minimiser_statement_counts_shifts_beyond_the_seed_spread():
    import pandas as pd

    from heussinger2020.protocols import minimiser_statement

    rung = pd.DataFrame({"alpha": 10.0, "target_phi": 0.44, "z": [10.0, 10.2, 10.4], "z_end_fraction": [0.35] * 3,
                         "f": [0.70, 0.72, 0.74], "p": [1e-3, 1.1e-3, 1.2e-3]})
    base = {"alpha": 10.0, "phi": 0.44, "seed": 0, "z_end_fraction": 0.35, "f": 0.72, "p": 1.1e-3}
    checks = {"minimiser": [{**base, "minimiser": "rigid-lbfgs", "z": 10.2},
                            {**base, "minimiser": "fire-paper", "z": 9.7}]}
    text = minimiser_statement(checks, rung)
    assert "1 of 4" in text and "belong to FIRE's packings" in text
    assert "not run yet" in minimiser_statement({}, rung)


def test_the_verdicts_move_to_the_fire_quench_only_when_it_covers_every_alpha():
    import pandas as pd

    from heussinger2020.protocols import FIRE_POINTS_PER_ALPHA, FIRE_PROTOCOL, verdict_minimiser_text

    alphas = [10.0, 40.0]
    partial = pd.DataFrame({"alpha": [10.0] * FIRE_POINTS_PER_ALPHA + [40.0] * (FIRE_POINTS_PER_ALPHA - 1)})
    assert "cover alpha = 10 so far" in verdict_minimiser_text(partial, alphas)
    assert "cover alpha = none so far" in verdict_minimiser_text(None, alphas)
    full = pd.DataFrame({"alpha": [10.0, 40.0] * FIRE_POINTS_PER_ALPHA})
    assert f"`{FIRE_PROTOCOL}` column's" in verdict_minimiser_text(full, alphas)


def test_the_verdict_statement_groups_claims_by_the_columns_that_agree():
    from heussinger2020.claims import ClaimResult
    from heussinger2020.protocols import verdict_statement

    def results(*verdicts):
        return [ClaimResult(claim=f"claim {i}", measured="", verdict=v, rule="") for i, v in enumerate(verdicts)]

    text = verdict_statement({"quench (FIRE)": results("agree", "agree", "disagree", "no power"),
                              "quench": results("agree", "disagree", "disagree", "agree"),
                              "compression": results("agree", "disagree", "disagree", "agree")})
    lines = text.splitlines()
    assert lines[0] == "- Hold for every column (quench (FIRE), quench, compression): claim 0."
    assert "- Hold for quench (FIRE) only: claim 1." in lines and "- Hold for none: claim 2." in lines
    assert lines[-1].startswith("- Not decided") and "claim 3 (quench (FIRE): no power" in lines[-1]


def test_the_quench_ladder_strains_by_its_measured_pressure():
    """The ladder's tasks measure K and mu with the table's rule: 1e-4 of the pressure each quench measured."""
    from heussinger2020.config import STRAIN_PER_PRESSURE
    from heussinger2020.quench import QuenchConfig

    config = QuenchConfig()
    point = config.point(40.0, 0.105, 0)
    assert config.settings.moduli and config.settings.strain_per_pressure == STRAIN_PER_PRESSURE
    assert config.settings.strain_step_at(point, pressure=2e-4) == 2e-4 * STRAIN_PER_PRESSURE


def test_a_rung_can_have_more_seeds_than_the_ladder():
    from heussinger2020.quench import QuenchConfig

    config = QuenchConfig(ladders={1.0: (0.72, 0.5)}, seeds=2, rung_seeds={(1.0, 0.72): 4})
    assert [p.seed for p in config.points()] == [0, 1, 2, 3, 0, 1]
    assert config.seeds_at(1.0, 0.5) == 2 and QuenchConfig().seeds_at(40.0, 0.105) == 5


def test_the_fire_ladders_are_the_same_tasks_with_the_papers_minimiser():
    from heussinger2020.quench import QuenchConfig, quench_task_settings
    from openmm_sc.ensembles.task import task_parameters

    fire, default = quench_task_settings("fire-paper"), quench_task_settings()
    assert fire.minimiser == "fire-paper" and default.minimiser == "rigid-lbfgs"
    point = QuenchConfig().point(10.0, 0.44, 0)
    fire_parameters, default_parameters = task_parameters(point, fire), task_parameters(point, default)
    assert fire_parameters.pop("minimiser") == "fire-paper" and "minimiser" not in default_parameters
    assert fire_parameters == default_parameters


def test_the_fresh_packing_is_judged_against_the_rows_of_three_and_of_all_seeds():
    import pandas as pd

    from heussinger2020.protocols import fresh_rows

    z = [8.0, 8.1, 8.2, 7.0, 9.2]  # seeds 0-2: spread 0.1; seeds 0-4: spread 0.75
    packings = pd.DataFrame({"alpha": 40.0, "target_phi": 0.105, "jammed": True, "seed": range(5), "z": z})
    checks = {"fresh": [{"alpha": 40.0, "phi": 0.105, "n": 10, "seed": 101, "quantity": "z", "value": 7.5}]}
    three, every = fresh_rows(checks, packings)
    assert three["row_seeds"].startswith("0-2") and three["seed_spread"] == pytest.approx(0.1)
    assert three["spreads_off"] == pytest.approx(6.0) and three["within_3_spreads"] is False
    assert every["row_seeds"].startswith("0-4") and every["row_mean"] == pytest.approx(np.mean(z))
    assert every["within_3_spreads"] is True
