"""Quasi-Newton minimisation in the rods' rigid-body coordinates.

Coordinates
-----------
Every rod has its centre ``R`` (3) and an orientation ``u``; a step rotates
``u`` by a rotation vector ``w`` normal to ``u`` (2 degrees of freedom, spin
about the axis is none). After every accepted step the orientations are
re-based (``u <- rot(w) u``, ``w <- 0``), so the two real particles sit at
``R +- a u`` and every rod is exactly rigid by construction: there are no
penalty springs. The gradient is ``dE/dR = -F`` and ``dE/dw = -tau`` (net
force and torque from the real particles' forces); along a line ``w = t d_w``
the rotation axis is fixed, so ``d E / dt = -(F . d_R + tau . d_w)`` exactly.

Preconditioning: the rotation coordinate is ``a w`` with ``a`` the rod's
radius of gyration (the real particles' half separation, ``m a^2 = I``), so
that both kinds of coordinate are displacements and the curvatures are alike.

Pressure
--------
With a target pressure ``P`` the objective is the enthalpy ``H = E + P V``
and ``v = ln V`` is one more coordinate: centres ``R = exp((v - v_0)/3) q``
follow the box affinely (rods rigid). Since ``p = -dE/dV`` under affine
scaling (the virial pressure of Eq. (6), :func:`openmm_sc.model.contacts.pressure_tensor`),
``dH/dv = (P - p) V``: an unjammed state (``p = 0``) is pushed to compress
from the first iteration on, an over-compressed one to expand. ``v`` is
scaled by ``s_v = L sqrt(N) / 6``, the root-mean-square displacement of the
centres per unit of ``v`` in a cubic box of edge ``L``.

Minimiser
---------
Two-loop L-BFGS (memory ``m``, initial inverse Hessian ``s.y / y.y``) with a
line search on the directional derivative: the energy is piecewise quadratic
(contacts open and close along the line), so ``phi'(t)`` is continuous and
piecewise linear and the search brackets its root by secant steps, accepting
the strong-Wolfe curvature condition ``|phi'(t)| <= c_2 |phi'(0)|``. Energy
decrease (Armijo) is tested only where it exceeds the energy's rounding
(near force balance ``E`` cannot resolve the changes). A direction that is
not a descent direction restarts the memory.

Cost
----
An iteration's own arithmetic is a few products of vectors of ``5 N + 1``
numbers and of the ``m x n`` curvature ring with one vector: memory-bound
work that a threaded BLAS only slows. On the shared 2-core development
machine under load, OpenBLAS's two threads made a 16,800-number dot product
cost 2.3 ms and the iterations' own work 31 ms against a 25 ms force
evaluation (alpha = 20, N = 3,360); the minimiser therefore runs with BLAS
limited to :data:`BLAS_THREADS` thread (through ``threadpoolctl``), which
cut 1,500 iterations from 89 s to 35 s there.

An evaluation is one call of the force's compiled rigid-body objective
(:mod:`openmm_sc.relax.rigid_objective`: centres, axes and rotations in;
energy, net forces, torques and virial out; no particle positions or forces
copied), where it applies; elsewhere the particles are placed in the Context
and its forces reduced to the rods. An iteration passes over the ``m x n``
ring three times (:class:`CurvatureMemory`). At N = 8144 (alpha = 40, CPU,
one thread) the rest of an iteration, its own algebra and bookkeeping, costs
about 0.8 of the objective's call
(``benchmarks/results/rigid_objective.json``); keeping the ring in single
precision (products accumulated in double) did not make it cheaper there.
"""

import time
from dataclasses import dataclass

import numpy as np
import openmm
from threadpoolctl import threadpool_limits

from openmm_sc._progress import criterion_bar
from openmm_sc.model.packing import box_volume
from openmm_sc.model.rods import find_spherocylinder_force, rod_topology
from openmm_sc.relax.criteria import (
    MinimizationResult,
    mean_contact_force,
    relative_residual,
    rod_reach,
)
from openmm_sc.relax.rigid_objective import (
    Evaluation,
    ObjectiveUnavailableError,
    compiled_rigid_body_forces,
    report_fallback,
)
from openmm_sc.relax.rod_preconditioner import BlockMap, IdentityMap

NM = openmm.unit.nanometer
KJ = openmm.unit.kilojoule_per_mole
# BLAS threads while the minimiser runs (see "Cost" above).
BLAS_THREADS = 1


def in_unit(quantity, unit):
    """The numbers of ``quantity`` in ``unit``; without a copy when it is already in ``unit``.

    ``Quantity.value_in_unit`` deep-copies the array even for the same unit (4 % of an enthalpy
    minimisation's time at N = 8144).
    """
    if quantity.unit == unit:
        return quantity._value
    return quantity.value_in_unit(unit)


def cross_rows(a, b):
    """Row-wise cross products ``a_i x b_i`` of two (N, 3) arrays (``np.cross`` without its axis handling)."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=1)


def row_norms(a):
    """Euclidean norm of every row of an (N, 3) array."""
    return np.sqrt(np.einsum("ij,ij->i", a, a))


def rotate_axes(axes, rotation_vectors):
    """Rotate unit vectors by rotation vectors (Rodrigues), one per row.

    ``u' = u cos t + (k x u) sin t + k (k . u)(1 - cos t)`` with ``t = |w|``,
    ``k = w / t``.

    Parameters
    ----------
    axes : numpy.ndarray, shape (N, 3)
        Unit vectors.
    rotation_vectors : numpy.ndarray, shape (N, 3)
        Rotation vectors ``w`` (rad).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Rotated unit vectors, renormalised.
    """
    angle = row_norms(rotation_vectors)
    k = rotation_vectors / np.where(angle > 0, angle, 1.0)[:, None]
    cos, sin = np.cos(angle)[:, None], np.sin(angle)[:, None]
    rotated = axes * cos + cross_rows(k, axes) * sin + k * (np.einsum("ij,ij->i", k, axes)[:, None] * (1 - cos))
    return rotated / row_norms(rotated)[:, None]


class CurvatureMemory:
    """The last ``m`` curvature pairs ``(s, y)`` of L-BFGS and the product ``-H g`` in compact form.

    ``H = gamma I + [S, gamma Y] W [S, gamma Y]^T`` (Byrd, Nocedal and
    Schnabel 1994) with ``S``, ``Y`` the pairs as columns, oldest first,
    ``gamma = s.y / y.y`` of the newest pair, ``R`` the upper triangle of
    ``S^T Y``, ``D`` its diagonal and ``W = [[R^-T (D + gamma Y^T Y) R^-1,
    -R^-T], [-R^-1, 0]]``: the two-loop recursion's ``H``. The pairs sit in a
    ring of ``m`` rows and the inner products ``S^T Y``, ``Y^T Y`` are kept up
    to date pair by pair.

    The ring's products with the gradient, ``S^T g`` and ``Y^T g``, follow
    from the last ones when the new pair's ``y`` is the change of the
    gradient: ``S^T g_{k+1} = S^T g_k + S^T y_k`` and ``Y^T g_{k+1} = Y^T g_k
    + Y^T y_k``, both of which :meth:`add` computes anyway (only the new pair's
    two products with ``g_{k+1}`` are new). A direction then costs one pass
    over the ring (``-H g`` as a combination of its rows) and a pair two
    (``[S; Y] y`` and ``Y s``), where computing ``S^T g`` and ``Y^T g`` afresh
    costs two more: the ring is larger than the force evaluation's data
    (20 x 48,865 numbers each for ``S`` and ``Y`` at N = 8144), so these
    passes set the cost of an iteration's own algebra.

    Parameters
    ----------
    memory : int
        Pairs kept (``m``).
    """

    def __init__(self, memory):
        if not (isinstance(memory, int | np.integer) and memory > 0):
            raise ValueError(f"CurvatureMemory: memory = {memory!r} must be a positive integer")
        self.memory = int(memory)
        self.s = self.y = None
        self.clear()

    def clear(self):
        """Forget every pair (a restart)."""
        self.order = []  # ring slots, oldest pair first
        # (g, S g, Y g) of the last direction, and the same for the gradient the next one will be at.
        self.products = self.next_products = None

    @property
    def size(self):
        """Number of pairs kept."""
        return len(self.order)

    def add(self, s, y, next_gradient=None):
        """Keep ``(s, y)`` if its curvature ``s.y`` is positive; returns whether it was kept.

        ``next_gradient`` is ``g_{k+1} = g_k + y`` when the last :meth:`direction`
        was at ``g_k``; the next direction at ``g_{k+1}`` then reuses the products.
        """
        self.next_products = None
        sy = float(s @ y)
        if not sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            return False
        m = self.memory
        if self.s is None or self.s.shape[1] != len(s):
            self.pairs = np.zeros((2 * m, len(s)))
            self.s, self.y = self.pairs[:m], self.pairs[m:]
            self.sy, self.yy = np.zeros((m, m)), np.zeros((m, m))
            self.clear()
        if len(self.order) == m:
            slot = self.order.pop(0)
        else:
            slot = next(k for k in range(m) if k not in self.order)
        self.s[slot], self.y[slot] = s, y
        self.order.append(slot)
        # Rows of slots not in use hold stale numbers; only the slots in self.order are ever read.
        with_y = self.pairs @ y
        self.sy[slot, :] = self.y @ s
        self.sy[:, slot] = with_y[:m]
        self.yy[slot, :] = self.yy[:, slot] = with_y[m:]
        if next_gradient is not None and (self.products is not None or len(self.order) == 1):
            if self.products is None:  # the first pair: no other products to carry
                s_g, y_g = np.zeros(m), np.zeros(m)
            else:
                s_g, y_g = self.products[1] + with_y[:m], self.products[2] + with_y[m:]
            s_g[slot], y_g[slot] = s @ next_gradient, y @ next_gradient
            self.next_products = (next_gradient, s_g, y_g)
        return True

    def direction(self, gradient):
        """``-H g`` (``-g`` without pairs)."""
        if not self.order:
            self.products = None
            return -gradient
        if self.next_products is not None and self.next_products[0] is gradient:
            self.products = self.next_products
        else:
            self.products = (gradient, self.s @ gradient, self.y @ gradient)
        order = self.order
        sy = self.sy[np.ix_(order, order)]
        newest = order[-1]
        gamma = self.sy[newest, newest] / self.yy[newest, newest]
        r = np.triu(sy)
        s_g, y_g = self.products[1][order], self.products[2][order]
        a = np.linalg.solve(r, s_g)
        top = np.linalg.solve(r.T, np.diag(sy) * a + gamma * (self.yy[np.ix_(order, order)] @ a) - gamma * y_g)
        coefficients = np.zeros(2 * self.memory)
        coefficients[order] = top
        coefficients[self.memory + np.asarray(order)] = -gamma * a
        return -(gamma * gradient + coefficients @ self.pairs)


@dataclass
class LinePoint:
    """One trial of the line search: step ``t``, value ``phi(t)``, slope ``phi'(t)`` and the evaluation."""

    t: float
    value: float
    slope: float
    evaluation: object = None


def sufficient_decrease(start, trial, c1, resolution):
    """Armijo's condition where the energy resolves it, else the trapezoid estimate of the change.

    ``phi(t) <= phi(0) + c_1 t phi'(0)`` when ``|t phi'(0)|`` exceeds the
    rounding ``resolution |phi(0)|`` a hundredfold; otherwise the change
    ``t (phi'(0) + phi'(t)) / 2`` (exact for a quadratic) must satisfy it.
    """
    expected = trial.t * start.slope
    if abs(expected) > 100 * resolution * max(abs(start.value), 1e-300):
        return trial.value <= start.value + c1 * expected
    return 0.5 * trial.t * (start.slope + trial.slope) <= c1 * expected


def next_trial_step(low, high, previous, t_max):
    """The next step of the line search: extrapolate until the slope's root is bracketed, then secant.

    Parameters
    ----------
    low : LinePoint
        The longest step so far that still descends steeply.
    high : LinePoint or None
        The shortest step that overshoots (or failed), if any.
    previous : LinePoint or None
        The trial before ``low`` (for the secant while extrapolating).
    t_max : float
        The largest step allowed.
    """
    if high is None:
        guess = 4.0 * low.t
        if previous is not None and low.slope > previous.slope:
            guess = low.t - low.slope * (low.t - previous.t) / (low.slope - previous.slope)
        return min(float(np.clip(guess, 1.5 * low.t, 10.0 * low.t)), t_max)
    width = high.t - low.t
    if np.isfinite(high.slope) and high.slope > 0 > low.slope:
        guess = low.t - low.slope * width / (high.slope - low.slope)
        return float(np.clip(guess, low.t + 0.05 * width, high.t - 0.05 * width))
    return low.t + 0.5 * width


def derivative_line_search(evaluate, start, t_initial, t_max, c1=1e-4, c2=0.9, resolution=1e-12, max_trials=30):
    """A step along a descent direction meeting the strong-Wolfe conditions, from slopes.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(t) -> LinePoint``.
    start : LinePoint
        ``t = 0`` with ``slope < 0``.
    t_initial, t_max : float
        First trial and largest step.
    c1, c2 : float
        Sufficient decrease and curvature constants.
    resolution : float
        Relative rounding of the values (1e-12 in double precision).
    max_trials : int
        Most evaluations.

    Returns
    -------
    accepted : LinePoint or None
        The step taken; a descending step short of the conditions when the
        trials ran out, None when no trial decreased the objective.
    trials : int
        Evaluations made.
    """
    low, high, previous = start, None, None
    t = min(t_initial, t_max)
    for trial_index in range(1, max_trials + 1):
        trial = evaluate(t)
        finite = np.isfinite(trial.value) and np.isfinite(trial.slope)
        if not finite or not sufficient_decrease(start, trial, c1, resolution) or trial.slope > c2 * -start.slope:
            high = trial
        elif trial.slope < c2 * start.slope:
            previous, low = low, trial
            if trial.t >= t_max:
                return trial, trial_index
        else:
            return trial, trial_index
        t = next_trial_step(low, high, previous, t_max)
        if high is not None and high.t - low.t <= 1e-14 * high.t:
            break
    return (low if low.t > 0 else None), trial_index


class RigidRodObjective:
    """The energy (or enthalpy) of a Context's rods as a function of their rigid-body coordinates.

    The coordinate vector is ``[q (3N), a w (3N), s_v v]``, the last entry only
    with a target pressure; see the module docstring. Fixed rods (real
    particles of zero mass) do not move: their gradient entries are zero.

    Parameters
    ----------
    context : openmm.Context
        Holds the rods; its positions are the start.
    pressure : float, optional
        Target pressure ``P`` (kJ/mol/nm^3); the volume becomes a coordinate.
    min_edge : float, optional
        Smallest box edge the volume may reach (nm); the minimum-image limit
        ``2 (l_max + d_max)`` by default.
    rotation_scale : float
        The rotation coordinate is ``rotation_scale a w``.
    compiled : bool
        Evaluate through the force's compiled rigid-body objective where it
        applies (:mod:`openmm_sc.relax.rigid_objective`); False: always through
        the Context's particle forces.
    """

    def __init__(self, context, pressure=None, min_edge=None, rotation_scale=1.0, compiled=True):
        self.context, self.pressure = context, pressure
        system = context.getSystem()
        self.force = find_spherocylinder_force(system)
        self.topology = top = rod_topology(system, self.force)
        state = context.getState(getPositions=True)
        x = np.array(state.getPositions(asNumpy=True).value_in_unit(NM), dtype=float)
        self.box0 = np.asarray(state.getPeriodicBoxVectors(asNumpy=True).value_in_unit(NM), dtype=float)
        self.volume0 = float(np.linalg.det(self.box0))
        self.positions = x
        self.centres = 0.5 * (x[top.real1] + x[top.real2])
        separation = x[top.real2] - x[top.real1]
        self.half = 0.5 * np.linalg.norm(separation, axis=1)
        is_rod = self.half > 0
        self.single = top.real1 == top.real2
        self.axes = np.where(is_rod[:, None], separation / np.where(is_rod, 2 * self.half, 1.0)[:, None], [0, 0, 1.0])
        self.cap_offsets = [np.einsum("ij,ij->i", x[caps] - self.centres, self.axes) for caps in (top.cap1, top.cap2)]
        # Every particle of a rod sits at R + c u: the real ones at c = -+ a, the cap centres at their offsets.
        self.placed = np.concatenate([top.real1, top.real2, top.cap1, top.cap2])
        self.offsets = np.stack([-self.half, self.half, *self.cap_offsets])[:, :, None]
        self.places_all = np.unique(self.placed).size == len(x)
        self.reach = rod_reach(top, x)
        masses = np.array([system.getParticleMass(int(i)).value_in_unit(openmm.unit.dalton) for i in top.real1])
        self.mobile = masses > 0
        self.rotation_scale = rotation_scale * np.where(is_rod, self.half, 1.0)
        self.n = top.n_rods
        self.volume_scale = float(np.cbrt(self.volume0) * np.sqrt(self.n) / 6)
        # 1e-9 above the limit: exp(v/3) at the bound must not round the box below what the kernel accepts.
        edge = 2 * float(np.max(2 * self.reach)) * (1 + 1e-9) if min_edge is None else float(min_edge)
        self.min_log_volume = 3 * np.log(edge / np.min(np.linalg.norm(self.box0, axis=1))) if pressure else -np.inf
        # The kernel sums the virial with the forces when the rods' force is the System's only force;
        # otherwise (or on a platform without it) p comes from sum F.R and a difference of E in the box.
        self.kernel_virial = system.getNumForces() == 1
        self.all_mobile = bool(np.all(self.mobile))
        self.compiled = (compiled_rigid_body_forces(context, self.force, np.stack(self.cap_offsets, axis=1))
                         if compiled else None)

    @property
    def size(self):
        """Number of coordinates."""
        return 6 * self.n + (1 if self.pressure else 0)

    def start(self):
        """The coordinates of the current configuration (rotations re-based to zero)."""
        return np.concatenate([self.centres.ravel(), np.zeros(3 * self.n), [0.0] if self.pressure else []])

    def split(self, coordinates):
        """Centres ``R`` (nm), rotation vectors ``w`` (rad) and ``v - v_0``."""
        n = self.n
        v = coordinates[6 * n] / self.volume_scale if self.pressure else 0.0
        q = coordinates[:3 * n].reshape(n, 3)
        w = coordinates[3 * n:6 * n].reshape(n, 3) / self.rotation_scale[:, None]
        return np.exp(v / 3) * q, w, v

    def place(self, coordinates):
        """Positions of every particle (real and cap centres) and the box for ``coordinates``."""
        centres, w, v = self.split(coordinates)
        axes = rotate_axes(self.axes, w)
        return self.place_rods(centres, axes), self.box0 * np.exp(v / 3), axes

    def place_rods(self, centres, axes):
        """Positions of every particle of rods at ``centres`` (nm) with unit ``axes``.

        The cap centres are placed here at ``R + c u`` (``c`` their offsets along
        the axis at the start), where a ``TwoParticleAverageSite`` puts them to
        rounding, so no ``computeVirtualSites`` is needed per evaluation.
        """
        x = np.empty_like(self.positions) if self.places_all else self.positions.copy()
        x[self.placed] = (centres + self.offsets * axes).reshape(-1, 3)
        return x

    def __call__(self, coordinates):
        """Objective and gradient: ``(H, dH/dx, evaluation)``; ``evaluation`` holds forces, torques, pressure.

        One call of the force's compiled rigid-body objective where it applies
        (:mod:`openmm_sc.relax.rigid_objective`), else the particle forces of
        the Context reduced to the rods.
        """
        centres, w, v = self.split(coordinates)
        box = self.box0 * np.exp(v / 3) if self.pressure else self.box0
        volume = box_volume(box) if self.pressure else None
        values = self._compiled_forces(centres, w, box, volume) if self.compiled is not None else None
        if values is None:
            values = self._particle_forces(centres, w, box, volume)
        energy, forces, torques, axes, p, x = values
        if not self.all_mobile:
            forces[~self.mobile] = 0.0
            torques[~self.mobile] = 0.0
        n = self.n
        gradient = np.empty(self.size)
        np.multiply(forces, -np.exp(v / 3), out=gradient[:3 * n].reshape(n, 3))
        np.divide(torques, -self.rotation_scale[:, None], out=gradient[3 * n:6 * n].reshape(n, 3))
        evaluation = Evaluation(self.place_rods, energy=energy, forces=forces, torques=torques, centres=centres,
                                axes=axes, box=box)
        if x is not None:
            evaluation["x"] = x
        value = energy
        if self.pressure:
            gradient[6 * n] = (self.pressure - p) * volume / self.volume_scale
            value = energy + self.pressure * volume
            evaluation.update(pressure=p, volume=volume)
        return value, gradient, evaluation

    def _compiled_forces(self, centres, w, box, volume):
        """``(E, F, tau, u', p, None)`` from the compiled objective; None (said once) where the platform lacks it."""
        try:
            energy, forces, torques, axes, virial_trace = self.compiled(centres, self.axes, w, box)
        except ObjectiveUnavailableError as error:
            report_fallback(str(error))
            self.compiled = None
            return None
        return energy, forces, torques, axes, virial_trace / (3 * volume) if self.pressure else None, None

    def _particle_forces(self, centres, w, box, volume):
        """``(E, F, tau, u', p, x)`` through the Context: particles placed, particle forces reduced to the rods."""
        axes = rotate_axes(self.axes, w)
        x = self.place_rods(centres, axes)
        context = self.context
        if self.pressure:
            context.setPeriodicBoxVectors(*[openmm.Vec3(*row) for row in box])
        context.setPositions(x)
        state = context.getState(getEnergy=True, getForces=True)
        energy = state.getPotentialEnergy().value_in_unit(KJ)
        f = in_unit(state.getForces(asNumpy=True), KJ / NM)
        forces, torques = self.net_force_and_torque(f, axes)
        # The virial sums over every rod, fixed ones included; only mobile rods move.
        p = self.virial_pressure(forces, x, box, volume) if self.pressure else None
        return energy, forces, torques, axes, p, x

    def net_force_and_torque(self, f, axes):
        """Net force and torque on every rod from the real particles' forces.

        With the real particles at ``R -+ a u`` exactly, ``tau = a u x (f_2 - f_1)``.

        Parameters
        ----------
        f : numpy.ndarray, shape (n_particles, 3)
            Particle forces (kJ/mol/nm), the cap centres' handed to the real particles.
        axes : numpy.ndarray, shape (N, 3)
            The rods' unit axes.

        Returns
        -------
        forces, torques : numpy.ndarray, shape (N, 3)
            kJ/mol/nm and kJ/mol.
        """
        top = self.topology
        f1 = f[top.real1]
        f2 = np.where(self.single[:, None], 0.0, f[top.real2])
        return f1 + f2, cross_rows(self.half[:, None] * axes, f2 - f1)

    def virial_pressure(self, forces, x, box, volume):
        """``p = -dE/dV`` under affine scaling of the centres, the virial pressure of Eq. (6).

        ``p = trace(W) / (3 V)`` with ``W = sum_contacts f l^T`` summed by the
        force kernel during the force evaluation just made
        (``SpherocylinderForce.getVirial``); without it,
        :meth:`virial_pressure_by_difference`.
        """
        if self.kernel_virial:
            try:
                virial = self.force.getVirial(self.context)
                return float((virial[0] + virial[4] + virial[8]) / (3 * volume))
            except openmm.OpenMMException:
                self.kernel_virial = False
        return self.virial_pressure_by_difference(forces, x, box, volume)

    def virial_pressure_by_difference(self, forces, x, box, volume, step=1e-9):
        """The virial pressure from the rods' net forces and two extra energy evaluations.

        ``p = (sum_i F_i . R_i - dE/d epsilon|_x) / (3 V)``: the first term moves
        the centres with the box, the second is the derivative of ``E`` under
        ``box -> (1 + epsilon) box`` at fixed particle positions, which only
        pairs interacting across the boundary feel (central difference with
        ``epsilon = step``; the neighbour list survives such a rescaling). It
        counts every force of the System.
        """
        top = self.topology
        centres = 0.5 * (x[top.real1] + x[top.real2])
        self.context.setPositions(x)
        boundary = (self._energy_at_box(box * (1 + step)) - self._energy_at_box(box * (1 - step))) / (2 * step)
        self.context.setPeriodicBoxVectors(*[openmm.Vec3(*row) for row in box])
        return float((np.einsum("ij,ij->", forces, centres) - boundary) / (3 * volume))

    def _energy_at_box(self, box):
        self.context.setPeriodicBoxVectors(*[openmm.Vec3(*row) for row in box])
        return self.context.getState(getEnergy=True).getPotentialEnergy().value_in_unit(KJ)

    def rebase(self, coordinates, evaluation):
        """Adopt the orientations of ``evaluation`` and return ``coordinates`` with the rotations zeroed."""
        self.axes = evaluation["axes"]
        rebased = coordinates.copy()
        rebased[3 * self.n:6 * self.n] = 0.0
        return rebased

    def project(self, direction):
        """Remove the spin about each axis and the motion of fixed rods from a direction."""
        n = self.n
        w = direction[3 * n:6 * n].reshape(n, 3)
        w -= np.einsum("ij,ij->i", w, self.axes)[:, None] * self.axes
        direction[:3 * n].reshape(n, 3)[~self.mobile] = 0.0
        w[~self.mobile] = 0.0
        return direction

    def at_volume_limit(self, coordinates):
        """Whether ``ln V`` is within 1e-9 of its lower bound (the minimum-image box)."""
        return bool(self.pressure) and coordinates[6 * self.n] / self.volume_scale - self.min_log_volume < 1e-9

    def largest_step(self, coordinates, direction, max_move, max_log_volume_step=0.05):
        """The longest ``t`` with no rod moving more than ``max_move`` (nm) and ``ln V`` within its bounds."""
        n = self.n
        moves = np.einsum("ij,ij->i", *(2 * [direction[:6 * n].reshape(2 * n, 3)]))
        t = max_move / max(float(np.sqrt(np.max(moves, initial=0.0))), 1e-300)
        if self.pressure:
            dv = direction[6 * n] / self.volume_scale
            if dv != 0:
                t = min(t, max_log_volume_step / abs(dv))
            if dv < 0:
                t = min(t, (coordinates[6 * n] / self.volume_scale - self.min_log_volume) / -dv)
        return max(t, 0.0)


@dataclass
class Progress:
    """Where the quasi-Newton iteration stands."""

    iterations: int = 0
    evaluations: int = 0
    contact_force: float = float("nan")
    contact_force_iteration: int = -(10**9)


def residual_state(objective, evaluation, criteria, progress, refresh=50, long_refresh=1000):
    """Absolute and relative residuals of an evaluation and the criterion met (or None).

    The mean contact force ``f_c`` (a contact search of its own) is
    recomputed every ``refresh`` iterations while the relative residual is
    within a factor 10 of its tolerance, every ``long_refresh`` iterations
    otherwise, and whenever the residuals look converged, so a stop is always
    judged on a current ``f_c``. At a target pressure the volume must also be
    converged, ``|p - P| < volume_tolerance P``.
    """
    forces, torques = evaluation["forces"], evaluation["torques"]
    force_norms, torque_norms = row_norms(forces), row_norms(torques)
    max_force = float(np.max(force_norms, initial=0.0))
    max_torque = float(np.max(torque_norms, initial=0.0))
    worst = float(np.max(np.maximum(force_norms, torque_norms / objective.reach), initial=0.0))

    def relative_to(contact_force):
        if worst == 0:
            return 0.0
        return worst / contact_force if contact_force > 0 else float("inf")

    age = progress.iterations - progress.contact_force_iteration
    relative = relative_to(progress.contact_force)
    near = not relative > 10 * criteria.relative_tolerance
    if criteria.needs_contacts and (age >= long_refresh or (near and age >= refresh)):
        _refresh_contact_force(objective, evaluation, progress)
        relative = relative_to(progress.contact_force)
    energy_per_rod = evaluation["energy"] / max(objective.n, 1)
    reason = criteria.residual_met(max_force, max_torque, relative, energy_per_rod)
    if reason and criteria.needs_contacts and progress.contact_force_iteration != progress.iterations:
        _refresh_contact_force(objective, evaluation, progress)
        relative = relative_to(progress.contact_force)
        reason = criteria.residual_met(max_force, max_torque, relative, energy_per_rod)
    if reason and objective.pressure and not abs(evaluation["pressure"] - objective.pressure) < (
            criteria.volume_tolerance * objective.pressure):
        reason = None
    return reason, max_force, max_torque, relative


def _refresh_contact_force(objective, evaluation, progress):
    progress.contact_force = mean_contact_force(objective.force, evaluation["x"], evaluation["box"])
    progress.contact_force_iteration = progress.iterations


def _energy_resolution(context):
    """Relative rounding of the energy: 1e-12 in double precision, 1e-5 in single or mixed."""
    platform = context.getPlatform()
    if "Precision" in platform.getPropertyNames():
        if platform.getPropertyValue(context, "Precision") != "double":
            return 1e-5
    return 1e-12


def minimize_rigid_lbfgs(context, criteria, max_iterations=1_000_000, max_time=None, pressure=None, memory=20,
                         max_move=0.3, rotation_scale=2.0, progress=False, callback=None, objective="compiled",
                         preconditioner=None):
    """Relax the rods of a Context by L-BFGS in their rigid-body coordinates.

    Parameters
    ----------
    context : openmm.Context
        Holds the rods (any platform and integrator); left at the final
        configuration (and box, with ``pressure``).
    criteria : ConvergenceCriteria
        ``"residual"``, ``"relative"`` or ``"both"`` (``"paper"`` is a FIRE
        criterion and is refused).
    max_iterations : int
        Iteration limit.
    max_time : float, optional
        Wall-time limit (s).
    pressure : float, optional
        Target pressure ``P`` (kJ/mol/nm^3): minimise ``H = E + P V``.
    memory : int
        L-BFGS pairs ``m``.
    max_move : float
        Largest displacement of a rod centre or of a real particle by
        rotation in one step (nm).
    rotation_scale : float
        Preconditioner: the rotation coordinates are ``rotation_scale a w``
        with ``a`` the radius of gyration.
    progress : bool
        Show a progress bar.
    callback : callable, optional
        ``callback(iterations, evaluation, relative)`` after every convergence
        check that did not stop the run (``evaluation`` a dict with
        ``energy``, ``forces``, ``torques``, ``x``, ``box`` and, with
        ``pressure``, ``pressure`` and ``volume``, all of the iteration just
        accepted, whatever trial the Context holds, and ``evaluations``, the
        evaluations of this call so far; ``relative`` the relative residual
        on the latest ``f_c``); a true return value stops the run with the
        stop reason it names (a str) or ``"callback"``. What it raises
        propagates (the Context is then left wherever the run was).
    objective : str
        ``"compiled"``: each evaluation is one call of the force's compiled
        rigid-body objective where it applies (the System's only force, a
        platform that has it), else the particle route, said once;
        ``"particles"``: always the Context's particle forces.
    preconditioner : RodPreconditioning, optional
        Run the L-BFGS in the coordinates of the per-rod contact-stiffness
        blocks (:mod:`openmm_sc.relax.rod_preconditioner`), rebuilt every
        ``refresh`` iterations; None: the scalar ``s.y / y.y`` alone.

    Returns
    -------
    MinimizationResult
        ``steps`` counts iterations, ``evaluations`` energy-and-force
        evaluations; ``pressure`` is ``P`` (nan without).
    """
    if objective not in ("compiled", "particles"):
        raise ValueError(f"minimize_rigid_lbfgs: objective = {objective!r} must be 'compiled' or 'particles'")
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
        return _minimize_rigid_lbfgs(context, criteria, max_iterations, max_time, pressure, memory, max_move,
                                     rotation_scale, progress, callback, objective == "compiled", preconditioner)


def _minimize_rigid_lbfgs(context, criteria, max_iterations, max_time, pressure, memory, max_move, rotation_scale,
                          progress, callback, compiled, preconditioning):
    if criteria.criterion == "paper":
        raise ValueError("minimize_rigid_lbfgs: criterion = 'paper' needs kinetic energy; use 'residual', "
                         "'relative' or 'both'")
    if pressure is not None and not (np.isfinite(pressure) and pressure > 0):
        raise ValueError(f"minimize_rigid_lbfgs: pressure = {pressure!r} must be positive and finite")
    if not max_move > 0:
        raise ValueError(f"minimize_rigid_lbfgs: max_move = {max_move!r} must be positive")
    clock = time.perf_counter()
    objective = RigidRodObjective(context, pressure, rotation_scale=rotation_scale, compiled=compiled)
    resolution = _energy_resolution(context)
    state, bar = Progress(), criterion_bar(progress, "rigid-lbfgs")
    coordinates = objective.start()
    value, gradient, evaluation = objective(coordinates)
    state.evaluations = 1
    curvature = CurvatureMemory(memory)
    coordinate_map = (IdentityMap() if preconditioning is None
                      else BlockMap(objective, preconditioning))
    reduced = None
    failures = 0
    while True:
        reason, max_force, max_torque, relative = residual_state(objective, evaluation, criteria, state)
        if not (np.isfinite(value) and np.all(np.isfinite(gradient))):
            reason = "not_finite"
        reason = reason or _limit_reached(state, max_iterations, max_time, clock)
        if reason is None and callback is not None:
            evaluation["evaluations"] = state.evaluations
            answer = callback(state.iterations, evaluation, relative)
            if answer:
                reason = answer if isinstance(answer, str) else "callback"
        if bar is not None:
            bar.show(criteria.residual_in_tolerances(max_force, max_torque, relative), state.iterations,
                     force=f"{max_force:.2e}", torque=f"{max_torque:.2e}", relative=f"{relative:.2e}")
        if reason is not None:
            break
        if coordinate_map.update(state.iterations, coordinates, evaluation):
            curvature.clear()
            reduced = None
        if reduced is None:
            reduced = coordinate_map.reduce_gradient(gradient)
        step = _quasi_newton_step(objective, coordinates, value, gradient, reduced, curvature, coordinate_map,
                                  max_move, resolution, state)
        state.iterations += 1
        if step is None:
            failures += 1
            curvature.clear()
            if failures >= 3:
                reason = "min_volume" if objective.at_volume_limit(coordinates) else "line_search"
                break
            continue
        failures = 0
        coordinates, value, gradient, evaluation, reduced = step
    if bar is not None:
        bar.close(met=reason == criteria.criterion)
    if np.isnan(state.contact_force) or state.contact_force_iteration != state.iterations:
        _refresh_contact_force(objective, evaluation, state)
        relative = relative_residual(evaluation["forces"], evaluation["torques"], objective.reach, state.contact_force)
    _leave_context_at(objective, evaluation)
    converged = reason in ("residual", "relative", "both")
    return MinimizationResult(converged, reason, state.iterations, evaluation["energy"], max_force, max_torque,
                              0.0, time.perf_counter() - clock, "rigid-lbfgs", state.evaluations,
                              state.contact_force, relative, float("nan") if pressure is None else float(pressure))


def _quasi_newton_step(objective, coordinates, value, gradient, reduced, curvature, coordinate_map, max_move,
                       resolution, state):
    """One L-BFGS iteration: direction, line search, curvature pair. Returns the new point or None.

    ``reduced`` is the gradient in the preconditioned coordinates of ``coordinate_map``
    (the gradient itself without a preconditioner), where the curvature pairs live.
    """
    direction = objective.project(coordinate_map.expand_direction(curvature.direction(reduced)))
    slope = float(gradient @ direction)
    if not slope < 0:
        curvature.clear()
        direction = objective.project(coordinate_map.expand_direction(-reduced))
        slope = float(gradient @ direction)
        if not slope < 0:
            return None
    t_max = objective.largest_step(coordinates, direction, max_move)
    if not t_max > 0:
        return None

    def evaluate(t):
        trial = coordinates + t * direction
        trial_value, trial_gradient, evaluation = objective(trial)
        state.evaluations += 1
        return LinePoint(t, trial_value, float(trial_gradient @ direction), (trial, trial_gradient, evaluation))

    accepted, _ = derivative_line_search(evaluate, LinePoint(0.0, value, slope), 1.0, t_max, resolution=resolution)
    if accepted is None:
        return None
    trial, trial_gradient, evaluation = accepted.evaluation
    trial_reduced = coordinate_map.reduce_gradient(trial_gradient)
    curvature.add(coordinate_map.reduce_step(accepted.t * direction), trial_reduced - reduced, trial_reduced)
    return objective.rebase(trial, evaluation), accepted.value, trial_gradient, evaluation, trial_reduced


def _limit_reached(state, max_iterations, max_time, clock):
    if state.iterations >= max_iterations:
        return "max_steps"
    if max_time is not None and time.perf_counter() - clock > max_time:
        return "max_time"
    return None


def _leave_context_at(objective, evaluation):
    """Put the Context at the reported configuration (the last evaluation may have been a rejected trial)."""
    context = objective.context
    if objective.pressure:
        context.setPeriodicBoxVectors(*[openmm.Vec3(*row) for row in evaluation["box"]])
    context.setPositions(evaluation["x"])
    context.computeVirtualSites()
    context.setVelocities(np.zeros((context.getSystem().getNumParticles(), 3)))
