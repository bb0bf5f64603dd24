"""Mechanical stability of a packing: the Hessian of its energy in the rods' rigid-body coordinates.

Each rod of non-zero length has five coordinates: the translation of its
centre ``R`` (3) and rotations by angles ``theta_1``, ``theta_2`` about two
unit axes ``e_1``, ``e_2`` normal to its axis ``u`` (spin about ``u`` is not a
degree of freedom); a sphere has three. The Hessian

    ``H_ab = d^2 E / dq_a dq_b = -dG_a/dq_b``

is formed by central differences of the generalised forces ``G`` (the net
force on a rod and its torque about ``e_1``, ``e_2``), which come from the
Reference platform in double precision. At a force-balanced packing it is
symmetric up to the residual forces.

Zero modes: three global translations, the axial slide of every rod without
an end contact (side contacts are normal to the backbone), and all
coordinates of a rattler. Any other eigenvalue at or below zero means the
packing is not a stable minimum.

Contact counting: the contacts constrain at most ``N_c`` directions to first
order, so of the ``n_dof - n_zero`` non-trivial modes at least
``n_dof - n_zero - N_c`` are held only by the second-order term of the
energy, ``sum_c k_n delta_c d^2 delta_c``: the contacts' pre-stress. A stable
packing with such modes is hypostatic (``z < z_c``), and those modes have
eigenvalues of the order of the contact forces, ``~ p``, not of ``k_n``.

Dense eigenvalues cost ``O((5 N)^3)`` time and ``(5 N)^2`` doubles of memory:
about a second at ``N = 300``, a minute and 200 MB at ``N = 1000``.
"""

from dataclasses import dataclass

import numpy as np

from openmm_sc.minimize import rod_residuals
from openmm_sc.packing import RodSimulation


@dataclass(frozen=True)
class StabilityAnalysis:
    """The Hessian's spectrum and what it says about a packing.

    Attributes
    ----------
    eigenvalues : numpy.ndarray
        Eigenvalues of the symmetrised Hessian, ascending (``k_n`` for
        translations, ``k_n d`` for mixed, ``k_n d^2`` for rotations).
    n_degrees_of_freedom : int
        ``5`` per rod, ``3`` per sphere.
    n_contacts : int
        ``N_c``.
    n_zero_modes : int
        Eigenvalues with ``|lambda| <= zero_tolerance``.
    n_negative_modes : int
        Eigenvalues below ``-zero_tolerance``.
    n_expected_zero_modes : int
        ``3`` + rods without any end contact + all coordinates of rattlers.
    n_prestress_modes : int
        ``max(0, n_dof - n_zero - N_c)``: modes that no contact holds to
        first order and that only the pre-stress stabilises.
    zero_tolerance : float
        Threshold for a zero eigenvalue (``k_n`` units).
    step : float
        Finite-difference step (d, and rad for rotations).
    asymmetry : float
        ``max |H - H^T|`` before symmetrising.
    """

    eigenvalues: np.ndarray
    n_degrees_of_freedom: int
    n_contacts: int
    n_zero_modes: int
    n_negative_modes: int
    n_expected_zero_modes: int
    n_prestress_modes: int
    zero_tolerance: float
    step: float
    asymmetry: float

    @property
    def stable(self):
        """No negative eigenvalue and no zero mode beyond the expected ones."""
        return self.n_negative_modes == 0 and self.n_zero_modes <= self.n_expected_zero_modes

    def attributes(self):
        """The scalar results, for HDF5 attributes."""
        names = ("n_degrees_of_freedom", "n_contacts", "n_zero_modes", "n_negative_modes", "n_expected_zero_modes",
                 "n_prestress_modes", "zero_tolerance", "step", "asymmetry")
        return {**{name: getattr(self, name) for name in names}, "stable": bool(self.stable)}


def _rotation(axis, angle):
    """Rotation matrix by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def normal_frames(axes):
    """Two unit vectors ``e_1``, ``e_2`` normal to each unit axis ``u``, with ``e_2 = u x e_1``.

    Parameters
    ----------
    axes : array_like, shape (N, 3)
        Unit rod axes.

    Returns
    -------
    e1, e2 : numpy.ndarray, shape (N, 3)
    """
    axes = np.asarray(axes, dtype=float)
    helper = np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(axes, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    return e1, np.cross(axes, e1)


class _RigidBodyCoordinates:
    """Moves a RodSimulation's rods along one coordinate and reads generalised forces."""

    def __init__(self, simulation, axes):
        self.sim, self.topology = simulation, simulation.topology
        self.real1, self.real2 = self.topology.real1, self.topology.real2
        self.x0 = np.asarray(simulation.positions(), dtype=float)
        self.centres = 0.5 * (self.x0[self.real1] + self.x0[self.real2])
        self.e1, self.e2 = normal_frames(axes)
        is_rod = self.real1 != self.real2
        self.coordinates = [(k, dof) for k in range(len(is_rod)) for dof in range(5 if is_rod[k] else 3)]
        # Where each coordinate's generalised force sits in the flattened (N, 5) array (force, torque.e1, torque.e2).
        self.flat_index = np.array([5 * k + dof for k, dof in self.coordinates], dtype=int)

    def moved(self, k, dof, step):
        x = self.x0.copy()
        members = np.unique([self.real1[k], self.real2[k]])
        if dof < 3:
            x[members, dof] += step
        else:
            rotation = _rotation((self.e1 if dof == 3 else self.e2)[k], step)
            x[members] = self.centres[k] + (x[members] - self.centres[k]) @ rotation.T
        return x

    def generalised_forces(self, x):
        context = self.sim.context
        context.setPositions(x)
        context.computeVirtualSites()
        net, torque = rod_residuals(context.getState(getPositions=True, getForces=True), self.topology)
        per_rod = np.column_stack([net, np.einsum("ka,ka->k", torque, self.e1), np.einsum("ka,ka->k", torque, self.e2)])
        return per_rod.ravel()[self.flat_index]


def rigid_body_hessian(packing, step=None):
    """The Hessian ``d^2 E / dq_a dq_b`` in the rods' rigid-body coordinates, by central differences.

    Parameters
    ----------
    packing : Packing
        The rods and box (d); the energy is that of a Reference
        :class:`~openmm_sc.packing.RodSimulation` (``k_n = 1``).
    step : float, optional
        Finite-difference step (d and rad). By default a tenth of the smallest
        overlap divided by the largest half length, within ``[1e-9, 1e-6]``,
        so that no contact opens or closes within a step.

    Returns
    -------
    hessian : numpy.ndarray, shape (n_dof, n_dof)
        Not symmetrised.
    step : float
        The step used.
    """
    sim = RodSimulation(packing, platform="Reference")
    if step is None:
        overlaps = sim.contacts().overlap
        smallest = float(np.min(overlaps)) if len(overlaps) else 1e-6
        step = float(np.clip(0.1 * smallest / max(1.0, 0.5 * float(np.max(packing.lengths))), 1e-9, 1e-6))
    if not step > 0:
        raise ValueError(f"rigid_body_hessian: step = {step!r} must be positive")
    coords = _RigidBodyCoordinates(sim, packing.axes)
    hessian = np.empty((len(coords.coordinates), len(coords.coordinates)))
    for column, (k, dof) in enumerate(coords.coordinates):
        plus = coords.generalised_forces(coords.moved(k, dof, step))
        minus = coords.generalised_forces(coords.moved(k, dof, -step))
        hessian[:, column] = -(plus - minus) / (2 * step)
    return hessian, step


def stability_analysis(packing, zero_tolerance=1e-7, step=None):
    """Eigenvalues of the rigid-body Hessian, its zero modes and the modes held by pre-stress.

    Parameters
    ----------
    packing : Packing
        A force-balanced packing (d).
    zero_tolerance : float
        ``|lambda|`` below this is a zero mode (``k_n`` units). The numerical
        noise of the Hessian is about 1e-10; pre-stress modes sit near ``p``.
    step : float, optional
        See :func:`rigid_body_hessian`.

    Returns
    -------
    StabilityAnalysis
    """
    from openmm_sc.analysis import analyze_packing  # analysis imports packing; keep the import local

    if not zero_tolerance > 0:
        raise ValueError(f"stability_analysis: zero_tolerance = {zero_tolerance!r} must be positive")
    observables = analyze_packing(packing)
    hessian, step = rigid_body_hessian(packing, step)
    asymmetry = float(np.max(np.abs(hessian - hessian.T))) if hessian.size else 0.0
    eigenvalues = np.linalg.eigvalsh(0.5 * (hessian + hessian.T))
    is_rod = np.asarray(packing.lengths) > 0
    rattler = observables.contacts_per_rod == 0
    no_end = ~(observables.end_minus | observables.end_plus) & ~rattler & is_rod
    expected = 3 + int(np.count_nonzero(no_end)) + int(np.sum(np.where(is_rod, 5, 3)[rattler]))
    n_dof = len(eigenvalues)
    n_zero = int(np.count_nonzero(np.abs(eigenvalues) <= zero_tolerance))
    return StabilityAnalysis(
        eigenvalues=eigenvalues, n_degrees_of_freedom=n_dof, n_contacts=observables.n_contacts,
        n_zero_modes=n_zero, n_negative_modes=int(np.count_nonzero(eigenvalues < -zero_tolerance)),
        n_expected_zero_modes=expected, n_prestress_modes=max(0, n_dof - n_zero - observables.n_contacts),
        zero_tolerance=float(zero_tolerance), step=step, asymmetry=asymmetry)
