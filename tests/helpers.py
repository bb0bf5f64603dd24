"""Shared helpers of the SpherocylinderForce tests (imported as ``helpers``).

Most tests build rods whose two cap centres are real particles without
constraints (``RodScene``): then the energy is a plain function of the cap
coordinates, and forces, torques and finite differences can be compared
directly. Tests of the rigid-rod model (constraints and virtual sites) use
``openmm_sc.add_rods``.
"""

import numpy as np
import openmm

import openmm_sc

_C = openmm_sc.SpherocylinderForce
COLUMNS = _C.ContactColumns
# findContacts() columns, by the constants SpherocylinderForce.h exposes.
ROD_I, ROD_J, S, T = _C.ContactRodI, _C.ContactRodJ, _C.ContactS, _C.ContactT
S_STAR, T_STAR, OVERLAP, ENERGY = _C.ContactClosestS, _C.ContactClosestT, _C.ContactOverlap, _C.ContactEnergy
FORCE = slice(_C.ContactForce, _C.ContactForce + 3)
SEPARATION = slice(_C.ContactSeparation, _C.ContactSeparation + 3)
END_I, END_J = _C.ContactEndI, _C.ContactEndJ


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def random_unit_vectors(rng, n):
    """Isotropic random unit vectors."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


def random_rotation(rng):
    """A random proper rotation matrix."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def rotation_about(axis, angle):
    """Rodrigues' rotation matrix."""
    k = unit(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def vec3_list(array):
    return [openmm.Vec3(*map(float, row)) for row in np.asarray(array, dtype=float)]


class RodScene:
    """Rods whose cap centres are two real particles each (rod k owns particles 2k, 2k+1)."""

    def __init__(self, box=None, spring=1.0, threshold=0.01, platform="Reference"):
        self.system = openmm.System()
        self.force = openmm_sc.SpherocylinderForce()
        self.force.setSpringConstant(spring)
        self.force.setParallelThreshold(threshold)
        self.system.addForce(self.force)
        self.box = None if box is None else np.asarray(box, dtype=float)
        if self.box is not None:
            self.system.setDefaultPeriodicBoxVectors(*vec3_list(self.box))
            self.force.setUsesPeriodicBoundaryConditions(True)
        self.platform = platform
        self.caps = []
        self._context = None

    def add(self, centre, axis, length, diameter):
        axis = unit(axis)
        centre = np.asarray(centre, dtype=float)
        p1 = self.system.addParticle(1.0)
        p2 = self.system.addParticle(1.0)
        self.caps += [centre - 0.5 * length * axis, centre + 0.5 * length * axis]
        self._context = None
        return self.force.addRod(p1, p2, diameter)

    @property
    def positions(self):
        return np.array(self.caps, dtype=float)

    @property
    def n_rods(self):
        return self.force.getNumRods()

    @property
    def context(self):
        if self._context is None:
            integrator = openmm.VerletIntegrator(0.001)
            platform = openmm.Platform.getPlatformByName(self.platform)
            self._context = openmm.Context(self.system, integrator, platform)
        return self._context

    def evaluate(self, positions=None):
        """Energy and forces (N_particles x 3) at the given cap positions."""
        positions = self.positions if positions is None else positions
        self.context.setPositions(vec3_list(positions))
        state = self.context.getState(getEnergy=True, getForces=True)
        energy = state.getPotentialEnergy().value_in_unit(openmm.unit.kilojoule_per_mole)
        forces = state.getForces(asNumpy=True).value_in_unit(
            openmm.unit.kilojoule_per_mole / openmm.unit.nanometer
        )
        return energy, np.array(forces)

    def energy(self, positions):
        self.context.setPositions(vec3_list(positions))
        state = self.context.getState(getEnergy=True)
        return state.getPotentialEnergy().value_in_unit(openmm.unit.kilojoule_per_mole)

    def contacts(self, positions=None):
        """findContacts() as an (n_contacts, 16) array."""
        positions = self.positions if positions is None else positions
        box = [] if self.box is None else vec3_list(self.box)
        rows = np.array(self.force.findContacts(vec3_list(positions), box), dtype=float)
        return rows.reshape(-1, COLUMNS)


def finite_difference_forces(energy, positions, step=1e-6):
    """Minus the central-difference gradient of energy(positions), coordinate by coordinate."""
    positions = np.asarray(positions, dtype=float)
    gradient = np.zeros_like(positions)
    for index in np.ndindex(positions.shape):
        plus, minus = positions.copy(), positions.copy()
        plus[index] += step
        minus[index] -= step
        gradient[index] = (energy(plus) - energy(minus)) / (2 * step)
    return -gradient


def rod_force_torque(positions, forces, n_rods):
    """Net force and torque about the centre of each cap-particle rod."""
    caps = np.asarray(positions).reshape(n_rods, 2, 3)
    f = np.asarray(forces)[: 2 * n_rods].reshape(n_rods, 2, 3)
    centre = caps.mean(axis=1)
    torque = np.cross(caps - centre[:, None, :], f).sum(axis=1)
    return f.sum(axis=1), torque


def rotate_rod(positions, rod, rotation):
    """Rotate one cap-particle rod about its centre."""
    moved = np.array(positions, dtype=float)
    caps = moved[2 * rod : 2 * rod + 2]
    centre = caps.mean(axis=0)
    moved[2 * rod : 2 * rod + 2] = centre + (caps - centre) @ rotation.T
    return moved


def finite_difference_torques(energy, positions, n_rods, step=1e-6):
    """Minus the derivative of the energy with respect to rotating each rod about x, y and z."""
    torque = np.zeros((n_rods, 3))
    for rod in range(n_rods):
        for k in range(3):
            axis = np.eye(3)[k]
            plus = rotate_rod(positions, rod, rotation_about(axis, step))
            minus = rotate_rod(positions, rod, rotation_about(axis, -step))
            torque[rod, k] = -(energy(plus) - energy(minus)) / (2 * step)
    return torque
