"""Export: mdtraj topology and minimisation trajectories (HDF5, DCD), GSD frames with spherocylinder shapes."""

import numpy as np
import openmm
import pytest

from openmm_sc.export import (
    gsd_frame,
    hoomd_box,
    hoomd_positions,
    mdtraj_topology,
    minimization_trajectory,
    openmm_topology,
    write_gsd,
)
from openmm_sc.packing import Packing, RodSimulation, random_rods

md = pytest.importorskip("mdtraj")


@pytest.fixture(scope="module")
def start():
    # 60 rods, alpha 2, phi 0.35: overlapping at the start, relaxed in a few hundred FIRE steps.
    return random_rods(60, 2.0, 0.35, 1, allow_small_box=True)


def test_topology_has_one_residue_per_rod_bonded_along_the_backbone(start):
    sim = RodSimulation(start)
    top = mdtraj_topology(sim.system)
    assert top.n_residues == start.n
    assert top.n_atoms == sim.system.getNumParticles() == 4 * start.n
    assert {r.name for r in top.residues} == {"SCS", "SCL"}
    residue = top.residue(0)
    assert [a.name for a in residue.atoms] == ["A", "B", "C1", "C2"]
    assert top.n_bonds == 3 * start.n
    bonded = {tuple(sorted((b[0].name, b[1].name))) for b in top.bonds if b[0].residue.index == 0}
    assert bonded == {("A", "C1"), ("A", "B"), ("B", "C2")}
    omm = openmm_topology(sim.system)
    box = omm.getPeriodicBoxVectors().value_in_unit(openmm.unit.nanometer)
    assert np.allclose([[v.x, v.y, v.z] for v in box], start.box)


def test_minimisation_trajectory_loads_in_mdtraj(start, tmp_path):
    h5, dcd = tmp_path / "min.h5", tmp_path / "min.dcd"
    result = minimization_trajectory(start, hdf5=h5, dcd=dcd, interval=50, max_steps=20_000)
    assert result.converged and result.frames >= 2
    traj = md.load(str(h5))
    assert traj.n_frames == result.frames
    assert traj.topology.n_residues == start.n
    assert np.allclose(traj.unitcell_vectors[0], start.box, atol=1e-5)
    assert np.allclose(traj.unitcell_vectors[-1], start.box, atol=1e-5)
    sim = RodSimulation(start)
    dcd_traj = md.load_dcd(str(dcd), top=mdtraj_topology(sim.system))
    assert dcd_traj.n_frames == traj.n_frames and dcd_traj.topology.n_residues == start.n
    assert np.allclose(dcd_traj.xyz, traj.xyz, atol=1e-5)
    assert np.allclose(dcd_traj.unitcell_lengths, traj.unitcell_lengths, atol=1e-4)
    # Rods stay whole: each frame's cap-to-cap distance is the rod length.
    xyz = traj.xyz[-1].reshape(start.n, 4, 3)
    assert np.allclose(np.linalg.norm(xyz[:, 3] - xyz[:, 2], axis=1), start.lengths, atol=1e-4)
    # The first frame is the start, the last the relaxed packing.
    first = traj.xyz[0].reshape(start.n, 4, 3)
    centres = 0.5 * (first[:, 2] + first[:, 3])
    shift = (centres - start.centers) @ np.linalg.inv(start.box)
    assert np.allclose(shift, np.round(shift), atol=1e-5)
    assert traj.xyz.shape[0] > 1 and not np.allclose(traj.xyz[0], traj.xyz[-1])


def test_minimisation_trajectory_needs_a_file(start):
    with pytest.raises(ValueError, match="hdf5 or dcd"):
        minimization_trajectory(start)


def test_gsd_frame_round_trip(start, tmp_path):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    sheared = Packing(start.centers, start.axes, start.lengths, start.diameters, start.box.copy(), start.alpha, 1)
    sheared.box[1, 0] = 0.3 * sheared.box[1, 1]  # a triclinic box, as under Lees-Edwards shear
    path = tmp_path / "rods.gsd"
    assert write_gsd(path, [start, sheared]) == 2
    with gsd_hoomd.open(str(path), "r") as trajectory:
        assert len(trajectory) == 2
        for frame, packing in zip(trajectory, (start, sheared), strict=True):
            assert frame.particles.N == packing.n
            assert np.allclose(frame.configuration.box, hoomd_box(packing.box))
            assert np.allclose(frame.particles.position, hoomd_positions(packing.centers, packing.box), atol=1e-5)
            assert np.allclose(frame.particles.orientation, packing.quaternions, atol=1e-6)
            assert np.allclose(frame.particles.diameter, packing.diameters)
            shapes = frame.particles.type_shapes
            assert frame.particles.types == ["S", "L"]
            for shape, d in zip(shapes, (1.0, 1.4), strict=True):
                assert shape["type"] == "ConvexPolyhedron"
                assert shape["rounding_radius"] == pytest.approx(d / 2)
                assert np.allclose(shape["vertices"], [[0, 0, -packing.alpha * d / 2], [0, 0, packing.alpha * d / 2]])
            # Positions are the centres, wrapped into HOOMD's origin-centred box.
            h = np.array([[frame.configuration.box[0], 0, 0],
                          [frame.configuration.box[3] * frame.configuration.box[1], frame.configuration.box[1], 0],
                          [frame.configuration.box[4] * frame.configuration.box[2],
                           frame.configuration.box[5] * frame.configuration.box[2], frame.configuration.box[2]]])
            assert np.allclose(h, packing.box)
            fractional = frame.particles.position @ np.linalg.inv(h)
            assert np.all(fractional >= -0.5 - 1e-6) and np.all(fractional < 0.5 + 1e-6)
            image = (frame.particles.position + 0.5 * h.sum(axis=0) - packing.centers) @ np.linalg.inv(h)
            assert np.allclose(image, np.round(image), atol=1e-5)
            # The body z axis, rotated by the quaternion, is the rod axis.
            w, x, y, z = np.asarray(frame.particles.orientation, dtype=float).T
            body_z = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
            assert np.allclose(body_z, packing.axes, atol=1e-5)


def test_gsd_sphere_type_for_zero_length_rods():
    spheres = random_rods(40, 0.0, 0.3, 2, allow_small_box=True)
    frame = gsd_frame(spheres)
    assert [shape["type"] for shape in frame.particles.type_shapes] == ["Sphere", "Sphere"]
