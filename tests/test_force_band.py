"""Near-parallel rods (the interpolation band), rods crossing at one point, very long rods."""

import numpy as np
import pytest
from helpers import (
    ENERGY,
    OVERLAP,
    S_STAR,
    T_STAR,
    RodScene,
    S,
    T,
    finite_difference_forces,
    finite_difference_torques,
    random_rotation,
    rod_force_torque,
    rotation_about,
)

THRESHOLD = 0.1  # a wide band, well resolved by finite differences


def tilted_pair(
    theta, threshold=THRESHOLD, rotation=None, length=4.0, offset=1.0, gap=0.8, box=None
):
    """Rod 0 along x; rod 1 above it, shifted by `offset` along x, tilted by theta in the x-z plane.

    For theta > 0 the closest point is near rod 1's first cap, for theta < 0 at rod 0's
    second cap: without the band the contact location jumps by a rod length at theta = 0.
    """
    rotation = np.eye(3) if rotation is None else rotation
    scene = RodScene(threshold=threshold, box=box)
    origin = np.array([0.3, 0.2, 0.1]) if box is None else 0.5 * np.asarray(box).sum(axis=0)
    scene.add(origin, rotation @ [1, 0, 0], length, 1.0)
    scene.add(
        origin + rotation @ [offset, 0, gap],
        rotation @ [np.cos(theta), 0, np.sin(theta)],
        0.8 * length,
        1.4,
    )
    return scene


def observe(scene):
    """Contact location, energy and forces of a one-contact scene."""
    energy, forces = scene.evaluate()
    contacts = scene.contacts()
    assert len(contacts) == 1
    c = contacts[0]
    return np.concatenate([[c[S], c[T], energy], forces.ravel()]), c


def test_contact_point_energy_and_force_are_continuous_through_the_band():
    """Scan theta over [-2, 2] theta_thres: no jumps, including at 0 and at +-theta_thres."""
    thetas = np.linspace(-2 * THRESHOLD, 2 * THRESHOLD, 801)
    values = np.array([observe(tilted_pair(theta))[0] for theta in thetas])
    step = thetas[1] - thetas[0]
    slopes = np.abs(np.diff(values, axis=0)).max(axis=0) / step
    # s and t move by about a rod length over the band's width: slopes of order 4/0.1 = 40.
    assert slopes[:2].max() < 100
    assert slopes[2:].max() < 100
    # Without the band the same scan jumps by a rod length at theta = 0.
    bare = np.array([observe(tilted_pair(theta, threshold=0.0))[0] for theta in thetas[395:406]])
    assert np.ptp(bare[:, 0]) > 2.5 and np.abs(np.diff(bare[:, 0])).max() > 1.0


@pytest.mark.parametrize("theta", [0.0, THRESHOLD, -THRESHOLD])
def test_no_jump_at_special_angles(theta):
    epsilon = 1e-7
    below, _ = observe(tilted_pair(theta - epsilon))
    above, _ = observe(tilted_pair(theta + epsilon))
    np.testing.assert_allclose(below, above, atol=1e-5)


def test_band_edge_and_outside():
    """At and beyond theta_thres the contact is the true closest point; inside it is not."""
    for theta in (THRESHOLD * 1.0001, 1.5 * THRESHOLD, -1.2 * THRESHOLD):
        _, c = observe(tilted_pair(theta))
        assert c[S] == c[S_STAR] and c[T] == c[T_STAR]
    _, c = observe(tilted_pair(0.5 * THRESHOLD))
    assert abs(c[S] - c[S_STAR]) > 0.1
    # Exactly parallel: the centre of the overlap of the backbones, [-0.6, 2] on rod 0 here.
    _, c = observe(tilted_pair(0.0))
    assert c[S] == pytest.approx(0.7) and c[T] == pytest.approx(-0.3)
    assert c[OVERLAP] == pytest.approx(1.2 - 0.8)


def band_cases():
    cases = []
    for fraction in (0.1, 0.5, 0.9, 1e-3, -0.3, -0.9999):
        cases.append((fraction, 0))
    cases += [(0.5, 1), (0.1, 2), (-0.7, 3)]
    return cases


@pytest.mark.parametrize("fraction, frame", band_cases())
def test_finite_differences_inside_the_band(fraction, frame):
    """The force in the band is the exact gradient of the band's energy, torques included."""
    rng = np.random.default_rng(100 + frame)
    rotation = random_rotation(rng) if frame else np.eye(3)
    offset = rng.uniform(-1.5, 1.5) if frame else 1.0
    box = np.diag([12.0, 12.5, 13.0]) if frame == 3 else None
    scene = tilted_pair(fraction * THRESHOLD, rotation=rotation, offset=offset, box=box)
    if box is not None:
        scene.caps[2] = scene.caps[2] - box[0]  # rod 1 straddles the face: its caps in two images
    positions = scene.positions
    energy, forces = scene.evaluate()
    assert energy > 0.01
    fd = finite_difference_forces(scene.energy, positions, step=1e-6)
    np.testing.assert_allclose(forces, fd, atol=2e-8)
    _, torque = rod_force_torque(positions, forces, 2)
    if box is None:
        np.testing.assert_allclose(
            torque, finite_difference_torques(scene.energy, positions, 2), atol=2e-8
        )
    np.testing.assert_allclose(forces.sum(axis=0), 0, atol=1e-12)


def test_band_force_differs_from_the_naive_contact_force():
    """In the band the gradient includes the moving contact location (so the test above bites)."""
    scene = tilted_pair(0.5 * THRESHOLD)
    _, forces = scene.evaluate()
    c = scene.contacts()[0]
    positions = scene.positions
    u0 = positions[1] - positions[0]
    u0 /= np.linalg.norm(u0)
    u1 = positions[3] - positions[2]
    u1 /= np.linalg.norm(u1)
    r = positions[:2].mean(axis=0) - positions[2:].mean(axis=0) + c[S] * u0 - c[T] * u1
    naive = c[OVERLAP] * r / np.linalg.norm(r)
    weight = 0.5 + 0.5 * c[S] / 2.0
    naive_caps = np.array([naive * (1 - weight), naive * weight])
    assert np.abs(forces[:2] - naive_caps).max() > 1e-4


@pytest.mark.parametrize(
    "arrangement", ["perpendicular", "tilted", "parallel_collinear", "identical"]
)
def test_crossing_at_one_point_gives_a_finite_force(arrangement):
    """Backbones that meet (r = 0): energy (k/2) d_ij^2 and a finite force of size k d_ij."""
    scene = RodScene(spring=2.0)
    axis1 = {
        "perpendicular": [0, 1, 0],
        "tilted": [np.cos(0.005), np.sin(0.005), 0],  # inside the default band (0.01 rad)
        "parallel_collinear": [1, 0, 0],
        "identical": [1, 0, 0],
    }[arrangement]
    scene.add([0, 0, 0], [1, 0, 0], 2.0, 1.0)
    scene.add([0.5, 0, 0] if arrangement == "parallel_collinear" else [0, 0, 0], axis1, 2.0, 1.4)
    energy, forces = scene.evaluate()
    assert np.all(np.isfinite(forces))
    assert energy == pytest.approx(0.5 * 2.0 * 1.2**2, rel=1e-12)
    net, torque = rod_force_torque(scene.positions, forces, 2)
    assert np.linalg.norm(net[0]) == pytest.approx(2.0 * 1.2, rel=1e-9)
    np.testing.assert_allclose(net[0], -net[1], atol=1e-12)
    assert np.all(np.isfinite(torque))


def test_very_long_rods_crossed():
    """alpha = 1000: perpendicular rods touching 300 from rod 0's centre; torque = 300 k delta."""
    length = 1000.0
    scene = RodScene()
    scene.add([0, 0, 0], [1, 0, 0], length, 1.0)
    scene.add([300.0, -200.0, 0.9], [0, 1, 0], length, 1.0)
    energy, forces = scene.evaluate()
    delta = 0.1
    assert energy == pytest.approx(0.5 * delta**2, rel=1e-9)
    net, torque = rod_force_torque(scene.positions, forces, 2)
    np.testing.assert_allclose(net[0], [0, 0, -delta], atol=1e-10)
    np.testing.assert_allclose(torque[0], [0, 300 * delta, 0], atol=1e-8)
    np.testing.assert_allclose(torque[1], [200 * delta, 0, 0], atol=1e-8)


@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.95, 1.5])
def test_very_long_near_parallel_rods(fraction):
    """alpha = 1000 rods at small angles, in and out of the band: exact gradient, no jump."""
    threshold = 0.01
    length = 1000.0
    theta = fraction * threshold

    def build(angle):
        scene = RodScene(threshold=threshold)
        scene.add([0, 0, 0], [1, 0, 0], length, 1.0)
        # Rod 1 offset by 400 along rod 0 and tilted up: its first cap is 0.5 above rod 0 (at
        # x = -100), the centre of the backbones' overlap 0.5 + 300 sin(angle) above it.
        centre = [400.0, 0, 0.5 + 500 * np.sin(angle)]
        scene.add(centre, [np.cos(angle), 0, np.sin(angle)], length, 1.0)
        return scene

    scene = build(theta)
    energy, forces = scene.evaluate()
    assert energy > 1e-4
    positions = scene.positions
    fd = finite_difference_forces(scene.energy, positions, step=1e-4)  # round-off at 500 nm
    np.testing.assert_allclose(forces, fd, atol=1e-7 * np.abs(forces).max())
    # Continuity at the band's edge, for long rods too.
    below, _ = observe(build(threshold * (1 - 1e-8)))
    above, _ = observe(build(threshold * (1 + 1e-8)))
    np.testing.assert_allclose(below, above, atol=1e-5)


def test_bundle_of_long_near_parallel_rods(rng):
    """Twelve alpha = 1000 rods in a loose nematic bundle: many in-band contacts, exact gradient."""
    threshold = 0.01
    scene = RodScene(threshold=threshold)
    n = 12
    for _ in range(n):
        tilt = rotation_about(rng.normal(size=3), rng.uniform(0, 0.004))
        scene.add(
            [*rng.uniform(-1.2, 1.2, 2), rng.uniform(-100, 100)], tilt @ [0, 0, 1], 1000.0, 1.0
        )
    energy, forces = scene.evaluate()
    contacts = scene.contacts()
    in_band = np.abs(contacts[:, S] - contacts[:, S_STAR]) > 1e-9
    assert in_band.sum() >= 5
    assert contacts[:, ENERGY].sum() == pytest.approx(energy, rel=1e-12)
    fd = finite_difference_forces(scene.energy, scene.positions, step=1e-5)
    np.testing.assert_allclose(forces, fd, atol=1e-7 * np.abs(forces).max())
    np.testing.assert_allclose(forces.sum(axis=0), 0, atol=1e-10)


@pytest.mark.parametrize("threshold", [0.0, 0.01])
def test_exactly_parallel_rods_are_finite_with_and_without_band(threshold, rng):
    """Regression: with threshold 0, parallel axes whose cos rounds above 1 gave NaN (0/0 band)."""
    found_rounding = False
    for _ in range(40):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        normal = np.cross(axis, rng.normal(size=3))
        normal /= np.linalg.norm(normal)
        gap = rng.choice([0.0, 0.6])
        scene = RodScene(threshold=threshold)
        scene.add([0, 0, 0], axis, 1.0, 1.0)
        scene.add(gap * normal + rng.uniform(-0.5, 0.5) * axis, axis, 1.0, 1.4)
        p = scene.positions
        u0 = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
        u1 = (p[3] - p[2]) / np.linalg.norm(p[3] - p[2])
        found_rounding |= 1 - (u0 @ u1) ** 2 < 0
        energy, forces = scene.evaluate()
        assert np.all(np.isfinite(forces)) and np.isfinite(energy)
        assert energy == pytest.approx(0.5 * (1.2 - gap) ** 2, rel=1e-9)
        assert np.all(np.isfinite(scene.contacts()))
    assert found_rounding, "some axes should round to cos > 1"
