"""A per-rod block preconditioner of the rigid-body quasi-Newton method, from the contact stiffness.

Near jamming the Hessian of the rods' energy is very anisotropic rod by rod: a
long rod held by side contacts only is stiff across its axis and in rotation,
but free to slide along it. This module builds, per rod, the 6 x 6 block of
the contacts' stiffness in the minimiser's coordinates ``(q, c a w)``
(:class:`openmm_sc.relax.rigid_lbfgs.RigidRodObjective`: centre, and rotation
vector ``w`` scaled by ``c a``, ``a`` the radius of gyration, half the real particles'
separation, ``c`` the rotation scale)
and, with a target pressure, the volume coordinate's own curvature.

A contact of rods ``i`` and ``j`` with unit normal ``n`` (from ``j`` to ``i``),
contact locations ``s_i``, ``s_j`` on the backbones and stiffness ``k`` moves
its backbone distance by ``dD = n . dq_i + s_i (u_i x n) . dw_i - (same for j)``,
so it adds ``k g_i g_i^T`` to rod ``i``'s block with
``g_i = (e^{v/3} n, s_i (u_i x n) / (c a_i))`` (the factor ``e^{v/3}`` because the
centres are ``R = e^{v/3} q``). The pre-stress terms (``-k delta`` times the
curvature of ``D``) are left out: they are small near jamming and would make a
block indefinite. The volume coordinate ``x_v = s_v v`` moves ``D`` by
``(n . R_ij) / (3 s_v)``, ``R_ij`` the minimum-image centre separation; its
curvature is ``sum_c k (n . R_ij)^2 / (9 s_v^2) + P V / s_v^2``.

Each block is regularised, ``M_i = K_i + eps (tr K / 6)_mean I + mu u_i u_i^T``
on the rotation part (spin about the axis is no coordinate), and factored once
per build, ``M_i = L_i L_i^T``. The L-BFGS then runs in the coordinates
``y = L^T x``: its gradient is ``L^-1 g`` and its direction maps back as
``L^-T d``. Between two builds the map is fixed; a build clears the curvature
pairs, which belong to the old map.
"""

from dataclasses import dataclass

import numpy as np

from openmm_sc.model.contacts import find_contacts

SPIN_STIFFNESS = 1.0
"""``mu`` of the spin direction, in units of the mean block trace / 6 (any positive value: it is projected out)."""


def _loaded_contacts(contacts):
    """The contacts that carry a force (``|f| > 0``, ``delta > 0``): their mask, unit normals and every ``|f|``."""
    magnitude = np.linalg.norm(contacts.force, axis=1) if len(contacts) else np.zeros(0)
    keep = (magnitude > 0) & (contacts.overlap > 0)
    return keep, contacts.force[keep] / magnitude[keep, None], magnitude


def contact_gradients(contacts, axes, rotation_scale, log_volume=0.0):
    """Each contact's gradient of its backbone distance ``D`` in its two rods' coordinates ``(q, c a w)``.

    ``g = (e^{v/3} n, s (u x n) / (c a))`` for rod ``i`` and minus the same, with ``s_j``
    and ``u_j``, for rod ``j``; ``n`` is the unit force on ``i`` from ``j``. Since
    ``E = sum_c (k/2) delta_c^2`` and ``delta = d_ij - D``, the energy's gradient is
    ``-sum_c |f_c| g_c``.

    Parameters
    ----------
    contacts : openmm_sc.model.contacts.ContactTable
        The contacts (force on ``i`` from ``j``, locations ``s_i``, ``s_j`` in nm).
    axes : numpy.ndarray, shape (N, 3)
        Unit rod axes.
    rotation_scale : numpy.ndarray, shape (N,)
        ``c a`` per rod (nm): the rotation coordinate is ``c a w``.
    log_volume : float
        ``v - v_0``; the centres are ``e^{v/3} q``.

    Returns
    -------
    rods : numpy.ndarray of int, shape (2M,)
        The rod of each row (the ``i`` rows, then the ``j`` rows).
    gradients : numpy.ndarray, shape (2M, 6)
        ``dD/d(q, c a w)`` (dimensionless).
    magnitudes, stiffnesses : numpy.ndarray, shape (2M,)
        ``|f|`` (kJ/mol/nm) and ``k = |f| / delta`` (kJ/mol/nm^2) of each row's contact.
    """
    keep, normal, magnitude = _loaded_contacts(contacts)
    scale = np.exp(log_volume / 3)
    rods, gradients = [], []
    for rod, s, sign in ((contacts.rod_i[keep], contacts.s_i[keep], 1.0),
                         (contacts.rod_j[keep], contacts.s_j[keep], -1.0)):
        g = np.empty((len(rod), 6))
        g[:, :3] = sign * scale * normal
        g[:, 3:] = sign * s[:, None] * np.cross(axes[rod], normal) / rotation_scale[rod, None]
        rods.append(rod)
        gradients.append(g)
    magnitudes = np.tile(magnitude[keep], 2)
    return (np.concatenate(rods), np.concatenate(gradients), magnitudes,
            magnitudes / np.tile(contacts.overlap[keep], 2))


def rod_stiffness_blocks(contacts, axes, rotation_scale, log_volume=0.0):
    """The contacts' stiffness per rod, ``sum_c k g g^T``, 6 x 6 in the coordinates ``(q, c a w)``.

    Parameters are those of :func:`contact_gradients`.

    Returns
    -------
    blocks : numpy.ndarray, shape (N, 6, 6)
        kJ/mol/nm^2; a rod without contacts has a zero block.
    """
    blocks = np.zeros((len(axes), 6, 6))
    if len(contacts) == 0:
        return blocks
    rods, g, _, stiffness = contact_gradients(contacts, axes, rotation_scale, log_volume)
    np.add.at(blocks, rods, stiffness[:, None, None] * g[:, :, None] * g[:, None, :])
    return blocks


def volume_curvature(contacts, volume_scale, pressure, volume):
    """The curvature of the enthalpy in the volume coordinate ``x_v = s_v v`` (kJ/mol).

    ``sum_c k (n . R_ij)^2 / (9 s_v^2) + P V / s_v^2``, the affine stiffness of the
    contacts and the ``P V`` term's own curvature in ``v = ln V``.
    """
    curvature = pressure * volume
    if len(contacts):
        keep, normal, magnitude = _loaded_contacts(contacts)
        stretch = np.einsum("ij,ij->i", normal, contacts.separation[keep])
        curvature += float(np.sum(magnitude[keep] / contacts.overlap[keep] * stretch ** 2)) / 9
    return curvature / volume_scale ** 2


class RodBlockPreconditioner:
    """The map ``x -> L^T x`` of the per-rod blocks, and its use on gradients and directions.

    Parameters
    ----------
    n_rods : int
        Number of rods ``N``.
    with_volume : bool
        Whether the coordinates end with the volume coordinate.
    regularisation : float
        ``eps``: each block gets ``eps`` times the mean block trace / 6 on its diagonal.
    """

    def __init__(self, n_rods, with_volume, regularisation=0.1):
        if not regularisation > 0:
            raise ValueError(f"RodBlockPreconditioner: regularisation = {regularisation!r} must be positive")
        self.n, self.with_volume, self.regularisation = int(n_rods), bool(with_volume), float(regularisation)
        self.factor = self.inverse_factor = None  # L and L^-1 per rod, shape (N, 6, 6)
        self.volume_root = 1.0

    @property
    def built(self):
        """Whether a map has been built."""
        return self.inverse_factor is not None

    def build(self, blocks, axes, volume_curvature_value=None):
        """Factor ``M_i = K_i + eps m I + mu m u u^T`` (rotation part), ``m`` the mean trace / 6."""
        traces = np.einsum("ijj->i", blocks)
        held = traces > 0
        mean = float(np.mean(traces[held]) / 6) if np.any(held) else 1.0
        m = blocks + self.regularisation * mean * np.eye(6)
        m[:, 3:, 3:] += SPIN_STIFFNESS * mean * axes[:, :, None] * axes[:, None, :]
        self.factor = np.linalg.cholesky(m)
        self.inverse_factor = np.linalg.inv(self.factor)
        # Each product below is einsum("ikj,ik->ij", A, x) = A^T x, numpy's faster order of the two.
        self._inverse_transposed = np.ascontiguousarray(self.inverse_factor.transpose(0, 2, 1))
        if self.with_volume:
            curvature = volume_curvature_value if volume_curvature_value else mean
            self.volume_root = float(np.sqrt(max(curvature, self.regularisation * mean)))

    def _rod_view(self, vector):
        n = self.n
        return np.concatenate([vector[:3 * n].reshape(n, 3), vector[3 * n:6 * n].reshape(n, 3)], axis=1)

    def _from_rod_view(self, rods, last):
        n = self.n
        out = np.empty(6 * n + (1 if self.with_volume else 0))
        out[:3 * n] = rods[:, :3].ravel()
        out[3 * n:6 * n] = rods[:, 3:].ravel()
        if self.with_volume:
            out[6 * n] = last
        return out

    def _volume(self, vector):
        return vector[6 * self.n] if self.with_volume else 0.0

    def reduce_gradient(self, gradient):
        """``L^-1 g``: the gradient in the preconditioned coordinates."""
        rods = np.einsum("ikj,ik->ij", self._inverse_transposed, self._rod_view(gradient))
        return self._from_rod_view(rods, self._volume(gradient) / self.volume_root)

    def expand_direction(self, direction):
        """``L^-T d``: a direction of the preconditioned coordinates in the minimiser's."""
        rods = np.einsum("ikj,ik->ij", self.inverse_factor, self._rod_view(direction))
        return self._from_rod_view(rods, self._volume(direction) / self.volume_root)

    def reduce_step(self, step):
        """``L^T s``: a step of the minimiser's coordinates in the preconditioned ones."""
        rods = np.einsum("ikj,ik->ij", self.factor, self._rod_view(step))
        return self._from_rod_view(rods, self._volume(step) * self.volume_root)


@dataclass(frozen=True)
class RodPreconditioning:
    """How the per-rod block preconditioner runs.

    Attributes
    ----------
    regularisation : float
        ``eps`` of :meth:`RodBlockPreconditioner.build`.
    refresh : int
        Iterations between two builds (each a contact search and a restart of the curvature pairs).
    """

    regularisation: float = 0.1
    refresh: int = 1000

    def __post_init__(self):
        if not self.regularisation > 0:
            raise ValueError(f"RodPreconditioning: regularisation = {self.regularisation!r} must be positive")
        if not (isinstance(self.refresh, int) and self.refresh > 0):
            raise ValueError(f"RodPreconditioning: refresh = {self.refresh!r} must be a positive integer")


class IdentityMap:
    """No preconditioner: the L-BFGS runs in the minimiser's own coordinates."""

    @staticmethod
    def update(iteration, coordinates, evaluation):
        """Never rebuilt: returns False."""
        return False

    @staticmethod
    def reduce_gradient(gradient):
        """The gradient itself."""
        return gradient

    @staticmethod
    def expand_direction(direction):
        """The direction itself."""
        return direction

    @staticmethod
    def reduce_step(step):
        """The step itself."""
        return step


class BlockMap(RodBlockPreconditioner):
    """The per-rod block map of a :class:`~openmm_sc.relax.rigid_lbfgs.RigidRodObjective`, rebuilt on a schedule.

    Parameters
    ----------
    objective : RigidRodObjective
        The objective whose coordinates are preconditioned.
    settings : RodPreconditioning
        Regularisation and refresh interval.
    """

    def __init__(self, objective, settings):
        super().__init__(objective.n, bool(objective.pressure), settings.regularisation)
        self.objective, self.refresh = objective, settings.refresh
        self.builds = 0

    def update(self, iteration, coordinates, evaluation):
        """Rebuild from the contacts of ``evaluation`` every ``refresh`` iterations; whether it rebuilt."""
        if self.built and iteration % self.refresh:
            return False
        objective = self.objective
        contacts = find_contacts(objective.force, evaluation["x"], evaluation["box"])
        log_volume = coordinates[6 * objective.n] / objective.volume_scale if objective.pressure else 0.0
        blocks = rod_stiffness_blocks(contacts, objective.axes, objective.rotation_scale, log_volume)
        curvature = (volume_curvature(contacts, objective.volume_scale, objective.pressure, evaluation["volume"])
                     if objective.pressure else None)
        self.build(blocks, objective.axes, curvature)
        self.builds += 1
        return True
