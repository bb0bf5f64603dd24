"""SpherocylinderForce geometry on Reference: analytic pairs, finite differences, periodic boxes.

Rods here are two real particles at the cap centres (helpers.RodScene), so
the energy is a function of the cap coordinates alone.
"""

import numpy as np
import openmm
import pytest
from helpers import (
    END_I,
    END_J,
    ENERGY,
    FORCE,
    OVERLAP,
    ROD_I,
    ROD_J,
    S_STAR,
    SEPARATION,
    T_STAR,
    RodScene,
    S,
    T,
    finite_difference_forces,
    finite_difference_torques,
    random_rotation,
    rod_force_torque,
    unit,
    vec3_list,
)

import openmm_sc

RECTANGULAR = np.array([[9.0, 0, 0], [0, 9.5, 0], [0, 0, 10.0]])
TRICLINIC = np.array([[10.0, 0, 0], [3.0, 10.0, 0], [-4.0, 4.5, 10.0]])
BOXES = {"open": None, "rectangular": RECTANGULAR, "triclinic": TRICLINIC}


def transformed(scene_builder, rotation, shift):
    """Build a scene, then rotate and translate all of its rods rigidly."""
    scene = scene_builder()
    scene.caps = [rotation @ p + shift for p in scene.caps]
    return scene


def check_pair(scene, energy, force_i, torque_i, torque_j, rotation=None):
    """Energy, net force on rod 0 (= minus that on rod 1) and torques about the rod centres."""
    rotation = np.eye(3) if rotation is None else rotation
    e, forces = scene.evaluate()
    assert e == pytest.approx(energy, rel=1e-12, abs=1e-15)
    net, torque = rod_force_torque(scene.positions, forces, 2)
    np.testing.assert_allclose(net[0], rotation @ force_i, atol=1e-12)
    np.testing.assert_allclose(net[1], -(rotation @ force_i), atol=1e-12)
    np.testing.assert_allclose(torque[0], rotation @ torque_i, atol=1e-12)
    np.testing.assert_allclose(torque[1], rotation @ torque_j, atol=1e-12)
    contacts = scene.contacts()
    assert len(contacts) == 1
    c = contacts[0]
    assert c[ENERGY] == pytest.approx(energy, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(c[FORCE], rotation @ force_i, atol=1e-12)
    return c, forces


# --- analytic cases ---------------------------------------------------------------------------


@pytest.mark.parametrize("a, b", [(0.0, 0.0), (0.7, -0.4), (-1.9, 1.3)])
@pytest.mark.parametrize("frame", [0, 1])
def test_perpendicular_crossed_rods(a, b, frame):
    """Rod 0 along x, rod 1 along y, a height r above the point (a, 0, 0): E = (k/2)(d_ij - r)^2."""
    k, r, d0, d1 = 2.5, 0.9, 1.0, 1.4
    rotation = random_rotation(np.random.default_rng(frame)) if frame else np.eye(3)
    shift = np.array([3.0, -1.0, 2.0]) * frame

    def build():
        scene = RodScene(spring=k)
        scene.add([0, 0, 0], [1, 0, 0], 4.0, d0)
        scene.add([a, b, r], [0, 1, 0], 3.0, d1)
        return scene

    scene = transformed(build, rotation, shift)
    delta = 0.5 * (d0 + d1) - r
    f = np.array([0, 0, -k * delta])
    # Contact at s = a on rod 0 and t = -b on rod 1: torques s u_0 x f and t u_1 x (-f).
    c, forces = check_pair(
        scene, 0.5 * k * delta**2, f, np.cross([a, 0, 0], f), np.cross([0, -b, 0], -f), rotation
    )
    assert c[S] == pytest.approx(a, abs=1e-12) and c[T] == pytest.approx(-b, abs=1e-12)
    assert c[S_STAR] == pytest.approx(a, abs=1e-12) and c[T_STAR] == pytest.approx(-b, abs=1e-12)
    assert c[OVERLAP] == pytest.approx(delta, rel=1e-12)
    assert (c[END_I], c[END_J]) == (0, 0)
    # The lever rule: the cap at +x carries the fraction (1 + a/h)/2 of the force on rod 0.
    np.testing.assert_allclose(forces[1], rotation @ f * (0.5 + 0.5 * a / 2.0), atol=1e-12)


@pytest.mark.parametrize("length1", [3.0, 2.0])
@pytest.mark.parametrize("offset", [0.0, 0.3, 1.0, 1.7, 2.4])
@pytest.mark.parametrize("frame", [0, 1])
def test_parallel_side_by_side(length1, offset, frame):
    """Parallel rods 0.9 apart: a normal force at the centre of the backbones' overlap."""
    k, gap, length0 = 1.0, 0.9, 3.0
    rotation = random_rotation(np.random.default_rng(10 + frame)) if frame else np.eye(3)

    def build():
        scene = RodScene(spring=k)
        scene.add([0, 0, 0], [0, 0, 1], length0, 1.0)
        scene.add([gap, 0, offset], [0, 0, 1], length1, 1.0)
        return scene

    scene = transformed(build, rotation, np.zeros(3))
    lower, upper = max(-length0 / 2, offset - length1 / 2), min(length0 / 2, offset + length1 / 2)
    s = 0.5 * (lower + upper)
    t = s - offset
    delta = 1.0 - gap
    f = np.array([-k * delta, 0, 0])
    c, _ = check_pair(
        scene, 0.5 * k * delta**2, f, np.cross([0, 0, s], f), np.cross([0, 0, t], -f), rotation
    )
    assert c[S] == pytest.approx(s, abs=1e-9) and c[T] == pytest.approx(t, abs=1e-9)
    assert c[OVERLAP] == pytest.approx(delta, rel=1e-10)


@pytest.mark.parametrize("flip", [False, True])
@pytest.mark.parametrize("frame", [0, 1])
def test_collinear_end_to_end(flip, frame):
    """Collinear rods whose caps are 0.8 apart push like spheres, through the touching caps only."""
    k, gap, l0, l1, d0, d1 = 1.5, 0.8, 2.0, 3.0, 1.0, 1.4
    rotation = random_rotation(np.random.default_rng(20 + frame)) if frame else np.eye(3)

    def build():
        scene = RodScene(spring=k)
        scene.add([0, 0, 0], [1, 0, 0], l0, d0)
        scene.add([l0 / 2 + gap + l1 / 2, 0, 0], [-1, 0, 0] if flip else [1, 0, 0], l1, d1)
        return scene

    scene = transformed(build, rotation, np.array([0.5, 0.5, 0.5]) * frame)
    delta = 0.5 * (d0 + d1) - gap
    f = np.array([-k * delta, 0, 0])
    c, forces = check_pair(scene, 0.5 * k * delta**2, f, np.zeros(3), np.zeros(3), rotation)
    # All of rod 0's force sits on its second cap, all of rod 1's on the cap facing rod 0.
    near, far = (3, 2) if flip else (2, 3)
    np.testing.assert_allclose(forces[1], rotation @ f, atol=1e-12)
    np.testing.assert_allclose(forces[near], -(rotation @ f), atol=1e-12)
    np.testing.assert_allclose(forces[[0, far]], 0, atol=1e-12)
    assert c[S] == pytest.approx(l0 / 2) and c[T] == pytest.approx(l1 / 2 if flip else -l1 / 2)
    assert (c[END_I], c[END_J]) == (1, 1 if flip else -1)


@pytest.mark.parametrize("x0", [0.0, 0.8, -1.6])
def test_end_pressed_on_side(x0):
    """A T: the first cap of rod 1 presses on the side of rod 0 at s = x0."""
    k, gap, h0, l1, d0, d1 = 1.0, 0.95, 2.0, 3.0, 1.4, 1.0
    scene = RodScene(spring=k)
    scene.add([0, 0, 0], [1, 0, 0], 2 * h0, d0)
    scene.add([x0, 0, gap + l1 / 2], [0, 0, 1], l1, d1)
    delta = 0.5 * (d0 + d1) - gap
    f = np.array([0, 0, -k * delta])
    c, forces = check_pair(scene, 0.5 * k * delta**2, f, np.cross([x0, 0, 0], f), np.zeros(3))
    np.testing.assert_allclose(forces[0], f * (0.5 - 0.5 * x0 / h0), atol=1e-12)
    np.testing.assert_allclose(forces[2], -f, atol=1e-12)
    np.testing.assert_allclose(forces[3], 0, atol=1e-12)
    assert (c[END_I], c[END_J]) == (0, -1)
    assert c[S] == pytest.approx(x0, abs=1e-12) and c[T] == pytest.approx(-l1 / 2)


def sphere_system(centres, axes, lengths, diameters, k=1.0):
    system = openmm.System()
    force, positions = openmm_sc.add_rods(system, centres, axes, lengths, diameters)
    force.setSpringConstant(k)
    context = openmm.Context(
        system, openmm.VerletIntegrator(0.001), openmm.Platform.getPlatformByName("Reference")
    )
    context.setPositions(positions)
    context.computeVirtualSites()
    state = context.getState(getEnergy=True, getForces=True)
    return (state.getPotentialEnergy()._value, state.getForces(asNumpy=True)._value, system)


@pytest.mark.parametrize("distance", [0.3, 0.9, 1.15, 1.25])
def test_zero_length_rods_are_harmonic_spheres(distance):
    """Two zero-length rods (add_rods spheres: one real particle each) against (k/2)(d_ij - r)^2."""
    k, d0, d1 = 2.0, 1.0, 1.4
    direction = unit([0.3, -0.5, 0.8])
    energy, forces, system = sphere_system(
        [[0, 0, 0], distance * direction], [[1, 0, 0], [0, 0, 1]], 0.0, [d0, d1], k
    )
    delta = max(0.0, 0.5 * (d0 + d1) - distance)
    assert energy == pytest.approx(0.5 * k * delta**2, rel=1e-12, abs=1e-15)
    real = [p for p in range(system.getNumParticles()) if not system.isVirtualSite(p)]
    assert len(real) == 2
    np.testing.assert_allclose(forces[real[0]], -k * delta * direction, atol=1e-12)
    np.testing.assert_allclose(forces[real[1]], k * delta * direction, atol=1e-12)


@pytest.mark.parametrize("where", ["side", "end", "beyond_end"])
def test_sphere_against_rod(where):
    """A sphere near a rod sees the harmonic-sphere force from the nearest backbone point."""
    k, h = 1.0, 1.5
    point = {
        "side": np.array([0.4, 0.9, 0.2]),
        "end": np.array([h + 0.5, 0.6, 0.0]),
        "beyond_end": np.array([-h - 0.9, 0.1, -0.2]),
    }[where]
    energy, forces, system = sphere_system(
        [[0, 0, 0], point], [[1, 0, 0], [1, 0, 0]], [2 * h, 0.0], [1.0, 1.4], k
    )
    nearest = np.array([np.clip(point[0], -h, h), 0, 0])
    r = np.linalg.norm(point - nearest)
    delta = 1.2 - r
    assert delta > 0
    assert energy == pytest.approx(0.5 * k * delta**2, rel=1e-12)
    sphere = system.getNumParticles() - 2  # add_rods: the sphere's real particle, then its site
    assert not system.isVirtualSite(sphere)
    np.testing.assert_allclose(forces[sphere], k * delta * (point - nearest) / r, atol=1e-12)


# --- random rods: finite differences ---------------------------------------------------------


def random_scene(rng, box, n):
    scene = RodScene(box=box, spring=1.3)
    side = 4.5 if box is None else None
    for i in range(n):
        centre = rng.uniform(0, side, 3) if box is None else rng.uniform(0, 1, 3) @ box
        scene.add(centre, rng.normal(size=3), rng.uniform(0.5, 2.8), 1.0 if i % 2 == 0 else 1.4)
    return scene


@pytest.mark.parametrize("kind", list(BOXES))
def test_random_rods_match_finite_differences(kind, rng):
    box = BOXES[kind]
    n = 14 if box is None else 36
    scene = random_scene(rng, box, n)
    positions = scene.positions
    energy, forces = scene.evaluate()
    contacts = scene.contacts()
    assert len(contacts) >= 8, "the configuration should have a good number of contacts"
    assert energy > 0.1
    fd = finite_difference_forces(scene.energy, positions, step=1e-6)
    scale = np.abs(forces).max()
    np.testing.assert_allclose(forces, fd, atol=2e-8 * scale)
    net, torque = rod_force_torque(positions, forces, n)
    np.testing.assert_allclose(
        torque, finite_difference_torques(scene.energy, positions, n), atol=2e-8 * scale
    )
    # findContacts is the kernel's contact routine: same energy, same net force on every rod.
    assert contacts[:, ENERGY].sum() == pytest.approx(energy, rel=1e-12)
    per_rod = np.zeros((n, 3))
    np.add.at(per_rod, contacts[:, ROD_I].astype(int), contacts[:, FORCE])
    np.add.at(per_rod, contacts[:, ROD_J].astype(int), -contacts[:, FORCE])
    np.testing.assert_allclose(net, per_rod, atol=1e-12 * scale)


@pytest.mark.parametrize("kind", list(BOXES))
def test_total_force_zero_and_no_axial_torque(kind, rng):
    box = BOXES[kind]
    n = 40 if box is None else 60
    scene = random_scene(rng, box, n)
    positions = scene.positions
    _, forces = scene.evaluate()
    scale = np.abs(forces).max()
    assert scale > 0.1
    np.testing.assert_allclose(forces.sum(axis=0), 0, atol=1e-12 * scale * n)
    _, torque = rod_force_torque(positions, forces, n)
    axes = positions[1::2] - positions[0::2]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    np.testing.assert_allclose(np.einsum("ij,ij->i", torque, axes), 0, atol=1e-12 * scale * n)
    if box is None:
        # The energy is rotation invariant, so the total torque about the origin vanishes.
        np.testing.assert_allclose(
            np.cross(positions, forces).sum(axis=0), 0, atol=1e-11 * scale * n
        )


@pytest.mark.parametrize("kind", list(BOXES))
def test_contact_forces_are_normal_and_act_at_the_contact(kind, rng):
    """Outside the band each contact force lies along r and rod torques are sums of s u x f."""
    box = BOXES[kind]
    n = 40 if box is None else 60
    scene = random_scene(rng, box, n)
    positions = scene.positions
    _, forces = scene.evaluate()
    contacts = scene.contacts()
    caps = positions.reshape(n, 2, 3)
    axes = caps[:, 1] - caps[:, 0]
    if box is not None:
        inverse = np.linalg.inv(box)
        axes -= np.round(axes @ inverse) @ box
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    torque = np.zeros((n, 3))
    sides = 0
    for c in contacts:
        i, j = int(c[ROD_I]), int(c[ROD_J])
        ui, uj = axes[i], axes[j]
        assert abs(ui @ uj) < np.cos(0.01), "random rods should not be in the near-parallel band"
        r = c[SEPARATION] + c[S] * ui - c[T] * uj
        f = c[FORCE]
        d_ij = 0.5 * (scene.force.getRodParameters(i)[2] + scene.force.getRodParameters(j)[2])
        assert np.linalg.norm(r) == pytest.approx(d_ij - c[OVERLAP], rel=1e-12)
        np.testing.assert_allclose(
            f, 1.3 * c[OVERLAP] * r / np.linalg.norm(r), rtol=1e-10, atol=1e-13
        )
        if c[END_I] == 0 and c[END_J] == 0:
            sides += 1
            assert abs(f @ ui) < 1e-10 and abs(f @ uj) < 1e-10, (
                "side forces are normal to both backbones"
            )
        torque[i] += np.cross(c[S] * ui, f)
        torque[j] += np.cross(c[T] * uj, -f)
    assert sides >= 3
    _, measured = rod_force_torque(positions, forces, n)
    np.testing.assert_allclose(measured, torque, atol=1e-11)


def test_periodic_caps_in_any_image(rng):
    """A cap moved by a lattice vector (the rod straddling the boundary) changes nothing."""
    for box in (RECTANGULAR, TRICLINIC):
        scene = random_scene(rng, box, 40)
        energy, forces = scene.evaluate()
        moved = scene.positions
        images = rng.integers(-2, 3, size=(len(moved), 3))
        moved += images @ box
        energy2, forces2 = scene.evaluate(moved)
        assert energy2 == pytest.approx(energy, rel=1e-12)
        np.testing.assert_allclose(forces2, forces, atol=1e-10)


# --- contacts across the faces of periodic boxes ---------------------------------------------


def face_cases(box):
    """Every face (and a few edges and corners): lattice vector and unit face normal."""
    inverse = np.linalg.inv(box)  # columns: reciprocal vectors, normal to the faces
    cases = []
    for k in range(3):
        normal = unit(inverse[:, k])
        cases += [(box[k], normal), (-box[k], -normal)]
    for combination in ([1, 1, 0], [1, -1, 0], [0, 1, -1], [1, 1, 1], [-1, 1, -1]):
        vector = np.array(combination, float) @ box
        cases.append((vector, unit(vector)))
    return cases


@pytest.mark.parametrize("kind", ["rectangular", "triclinic"])
def test_contacts_across_every_face(kind):
    box = BOXES[kind]
    centre = 0.5 * box.sum(axis=0)
    gap = 0.85
    for vector, normal in face_cases(box):
        # Rod 0 near the face, rod 1's image a gap beyond it along the normal; rod 1 itself lies
        # on the opposite side of the box. The rods cross at right angles, both normal to `normal`.
        axis0 = unit(np.cross(normal, [0.3, 0.4, 0.5]))
        axis1 = np.cross(normal, axis0)
        p0 = centre + 0.5 * vector - 0.5 * gap * normal
        image = p0 + gap * normal
        periodic = RodScene(box=box)
        periodic.add(p0, axis0, 2.5, 1.0)
        periodic.add(image - vector, axis1, 2.5, 1.4)
        open_scene = RodScene()
        open_scene.add(p0, axis0, 2.5, 1.0)
        open_scene.add(image, axis1, 2.5, 1.4)
        energy, forces = periodic.evaluate()
        expected, expected_forces = open_scene.evaluate()
        assert expected == pytest.approx(0.5 * (1.2 - gap) ** 2, rel=1e-12)
        assert energy == pytest.approx(expected, rel=1e-12), f"across {vector}"
        np.testing.assert_allclose(forces, expected_forces, atol=1e-12)
        contacts = periodic.contacts()
        assert len(contacts) == 1
        np.testing.assert_allclose(contacts[0, SEPARATION], p0 - image, atol=1e-12)
        periodic.force.setUsesPeriodicBoundaryConditions(False)
        assert len(periodic.contacts()) == 0, "without periodicity the rods are far apart"


def test_periodic_box_of_many_rods_equals_explicit_images(rng):
    """All contacts in a periodic box equal those of an open system holding the 27 images."""
    box = TRICLINIC
    n = 30
    scene = random_scene(rng, box, n)
    energy, _ = scene.evaluate()
    images = RodScene(spring=1.3)
    for shift in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T @ box:
        for rod in range(n):
            end1, end2, diameter = scene.force.getRodParameters(rod)
            p, q = scene.caps[end1] + shift, scene.caps[end2] + shift
            images.add(0.5 * (p + q), q - p, np.linalg.norm(q - p), diameter)
    contacts = images.contacts()
    # Count each periodic contact once: pairs with rod i in the central image (shift index 13).
    central = (contacts[:, ROD_I] // n == 13) | (contacts[:, ROD_J] // n == 13)
    both = (contacts[:, ROD_I] // n == 13) & (contacts[:, ROD_J] // n == 13)
    total = contacts[central & ~both, ENERGY].sum() / 2 + contacts[both, ENERGY].sum()
    assert total == pytest.approx(energy, rel=1e-12)
    assert both.sum() < central.sum(), "some contacts should cross the box's faces"


def test_add_rods_forces_on_real_particles_are_the_gradient(rng):
    """With virtual-site caps, OpenMM's distributed forces are minus the gradient in the real
    particles' coordinates (the caps following them)."""
    n = 10
    system = openmm.System()
    lengths = rng.uniform(0.0, 3.0, n)
    lengths[0] = 0.0  # a sphere: one real particle with a site on it
    force, positions = openmm_sc.add_rods(
        system, rng.uniform(0, 4.0, (n, 3)), rng.normal(size=(n, 3)), lengths, 1.2
    )
    context = openmm.Context(
        system, openmm.VerletIntegrator(0.001), openmm.Platform.getPlatformByName("Reference")
    )
    real = np.array([p for p in range(system.getNumParticles()) if not system.isVirtualSite(p)])

    def evaluate(x, forces=False):
        full = positions.copy()
        full[real] = x
        context.setPositions(vec3_list(full))
        context.computeVirtualSites()
        state = context.getState(getEnergy=True, getForces=forces)
        energy = state.getPotentialEnergy()._value
        return (energy, state.getForces(asNumpy=True)._value[real]) if forces else energy

    energy, forces = evaluate(positions[real], forces=True)
    assert energy > 0.1
    fd = finite_difference_forces(evaluate, positions[real], step=1e-6)
    np.testing.assert_allclose(forces, fd, atol=2e-8 * np.abs(forces).max())


# --- the cell list against all pairs ---------------------------------------------------------

SKEWED = np.array([[30.0, 0, 0], [14.0, 28.0, 0], [-13.0, 12.0, 26.0]])


@pytest.mark.parametrize("kind", ["open", "rectangular", "skewed"])
def test_cell_list_finds_every_contact(kind, rng):
    """Many cells: findContacts equals an all-pairs search (each pair evaluated on its own)."""
    box = {"open": None, "rectangular": np.diag([30.0, 32.0, 34.0]), "skewed": SKEWED}[kind]
    n = 700
    scene = RodScene(box=box)
    for i in range(n):
        centre = rng.uniform(-15, 15, 3) if box is None else rng.uniform(0, 1, 3) @ box
        length = rng.choice([0.0, rng.uniform(0.2, 1.5), 3.0], p=[0.1, 0.8, 0.1])
        scene.add(centre, rng.normal(size=3), length, 1.0 if i % 2 else 1.4)
    caps = scene.positions.reshape(n, 2, 3)
    centres = caps.mean(axis=1)
    half = 0.5 * np.linalg.norm(caps[:, 1] - caps[:, 0], axis=1)
    diameters = np.array([scene.force.getRodParameters(i)[2] for i in range(n)])
    separation = centres[:, None, :] - centres[None, :, :]
    if box is not None:
        for k in (2, 1, 0):  # minimum image in a reduced box, as OpenMM does it
            separation -= np.round(separation[..., k] / box[k, k])[..., None] * box[k]
    reach = half[:, None] + half[None, :] + 0.5 * (diameters[:, None] + diameters[None, :])
    candidates = np.argwhere(np.triu(np.linalg.norm(separation, axis=2) < reach, 1))
    expected = {}
    for i, j in candidates:
        pair = RodScene(box=box)
        pair.caps = list(caps[i]) + list(caps[j])
        pair.system.addParticle(1.0)
        pair.system.addParticle(1.0)
        pair.system.addParticle(1.0)
        pair.system.addParticle(1.0)
        pair.force.addRod(0, 1, diameters[i])
        pair.force.addRod(2, 3, diameters[j])
        rows = pair.contacts()
        if len(rows):
            expected[(i, j)] = rows[0, ENERGY]
    contacts = scene.contacts()
    found = {(int(c[ROD_I]), int(c[ROD_J])): c[ENERGY] for c in contacts}
    assert len(found) == len(contacts), "each pair once"
    assert len(expected) >= 50
    assert set(found) == set(expected)
    for key, energy in expected.items():
        assert found[key] == pytest.approx(energy, rel=1e-12)
    energy, _ = scene.evaluate()
    assert energy == pytest.approx(sum(expected.values()), rel=1e-12)
