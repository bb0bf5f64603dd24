"""One settings object for a relaxation: RelaxSettings, CompressionSettings and the sweep's stored parameters."""

import pytest

from openmm_sc import CompressionSettings, ConvergenceCriteria, RelaxSettings, minimize, random_packing
from openmm_sc.ensembles import StatePoint, TaskSettings, run_task, task_parameters, task_path, task_state
from openmm_sc.model.packing import RodSimulation, random_rods

SMALL_BOX = CompressionSettings(allow_small_box=True)
# The keys every stored sweep task has (the archives are matched by them): the state point, then the settings.
STORED_KEYS = ["alpha", "n", "seed", "phi", "pressure", "phi_start", "diameters", "box_lengths", "allow_small_box",
               "pressure_tolerance", "max_pressure_rounds", "method", "platform", "precision", "criterion",
               "force_tolerance", "torque_tolerance", "max_steps", "max_time", "spring_constant",
               "parallel_threshold", "moduli", "strain_step", "moduli_steps", "polish", "strain_per_pressure",
               "checkpoint_interval"]


@pytest.mark.parametrize("changes, message", [
    (dict(method="newton"), "RelaxSettings: method = 'newton'"),
    (dict(max_steps=0), "RelaxSettings: max_steps = 0 must be a positive integer"),
    (dict(max_steps=True), "RelaxSettings: max_steps = True"),
    (dict(check_interval=2.5), "RelaxSettings: check_interval = 2.5"),
    (dict(stall_steps=0), "RelaxSettings: stall_steps = 0"),
    (dict(max_time=-1.0), "RelaxSettings: max_time = -1.0"),
    (dict(polish="yes"), "RelaxSettings: polish = 'yes'"),
    (dict(precision="quad"), "RelaxSettings: precision = 'quad'"),
    (dict(criteria="both"), "RelaxSettings: criteria = 'both' must be a ConvergenceCriteria"),
    (dict(preconditioner="jacobi"), "RelaxSettings: preconditioner = 'jacobi'"),
    (dict(method="fire", preconditioner="rod-blocks"), "RelaxSettings: preconditioner = 'rod-blocks' is for method"),
])
def test_bad_settings_are_refused_in_one_line_naming_the_field(changes, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as error:
        RelaxSettings(**changes)
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="RelaxSettings"):
        RelaxSettings().replace(**changes)


def test_compression_settings_refuse_a_bad_route():
    with pytest.raises(ValueError, match="pressure_method = 'staged'"):
        CompressionSettings(pressure_method="staged")
    with pytest.raises(ValueError, match="ladder_pressures need pressure_method = 'ladder'"):
        CompressionSettings(ladder_pressures=(1e-2,))
    with pytest.raises(ValueError, match="pressure_tolerance = 0.0"):
        SMALL_BOX.replace(pressure_tolerance=0.0)


def test_the_step_limit_of_the_settings_reaches_every_minimisation():
    capped = random_packing(60, 1.0, 0.7, 1, relax=RelaxSettings(max_steps=3), compression=SMALL_BOX)
    assert capped.metadata["stop_reason"] == "max_steps" and capped.metadata["steps"] == 3
    assert not capped.metadata["converged"]
    sim = RodSimulation(random_rods(60, 1.0, 0.7, 1, allow_small_box=True))
    result = minimize(sim.context, RelaxSettings(method="fire", max_steps=40, check_interval=20))
    assert result.method == "fire" and result.steps == 40 and result.stop_reason == "max_steps"


def test_minimize_refuses_what_only_rigid_lbfgs_takes():
    sim = RodSimulation(random_rods(40, 1.0, 0.3, 0, allow_small_box=True))
    with pytest.raises(TypeError, match="callback"):
        minimize(sim.context, RelaxSettings(method="fire"), callback=lambda *_: None)
    with pytest.raises(ValueError, match="pressure"):
        minimize(sim.context, RelaxSettings(method="lbfgs"), pressure=1e-3)
    with pytest.raises(TypeError, match="RelaxSettings"):
        minimize(sim.context, {"method": "fire"})


def test_stored_task_parameters_keep_their_flat_layout():
    point = StatePoint(2.0, 100, 1, pressure=1e-3)
    parameters = task_parameters(point, TaskSettings(relax=TaskSettings().relax.replace(preconditioner="none")))
    assert list(parameters) == STORED_KEYS
    # The default rigid-lbfgs runs with the rod blocks, so a default task records them; FIRE takes none.
    assert task_parameters(point, TaskSettings())["preconditioner"] == "rod-blocks"
    assert "preconditioner" not in task_parameters(point, TaskSettings(relax=TaskSettings().relax.replace(
        method="fire")))
    assert parameters["criterion"] == "both" and parameters["method"] == "rigid-lbfgs"
    assert parameters["diameters"] == [1.0, 1.4]
    # a setting off its default that the layout has no key for is added, and only then
    looser = TaskSettings(relax=TaskSettings().relax.replace(
        criteria=ConvergenceCriteria("both", relative_tolerance=1e-4), check_interval=50, preconditioner="none"))
    extra = task_parameters(point, looser)
    assert list(extra)[:len(STORED_KEYS)] == STORED_KEYS
    assert extra["relative_tolerance"] == 1e-4 and extra["check_interval"] == 50
    assert "volume_tolerance" not in extra and "fire_parameters" not in extra
    assert "preconditioner" not in extra
    blocks = task_parameters(point, TaskSettings(relax=RelaxSettings(preconditioner="rod-blocks")))
    assert list(blocks)[:len(STORED_KEYS)] == STORED_KEYS and blocks["preconditioner"] == "rod-blocks"
    assert RelaxSettings().effective_preconditioner == "rod-blocks"
    assert RelaxSettings(preconditioner="none").effective_preconditioner == "none"
    assert RelaxSettings(method="lbfgs").effective_preconditioner == "none"


def test_a_changed_tolerance_is_a_conflict_and_a_changed_check_interval_is_not(tmp_path):
    point = StatePoint(1.0, 40, 0, phi=0.2)
    settings = TaskSettings(compression=SMALL_BOX)
    assert run_task(tmp_path, point, settings).status == "complete"
    path = task_path(tmp_path, point)
    assert task_state(path, point, settings)[0] == "complete"
    interval = settings.replace(relax=settings.relax.replace(check_interval=50))
    assert task_state(path, point, interval)[0] == "complete"
    relative = settings.replace(relax=settings.relax.replace(criteria=ConvergenceCriteria("both",
                                                                                          relative_tolerance=1e-4)))
    state, detail, _ = task_state(path, point, relative)
    assert state == "conflict" and "relative_tolerance" in detail


def test_a_sweep_reaches_its_pressures_by_its_own_route():
    with pytest.raises(ValueError, match="TaskSettings: compression.pressure_method = 'ladder'"):
        TaskSettings(compression=CompressionSettings(pressure_method="ladder"))
