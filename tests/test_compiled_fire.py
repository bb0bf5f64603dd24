"""CompiledFIREIntegrator (issue 10) takes FIREIntegrator's steps: the same trajectory to rounding."""

import numpy as np
import openmm
import pytest

import openmm_sc as sc
from openmm_sc.fire import FIRE_DEFAULTS, CompiledFIREIntegrator, FIREIntegrator
from openmm_sc.packing import random_rods

PLATFORMS = [("Reference", {}), ("CPU", {"Threads": "2"})]


def rod_context(integrator, packing, platform="Reference", properties=None):
    system = openmm.System()
    force, positions = sc.add_rods(system, packing.centers, packing.axes, packing.lengths, packing.diameters)
    force.setUsesPeriodicBoundaryConditions(True)
    system.setDefaultPeriodicBoxVectors(*[openmm.Vec3(*row) for row in packing.box])
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform), properties or {})
    context.setPositions(positions)
    return context


def trajectory(integrator, packing, steps, every, platform="Reference", properties=None):
    """Positions, velocities and energy every ``every`` steps; step control after each; uphill undos."""
    context = rod_context(integrator, packing, platform, properties)
    frames, controls, uphill = [], [], 0
    for step in range(1, steps + 1):
        integrator.step(1)
        uphill += int(integrator.getGlobalVariableByName("uphill"))
        controls.append((integrator.getStepSize()._value, integrator.getGlobalVariableByName("a"),
                         integrator.getGlobalVariableByName("n_positive"), integrator.resets))
        if step % every == 0:
            state = context.getState(getPositions=True, getVelocities=True, getEnergy=True)
            frames.append((state.getPositions(asNumpy=True)._value, state.getVelocities(asNumpy=True)._value,
                           state.getPotentialEnergy()._value, state.getKineticEnergy()._value))
    return frames, controls, uphill


@pytest.mark.parametrize(("platform", "properties"), PLATFORMS)
@pytest.mark.parametrize("variant", ["fire", "fire2"])
def test_compiled_fire_follows_fire_integrator_for_1000_steps(variant, platform, properties):
    # 150 overlapping rods (alpha = 2, phi = 0.4): resets, step growth and the uphill guard all occur.
    packing = random_rods(150, 2.0, 0.4, seed=3, allow_small_box=True)
    new, new_controls, new_uphill = trajectory(CompiledFIREIntegrator(variant=variant), packing, 1000, 50,
                                               platform, properties)
    old, old_controls, old_uphill = trajectory(FIREIntegrator(variant=variant), packing, 1000, 50,
                                               platform, properties)
    assert old_controls[-1][3] > 0 and old_uphill > 0, "the test should exercise resets and the uphill guard"
    assert max(c[0] for c in old_controls) > FIRE_DEFAULTS["dt_start"], "the test should exercise step growth"
    assert new_uphill == old_uphill
    scale = np.abs(old[0][0]).max()
    for (x, v, e, k), (x_old, v_old, e_old, k_old) in zip(new, old, strict=True):
        # Double precision throughout: rounding, and RATTLE's iterative solver (tolerance 1e-12), are the
        # only differences; the same bounds as FIREIntegrator against its pre-issue-10 rule.
        assert np.abs(x - x_old).max() <= 1e-9 * scale
        assert np.abs(v - v_old).max() <= 1e-9 * max(1.0, np.abs(v_old).max())
        assert e == pytest.approx(e_old, rel=1e-8, abs=1e-14)
        assert k == pytest.approx(k_old, rel=1e-8, abs=1e-14)
    for control, control_old in zip(new_controls, old_controls, strict=True):
        assert control[0] == pytest.approx(control_old[0], rel=1e-12)
        assert control[1] == pytest.approx(control_old[1], rel=1e-12)
        assert control[2:] == control_old[2:]
