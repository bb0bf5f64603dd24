"""The quasi-Newton minimiser in rigid-body coordinates and the enthalpy minimisation."""

import h5py
import numpy as np
import openmm
import pytest
from test_fire import caged_rod

import openmm_sc as sc
from openmm_sc.io.store import read_packing, write_packing
from openmm_sc.model.contacts import pressure_tensor
from openmm_sc.model.packing import RodSimulation, box_volume, random_rods
from openmm_sc.model.rods import find_spherocylinder_force
from openmm_sc.protocols.compression import CompressionSettings, random_packing
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.minimize import minimize
from openmm_sc.relax.rigid_lbfgs import (
    CurvatureMemory,
    Progress,
    RigidRodObjective,
    _quasi_newton_step,
    minimize_rigid_lbfgs,
)
from openmm_sc.relax.rod_preconditioner import IdentityMap
from openmm_sc.relax.settings import RelaxSettings

SMALL_BOX = CompressionSettings(allow_small_box=True)


class QuadraticBowl:
    """``0.5 sum c_i (x_i - x0_i)^2`` with the objective interface the quasi-Newton step uses (no box, no limits)."""

    def __init__(self, curvatures, centre):
        self.curvatures, self.centre = np.asarray(curvatures, dtype=float), np.asarray(centre, dtype=float)

    def __call__(self, x):
        gradient = self.curvatures * (x - self.centre)
        return 0.5 * float(np.sum(gradient * (x - self.centre))), gradient, None

    def project(self, direction):
        return direction

    def largest_step(self, coordinates, direction, max_move):
        return np.inf

    def rebase(self, coordinates, evaluation):
        return coordinates


def bowl_descent(bowl, x0, gradient_tolerance, memory=20, max_iterations=1000):
    """Rigid L-BFGS's own iteration (direction, line search, curvature pair) on a bowl until ``max |g| < tol``."""
    x, state, curvature = np.array(x0, dtype=float), Progress(), CurvatureMemory(memory)
    value, gradient, _ = bowl(x)
    state.evaluations = 1
    for iteration in range(max_iterations):
        if np.max(np.abs(gradient)) < gradient_tolerance:
            return x, iteration, state.evaluations, True
        step = _quasi_newton_step(bowl, x, value, gradient, gradient, curvature, IdentityMap(), np.inf, 1e-12, state)
        if step is None:
            break
        x, value, gradient, _, _ = step
    return x, max_iterations, state.evaluations, False


def test_round_quadratic_bowl_converges_in_one_or_two_iterations():
    x, iterations, evaluations, converged = bowl_descent(QuadraticBowl(np.full(6, 2.0), np.arange(6.0)),
                                                         np.zeros(6), 1e-12)
    assert converged and iterations <= 2 and np.allclose(x, np.arange(6.0), atol=1e-12)


def test_elongated_quadratic_bowl_converges_in_a_few_iterations_per_dimension():
    curvatures = np.geomspace(1.0, 100.0, 10)
    x, iterations, evaluations, converged = bowl_descent(QuadraticBowl(curvatures, np.arange(10.0)),
                                                         np.zeros(10), 1e-10)
    assert converged and iterations <= 30 and evaluations <= 40
    assert np.allclose(x, np.arange(10.0), atol=1e-9)


def test_crossing_rod_relaxes_to_touching_by_rotating():
    system, context = caged_rod(30.0)
    result = minimize(context, RelaxSettings(method="rigid-lbfgs", max_steps=200))
    assert result.converged and result.method == "rigid-lbfgs" and result.energy < 1e-16
    frames = sc.rod_frames(system, context.getState(getPositions=True).getPositions(asNumpy=True)._value)
    tilt = np.degrees(np.arcsin(abs(frames.axes[0, 1])))
    assert tilt < np.degrees(np.arcsin(0.1 / 1.5)) + 1e-6
    assert frames.lengths[0] == pytest.approx(3.0, abs=1e-12)


@pytest.fixture(scope="module")
def relaxed():
    """A random start relaxed by rigid L-BFGS (N = 120, alpha = 2)."""
    sim = RodSimulation(random_rods(120, 2.0, 0.72, seed=5, allow_small_box=True))
    x0 = sim.positions()
    result = minimize(sim.context, RelaxSettings(method="rigid-lbfgs", max_steps=20000))
    return sim, x0, result


def test_rod_lengths_are_exact_after_minimisation(relaxed):
    sim, x0, result = relaxed
    assert result.converged and result.max_force < 1e-9 and result.max_torque < 1e-9
    x = sim.positions()
    top = sim.topology
    before = np.linalg.norm(x0[top.real2] - x0[top.real1], axis=1)
    after = np.linalg.norm(x[top.real2] - x[top.real1], axis=1)
    assert np.max(np.abs(after - before)) < 1e-12
    lengths = sc.rod_frames(sim.system, x).lengths
    assert np.max(np.abs(lengths - 2.0 * top.diameters)) < 1e-12


def test_result_reports_both_residuals(relaxed):
    sim, _, result = relaxed
    contacts = sim.contacts()
    assert result.mean_contact_force == pytest.approx(np.mean(np.linalg.norm(contacts.force, axis=1)), rel=1e-12)
    assert 0 < result.relative_residual < 1e-9 / result.mean_contact_force * 10
    assert result.evaluations >= result.steps > 0


def test_quasi_newton_and_fire_reach_the_same_minimum_from_nearby():
    start = random_packing(120, 2.0, 0.5, seed=2, pressure=3e-3, compression=SMALL_BOX)
    assert start.metadata["converged"]
    rng = np.random.default_rng(7)
    start.centers = start.centers + 1e-6 * rng.normal(size=start.centers.shape)
    outcomes = []
    for method in ("rigid-lbfgs", "fire"):
        other = RodSimulation(start)
        assert minimize(other.context, RelaxSettings(method=method, max_steps=200000)).converged
        contacts = other.contacts()
        outcomes.append((set(zip(contacts.rod_i, contacts.rod_j, strict=True)), other.pressure()))
    assert len(outcomes[0][0]) > 120
    assert outcomes[0][0] == outcomes[1][0]
    assert outcomes[0][1] == pytest.approx(outcomes[1][1], rel=1e-6)


def test_capped_runs_are_reported_as_not_converged():
    sim = RodSimulation(random_rods(120, 2.0, 0.72, seed=5, allow_small_box=True))
    result = minimize(sim.context, RelaxSettings(method="rigid-lbfgs", max_steps=5))
    assert not result.converged and result.stop_reason == "max_steps" and result.steps == 5
    result = minimize(sim.context, RelaxSettings(method="rigid-lbfgs", max_time=0.0))
    assert not result.converged and result.stop_reason == "max_time"


def test_relative_criterion_is_relative_to_the_mean_contact_force():
    sim = RodSimulation(random_rods(120, 2.0, 0.72, seed=5, allow_small_box=True))
    criteria = ConvergenceCriteria("relative", relative_tolerance=1e-4)
    result = minimize(sim.context, RelaxSettings(method="rigid-lbfgs", criteria=criteria, max_steps=20000))
    assert result.converged and result.stop_reason == "relative"
    assert result.relative_residual < 1e-4
    # Judged on the mean contact force of the final configuration.
    assert result.max_force / result.mean_contact_force <= result.relative_residual * (1 + 1e-12)


def test_bad_input_gives_clear_errors():
    sim = RodSimulation(random_rods(120, 2.0, 0.72, seed=5, allow_small_box=True))
    with pytest.raises(ValueError, match="pressure"):
        minimize(sim.context, RelaxSettings(method="rigid-lbfgs"), pressure=0.0)
    with pytest.raises(ValueError, match="pressure"):
        minimize(sim.context, RelaxSettings(method="rigid-lbfgs"), pressure=-1e-3)
    with pytest.raises(ValueError, match="needs method='rigid-lbfgs'"):
        minimize(sim.context, RelaxSettings(method="fire"), pressure=1e-3)
    with pytest.raises(ValueError, match="paper"):
        minimize(sim.context, RelaxSettings(method="rigid-lbfgs", criteria=ConvergenceCriteria("paper")))
    with pytest.raises(ValueError, match="random_packing: pressure"):
        random_packing(120, 2.0, 0.62, seed=5, pressure=0.0, compression=SMALL_BOX)
    x = sim.positions()
    x[3] = np.nan
    sim.context.setPositions(x)
    with pytest.raises(ValueError, match="non-finite positions"):
        minimize(sim.context, RelaxSettings(method="rigid-lbfgs"))


def test_volume_gradient_is_the_derivative_of_the_enthalpy():
    sim = RodSimulation(random_rods(120, 2.0, 0.6, seed=3, allow_small_box=True))
    contact_pressure = sim.pressure()
    objective = RigidRodObjective(sim.context, pressure=0.01)
    x = objective.start()
    _, gradient, evaluation = objective(x)
    # The virial pressure from forces and the box-only difference is Eq. (6) from the contact table.
    assert evaluation["pressure"] == pytest.approx(contact_pressure, rel=1e-6)
    # dH/dv = (P - p) V against a central difference of H = E + P V in the volume coordinate.
    step = 1e-6
    plus, minus = x.copy(), x.copy()
    plus[-1] += step
    minus[-1] -= step
    difference = (objective(plus)[0] - objective(minus)[0]) / (2 * step)
    assert gradient[-1] == pytest.approx(difference, rel=1e-6)
    assert np.sign(gradient[-1]) == np.sign(0.01 - contact_pressure)


@pytest.mark.parametrize("target", [3e-3])
def test_enthalpy_minimisation_reaches_the_pressure_and_agrees_with_bisection(target, tmp_path):
    enthalpy = random_packing(120, 2.0, 0.6, seed=2, pressure=target,
                              compression=CompressionSettings(allow_small_box=True, pressure_method="enthalpy"))
    meta = enthalpy.metadata
    assert meta["converged"] and meta["pressure_method"] == "enthalpy" and meta["pressure_rounds"] == 0
    assert meta["pressure_stages"] == 1 and np.isnan(meta["ladder_start_pressure"])
    assert abs(meta["pressure"] - target) <= 1e-5 * target
    assert meta["max_force"] < 1e-9 and meta["max_torque"] < 1e-9
    bisection = random_packing(120, 2.0, 0.6, seed=2, pressure=target,
                               compression=CompressionSettings(allow_small_box=True, pressure_method="bisection"))
    assert bisection.metadata["converged"] and bisection.metadata["pressure_rounds"] >= 1
    assert abs(bisection.metadata["pressure"] - target) <= 0.05 * target
    # Different paths, different minima of one ensemble: the volume fractions agree closely.
    assert enthalpy.phi == pytest.approx(bisection.phi, rel=0.02)
    write_packing(tmp_path / "p.h5", "p", enthalpy)
    with h5py.File(tmp_path / "p.h5") as h5:
        attrs = h5["packings/p"].attrs
        assert attrs["relative_residual"] == pytest.approx(meta["relative_residual"])
        assert attrs["mean_contact_force"] > 0 and attrs["evaluations"] == meta["evaluations"]
    assert read_packing(tmp_path / "p.h5", "p").metadata["pressure_method"] == "enthalpy"


def test_ladder_ends_force_balanced_at_the_pressure_and_agrees_with_the_enthalpy_route(tmp_path):
    # The ladder: the enthalpy at 1e-2 to the criterion, then at the target to the full criterion.
    target = 3e-3
    ladder = random_packing(120, 2.0, 0.6, seed=2, pressure=target,
                            compression=CompressionSettings(allow_small_box=True, pressure_method="ladder"))
    meta = ladder.metadata
    assert meta["converged"] and meta["stop_reason"] == "residual"
    assert meta["pressure_method"] == "ladder" and meta["pressure_stages"] == 2 and meta["pressure_rounds"] == 1
    assert meta["ladder_start_pressure"] == 1e-2 and 0 < meta["stage_evaluations"] < meta["evaluations"]
    assert abs(meta["pressure"] - target) <= 1e-5 * target
    assert meta["max_force"] < 1e-9 and meta["max_torque"] < 1e-9
    # The contact table's pressure of the stored packing, not only the minimiser's virial.
    assert RodSimulation(ladder).pressure() == pytest.approx(target, rel=1e-5)
    enthalpy = random_packing(120, 2.0, 0.6, seed=2, pressure=target,
                              compression=CompressionSettings(allow_small_box=True, pressure_method="enthalpy"))
    assert enthalpy.metadata["converged"]
    assert ladder.phi == pytest.approx(enthalpy.phi, rel=0.02)
    write_packing(tmp_path / "p.h5", "p", ladder)
    stored = read_packing(tmp_path / "p.h5", "p").metadata
    assert stored["pressure_method"] == "ladder" and stored["pressure_stages"] == 2
    assert stored["ladder_start_pressure"] == 1e-2 and stored["stage_evaluations"] == meta["stage_evaluations"]


def test_ladder_with_rungs_of_its_own_and_above_its_start():
    # Explicit rungs run in order; a target above the default start is one enthalpy stage.
    two = random_packing(120, 2.0, 0.6, seed=3, pressure=2e-3,
                         compression=SMALL_BOX.replace(ladder_pressures=[8e-3, 4e-3], pressure_method="ladder"))
    assert two.metadata["converged"] and two.metadata["pressure_stages"] == 3
    assert two.metadata["ladder_start_pressure"] == 8e-3
    assert abs(two.metadata["pressure"] - 2e-3) <= 1e-5 * 2e-3
    high = random_packing(120, 2.0, 0.6, seed=3, pressure=2e-2, compression=SMALL_BOX.replace(pressure_method="ladder"))
    assert high.metadata["converged"] and high.metadata["pressure_stages"] == 1
    assert np.isnan(high.metadata["ladder_start_pressure"])


def test_ladder_rung_at_the_minimum_image_box_hands_over():
    # A rung too high for the box stops at the smallest box the minimum image allows; the last stage goes on.
    packing = random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3,
                             compression=SMALL_BOX.replace(ladder_pressures=[10.0], pressure_method="ladder"))
    meta = packing.metadata
    assert meta["converged"] and meta["pressure_stages"] == 2
    assert abs(meta["pressure"] - 3e-3) <= 1e-5 * 3e-3


def test_capped_ladder_is_reported_as_not_converged():
    # A step limit too small for either stage: the result says so (the huge tolerance keeps the bisection out).
    packing = random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3, relax=RelaxSettings(max_steps=40),
                             compression=SMALL_BOX.replace(pressure_tolerance=100.0, pressure_method="ladder"))
    meta = packing.metadata
    assert not meta["converged"] and meta["stop_reason"] == "max_steps"
    assert meta["pressure_method"] == "ladder" and meta["pressure_stages"] == 2 and meta["steps"] <= 80


@pytest.mark.parametrize("pressure", [0.0, -1e-3, float("nan"), float("inf")])
def test_ladder_refuses_a_bad_pressure(pressure):
    with pytest.raises(ValueError, match="pressure"):
        random_packing(120, 2.0, 0.6, seed=2, pressure=pressure, compression=SMALL_BOX)


def test_ladder_refuses_bad_rungs_and_other_methods():
    for rungs in ([0.0], [float("nan")], [1e-2, -1.0]):
        with pytest.raises(ValueError, match="ladder pressure"):
            random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3,
                           compression=SMALL_BOX.replace(ladder_pressures=rungs, pressure_method="ladder"))
    with pytest.raises(ValueError, match="needs method = 'rigid-lbfgs'"):
        random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3, relax=RelaxSettings(method="fire"),
                       compression=CompressionSettings(allow_small_box=True, pressure_method="ladder"))
    with pytest.raises(ValueError, match="pressure_method"):
        SMALL_BOX.replace(pressure_method="staged")
    with pytest.raises(ValueError, match="ladder_pressures need"):
        random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3,
                       compression=SMALL_BOX.replace(pressure_method="enthalpy", ladder_pressures=[1e-2]))


def test_callback_stops_the_rigid_minimisation_and_is_not_converged():
    sim = RodSimulation(random_rods(120, 2.0, 0.6, seed=2, allow_small_box=True))
    seen = []

    def stop_at_ten(iterations, evaluation, relative):
        seen.append((iterations, evaluation["pressure"]))
        return "enough" if iterations >= 10 else None

    result = minimize_rigid_lbfgs(sim.context, ConvergenceCriteria(), pressure=3e-3, callback=stop_at_ten)
    assert not result.converged and result.stop_reason == "enough" and result.steps == 10
    assert [iteration for iteration, _ in seen] == list(range(11)) and all(p > 0 for _, p in seen)


def test_context_energy_stays_exact_while_the_box_is_rescaled_isotropically():
    # The Verlet list survives isotropic rescalings; no pair that comes into contact may be missed.
    sim = RodSimulation(random_rods(200, 3.0, 0.45, seed=4, allow_small_box=True))
    for _ in range(12):
        sim.scale_volume(0.985)
        energy = sim.context.getState(getEnergy=True).getPotentialEnergy()._value
        assert energy == pytest.approx(float(np.sum(sim.contacts().energy)), rel=1e-10, abs=1e-14)
    assert energy > 0


def test_a_packing_without_overlaps_meets_the_relative_criterion():
    # Unjammed: the last contact forces are rounding (about 1e-16), so relative to them nothing balances;
    # E / N < 1e-20 is "no overlaps" and meets every criterion, as for FIRE.
    packing = random_packing(60, 1.0, 0.64, 0, relax=RelaxSettings(criteria=ConvergenceCriteria("both")),
                             compression=SMALL_BOX)
    meta = packing.metadata
    assert meta["converged"] and meta["energy"] / 60 < 1e-20


def two_loop_direction(pairs, gradient):
    """``-H g`` by the textbook two-loop recursion, the oracle of the compact form."""
    q, alphas = gradient.copy(), []
    for s, y in reversed(pairs):
        alpha = (s @ q) / (s @ y)
        q -= alpha * y
        alphas.append(alpha)
    s, y = pairs[-1]
    q *= (s @ y) / (y @ y)
    for (s, y), alpha in zip(pairs, reversed(alphas), strict=True):
        q += (alpha - (y @ q) / (s @ y)) * s
    return -q


def test_compact_memory_is_the_two_loop_recursion(rng):
    n, memory = 40, 5
    hessian = rng.normal(size=(n, n))
    hessian = hessian @ hessian.T + n * np.eye(n)
    curvature, pairs = CurvatureMemory(memory), []
    for _ in range(3 * memory):
        s = rng.normal(size=n)
        assert curvature.add(s, hessian @ s)
        pairs = (pairs + [(s, hessian @ s)])[-memory:]
        gradient = rng.normal(size=n)
        expected = two_loop_direction(pairs, gradient)
        assert np.max(np.abs(curvature.direction(gradient) - expected)) < 1e-12 * np.max(np.abs(expected))
    assert curvature.size == memory
    assert not curvature.add(np.ones(n), -np.ones(n))  # negative curvature is refused
    curvature.clear()
    gradient = rng.normal(size=n)
    assert np.array_equal(curvature.direction(gradient), -gradient)


def _platform_params():
    params = [pytest.param("Reference", None, 1e-12, id="Reference"), pytest.param("CPU", None, 1e-12, id="CPU")]
    available = {openmm.Platform.getPlatform(k).getName() for k in range(openmm.Platform.getNumPlatforms())}
    skip = [] if "OpenCL" in available and "OpenCL" not in sc.plugin_load_failures() else [
        pytest.mark.skip(reason="no OpenCL platform")]
    # Mixed precision: positions in float with a correction, the geometry in double, forces rounded to 2^-32.
    for precision, tolerance in (("double", 1e-10), ("mixed", 1e-5)):
        params.append(pytest.param("OpenCL", precision, tolerance, marks=skip, id=f"OpenCL-{precision}"))
    return params


@pytest.mark.parametrize(("platform", "precision", "tolerance"), _platform_params())
def test_kernel_virial_is_the_contact_pressure_tensor(platform, precision, tolerance):
    # The force kernel sums W = sum f l^T while it computes the forces: W / V is Eq. (6) from the contact table.
    sim = RodSimulation(random_rods(200, 3.0, 0.55, seed=4, allow_small_box=True), platform=platform,
                        precision=precision)
    force = find_spherocylinder_force(sim.context.getSystem())
    sim.context.getState(getForces=True)
    virial = np.array(force.getVirial(sim.context)).reshape(3, 3)
    box = sim.context.getState().getPeriodicBoxVectors(asNumpy=True)._value
    expected = pressure_tensor(sim.contacts(), box_volume(box))
    assert np.trace(expected) > 0
    assert np.max(np.abs(virial / box_volume(box) - expected)) <= tolerance * np.max(np.abs(expected))
    # A Context whose force has not been evaluated has no virial.
    fresh = RodSimulation(random_rods(200, 3.0, 0.55, seed=4, allow_small_box=True), platform=platform,
                          precision=precision)
    with pytest.raises(openmm.OpenMMException, match="getVirial needs a force evaluation"):
        find_spherocylinder_force(fresh.context.getSystem()).getVirial(fresh.context)


def test_kernel_virial_pressure_equals_the_central_difference():
    # The objective's pressure (kernel virial) against sum F.R and a difference of E under a box rescaling.
    sim = RodSimulation(random_rods(200, 3.0, 0.55, seed=6, allow_small_box=True))
    objective = RigidRodObjective(sim.context, pressure=0.01)
    assert objective.kernel_virial
    x = objective.start()
    _, _, evaluation = objective(x)
    by_difference = objective.virial_pressure_by_difference(evaluation["forces"], evaluation["x"],
                                                            evaluation["box"], evaluation["volume"])
    assert evaluation["pressure"] > 0
    assert evaluation["pressure"] == pytest.approx(by_difference, rel=1e-6)


def test_the_default_pressure_route_is_the_enthalpy_the_sweep_uses():
    # `pack` and a sweep task of one seed must make the same packing (the reproduction's fresh-packing check).
    from openmm_sc.ensembles.task import SWEEP_PRESSURE_METHOD
    from openmm_sc.protocols.compression import DEFAULT_PRESSURE_METHOD

    assert DEFAULT_PRESSURE_METHOD == SWEEP_PRESSURE_METHOD["rigid-lbfgs"] == "enthalpy"
    packing = random_packing(120, 2.0, 0.6, seed=2, pressure=3e-3, compression=SMALL_BOX)
    assert packing.metadata["pressure_method"] == "enthalpy" and packing.metadata["converged"]
