"""Two FIRE integrators side by side: one rod Context each and the trajectory it takes (imported by the tests)."""

import openmm

import openmm_sc as sc


def rod_context(integrator, packing, platform="Reference", properties=None):
    """A periodic Context of ``packing``'s rigid rods driven by ``integrator`` on ``platform``."""
    system = openmm.System()
    force, positions = sc.add_rods(system, packing.centers, packing.axes, packing.lengths, packing.diameters)
    force.setUsesPeriodicBoundaryConditions(True)
    system.setDefaultPeriodicBoxVectors(*[openmm.Vec3(*row) for row in packing.box])
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform), properties or {})
    context.setPositions(positions)
    return context


def trajectory(integrator, packing, steps, every, platform="Reference", properties=None):
    """Frames every ``every`` steps and the step control after each step.

    Returns
    -------
    frames : list of (positions (nm), velocities (nm/ps), potential energy (kJ/mol), kinetic energy (kJ/mol))
    controls : list of (step size (ps), mixing a, n_positive, resets)
    uphill : int
        Steps the uphill guard undid.
    """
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
