"""The per-rod block preconditioner: its contact gradients, its map, and minimisations through it."""

import json

import h5py
import numpy as np
import pytest

from openmm_sc.cli import main
from openmm_sc.io.store import packing_names
from openmm_sc.model.contacts import contact_table, find_contacts
from openmm_sc.model.packing import RodSimulation, random_rods
from openmm_sc.relax.criteria import ConvergenceCriteria
from openmm_sc.relax.rigid_lbfgs import RigidRodObjective, minimize_rigid_lbfgs
from openmm_sc.relax.rod_preconditioner import (
    RodBlockPreconditioner,
    RodPreconditioning,
    contact_gradients,
    rod_stiffness_blocks,
    volume_curvature,
)
from openmm_sc.swig_plugin import SpherocylinderForce


@pytest.fixture(scope="module")
def overlapping():
    """A dense random start (N = 120, alpha = 2) with many overlaps, and its objective at a target pressure."""
    sim = RodSimulation(random_rods(120, 2.0, 0.6, seed=3, allow_small_box=True))
    objective = RigidRodObjective(sim.context, pressure=0.01, rotation_scale=2.0)
    x = objective.start()
    x[-1] = 0.3 * objective.volume_scale  # v - v_0 = 0.3: the centres are e^{v/3} q
    value, gradient, evaluation = objective(x)
    contacts = find_contacts(objective.force, evaluation["x"], evaluation["box"])
    return objective, x, gradient, evaluation, contacts


def test_contact_gradients_sum_to_the_energy_gradient(overlapping):
    objective, x, gradient, _, contacts = overlapping
    assert len(contacts) > 100
    log_volume = x[-1] / objective.volume_scale
    rods, g, magnitudes, _ = contact_gradients(contacts, objective.axes, objective.rotation_scale, log_volume)
    # dE/dx = -sum_c |f_c| dD_c/dx, rod by rod, translations and scaled rotations both.
    summed = np.zeros((objective.n, 6))
    np.add.at(summed, rods, -magnitudes[:, None] * g)
    n = objective.n
    expected = np.concatenate([gradient[:3 * n].reshape(n, 3), gradient[3 * n:6 * n].reshape(n, 3)], axis=1)
    assert np.max(np.abs(summed - expected)) < 1e-9 * np.max(np.abs(expected))


def test_volume_curvature_is_the_affine_stiffness_plus_the_pv_term(overlapping):
    objective, x, _, evaluation, contacts = overlapping
    # Without contacts no affine stiffness remains: only P V / s_v^2.
    empty = contact_table(np.zeros((0, SpherocylinderForce.ContactColumns)))
    pv = objective.pressure * evaluation["volume"] / objective.volume_scale ** 2
    assert volume_curvature(empty, objective.volume_scale, objective.pressure, evaluation["volume"]) == pv
    curvature = volume_curvature(contacts, objective.volume_scale, objective.pressure, evaluation["volume"])
    # The affine stiffness: each contact's (n . R_ij / 3)^2 k, and k is the spring constant.
    normal = contacts.force / np.linalg.norm(contacts.force, axis=1)[:, None]
    stretch = np.einsum("ij,ij->i", normal, contacts.separation) / 3
    assert curvature - pv == pytest.approx(np.sum(stretch ** 2) / objective.volume_scale ** 2, rel=1e-12)


def test_blocks_are_the_spring_constant_times_the_gradients_outer_products(overlapping):
    objective, x, _, _, contacts = overlapping
    log_volume = x[-1] / objective.volume_scale
    blocks = rod_stiffness_blocks(contacts, objective.axes, objective.rotation_scale, log_volume)
    _, _, _, stiffness = contact_gradients(contacts, objective.axes, objective.rotation_scale, log_volume)
    assert np.allclose(stiffness, 1.0, rtol=1e-9)  # k_n = 1: |f| = k delta
    assert np.all(np.linalg.eigvalsh(blocks) > -1e-12)
    # No spin: a rotation about the rod's own axis moves no contact.
    spin = np.concatenate([np.zeros_like(objective.axes), objective.axes], axis=1)
    assert np.max(np.abs(np.einsum("ijk,ik->ij", blocks, spin))) < 1e-12 * np.max(np.abs(blocks))
    free = np.setdiff1d(np.arange(objective.n), np.concatenate([contacts.rod_i, contacts.rod_j]))
    assert np.all(blocks[free] == 0)


def test_the_map_is_a_change_of_coordinates(overlapping):
    objective, x, gradient, _, contacts = overlapping
    blocks = rod_stiffness_blocks(contacts, objective.axes, objective.rotation_scale, x[-1] / objective.volume_scale)
    preconditioner = RodBlockPreconditioner(objective.n, True, regularisation=1e-2)
    preconditioner.build(blocks, objective.axes, 5.0)
    rng = np.random.default_rng(4)
    d = rng.normal(size=x.size)
    # y = L^T x: a step maps by L^T, a direction back by L^-T, a gradient by L^-1.
    assert np.allclose(preconditioner.reduce_step(preconditioner.expand_direction(d)), d, rtol=1e-10, atol=1e-12)
    assert float(preconditioner.reduce_gradient(gradient) @ d) == pytest.approx(
        float(gradient @ preconditioner.expand_direction(d)), rel=1e-10)
    # -L^-T L^-1 g is a descent direction (M positive definite).
    assert float(gradient @ preconditioner.expand_direction(-preconditioner.reduce_gradient(gradient))) < 0


@pytest.mark.parametrize("pressure", [None, 3e-3])
def test_preconditioned_minimisation_meets_the_unchanged_criterion(pressure):
    sim = RodSimulation(random_rods(120, 2.0, 0.6, seed=2, allow_small_box=True))
    result = minimize_rigid_lbfgs(sim.context, ConvergenceCriteria("both"), pressure=pressure,
                                  preconditioner=RodPreconditioning(0.1, 50))
    assert result.converged and result.stop_reason == "both"
    assert result.max_force < 1e-9 and result.max_torque < 1e-9
    if pressure is not None:
        assert abs(sim.pressure() - pressure) < 1e-5 * pressure


@pytest.mark.parametrize("keywords, message", [
    ({"regularisation": 0.0}, "regularisation = 0.0"),
    ({"refresh": 0}, "refresh = 0"),
    ({"refresh": 2.5}, "refresh = 2.5"),
])
def test_bad_settings_name_the_parameter(keywords, message):
    with pytest.raises(ValueError, match=message):
        RodPreconditioning(**keywords)


def test_cli_pack_takes_the_preconditioner_and_stores_it(tmp_path, capsys):
    out = tmp_path / "blocks.h5"
    status = main(["pack", "--n", "120", "--alpha", "2", "--phi", "0.5", "--pressure", "3e-3", "--seed", "1",
                   "--out", str(out), "--allow-small-box", "--preconditioner", "rod-blocks"])
    assert status == 0 and "converged" in capsys.readouterr().out
    with h5py.File(out, "r") as h5:
        attributes = h5[f"packings/{packing_names(out)[0]}"].attrs
        assert json.loads(attributes["pack_parameters"])["preconditioner"] == "rod-blocks"
        assert abs(attributes["pressure"] - 3e-3) < 0.05 * 3e-3
    status = main(["pack", "--n", "120", "--alpha", "2", "--phi", "0.5", "--out", str(tmp_path / "fire.h5"),
                   "--allow-small-box", "--method", "fire", "--preconditioner", "rod-blocks"])
    error = capsys.readouterr().err
    assert status == 1 and "preconditioner = 'rod-blocks' is for method" in error and "Traceback" not in error
    assert not (tmp_path / "fire.h5").exists()
