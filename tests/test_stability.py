"""The rigid-body Hessian (openmm_sc.stability): analytic pairs, and stable packings above and below z_c."""

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

import openmm_sc  # noqa: F401  (loads the plugin)
from openmm_sc.analysis import analyze_packing
from openmm_sc.cli import main
from openmm_sc.packing import Packing
from openmm_sc.stability import normal_frames, rigid_body_hessian, stability_analysis
from openmm_sc.store import read_packing

DATA = Path(__file__).parent / "data"
HYPOSTATIC = DATA / "alpha3_p5e-4_n300_decompressed.h5"  # made by tests/data/make_hypostatic_packing.py
COMPRESSED = DATA / "alpha3_p1e-2_n200_seed1.h5"


def _pair(centers, axes, lengths, diameter=1.0):
    return Packing(np.array(centers, dtype=float), np.array(axes, dtype=float), np.array(lengths, dtype=float),
                   np.full(len(lengths), diameter), np.eye(3) * 20.0, alpha=float(max(lengths)))


def test_normal_frames_are_orthonormal_and_normal_to_the_axes():
    axes = np.random.default_rng(3).normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    e1, e2 = normal_frames(axes)
    for a, b in ((e1, e2), (e1, axes), (e2, axes)):
        assert np.allclose(np.einsum("ka,ka->k", a, b), 0, atol=1e-14)
    assert np.allclose(np.linalg.norm(e1, axis=1), 1) and np.allclose(np.linalg.norm(e2, axis=1), 1)


def test_crossing_rods_side_contact():
    # Rods along x and y, 0.8 apart in z: E = (k/2)(d - r cos(theta))^2 for a tilt theta of rod 1 about y.
    r, delta = 0.8, 0.2
    hessian, _ = rigid_body_hessian(_pair([[10, 10, 10], [10, 10, 10 + r]], [[1, 0, 0], [0, 1, 0]], [5.0, 5.0]))
    assert np.abs(hessian - hessian.T).max() < 1e-7
    z1, z2 = 2, 5 + 2
    assert hessian[z1, z1] == pytest.approx(1.0, rel=1e-7)       # k along the normal
    assert hessian[z1, z2] == pytest.approx(-1.0, rel=1e-7)
    assert abs(hessian[0, 0]) < 1e-9 and abs(hessian[5 + 1, 5 + 1]) < 1e-9  # axial slides are free
    # Rod 1 (u = x): e1 = z (spin in the xy plane: the distance stays r), e2 = -y (tilt): pre-stress k delta r.
    assert abs(hessian[3, 3]) < 1e-9
    assert hessian[4, 4] == pytest.approx(delta * r, rel=1e-6)


def test_compressed_spheres_are_unstable_to_sideways_moves():
    # Two spheres of diameter 1 at r = 0.8: relative-coordinate eigenvalues k and -k delta / r (twice), doubled.
    r, delta = 0.8, 0.2
    pair = _pair([[10, 10, 10], [10 + r, 10, 10]], [[0, 0, 1], [0, 0, 1]], [0.0, 0.0])
    result = stability_analysis(pair)
    assert result.n_degrees_of_freedom == 6
    expected = np.sort([2.0, -2 * delta / r, -2 * delta / r, 0, 0, 0])
    assert np.allclose(result.eigenvalues, expected, atol=1e-7)
    assert result.n_negative_modes == 2 and result.n_zero_modes == 3 and not result.stable


def test_packing_above_z_c_is_stable_without_prestress_modes():
    packing = read_packing(COMPRESSED)
    observables = analyze_packing(packing)
    result = stability_analysis(packing)
    assert observables.dz > 0
    assert result.stable and result.n_negative_modes == 0
    assert result.n_zero_modes == result.n_expected_zero_modes  # 3 translations + free axial slides
    assert result.n_prestress_modes == 0
    assert result.asymmetry < 1e-5


def test_hypostatic_packing_is_stable_and_held_by_prestress():
    """z < z_c, yet no negative and no unexpected zero mode: the missing constraints are held by pre-stress."""
    packing = read_packing(HYPOSTATIC)
    observables = analyze_packing(packing)
    result = stability_analysis(packing)
    assert observables.dz < -0.1 and observables.n_rattlers == 0
    assert result.stable
    assert result.n_zero_modes == result.n_expected_zero_modes
    assert result.n_prestress_modes >= 10
    # Those modes are soft, of the order of the contact forces (~p), far below the stiffness k_n = 1.
    soft = result.eigenvalues[result.n_zero_modes:result.n_zero_modes + result.n_prestress_modes]
    assert soft.min() > 10 * result.zero_tolerance
    assert soft.max() < 20 * observables.p
    assert np.median(result.eigenvalues) > 100 * observables.p


def test_bad_arguments_are_refused():
    pair = _pair([[10, 10, 10], [10, 10, 10.8]], [[1, 0, 0], [0, 1, 0]], [5.0, 5.0])
    with pytest.raises(ValueError, match="zero_tolerance"):
        stability_analysis(pair, zero_tolerance=0.0)
    with pytest.raises(ValueError, match="step"):
        rigid_body_hessian(pair, step=-1e-7)


def test_cli_analyze_with_stability(tmp_path, capsys):
    path = tmp_path / "hypostatic.h5"
    shutil.copy(HYPOSTATIC, path)
    assert main(["analyze", str(path), "--stability"]) == 0
    out = capsys.readouterr().out
    assert "stability: stable" in out and "held by pre-stress" in out
    with h5py.File(path, "r") as h5:
        (name,) = list(h5["packings"])
        group = h5[f"packings/{name}/analysis/stability"]
        assert group["eigenvalues"].shape == (1500,)
        assert bool(group.attrs["stable"]) and group.attrs["n_prestress_modes"] >= 10
        assert h5[f"packings/{name}/analysis"].attrs["dz"] < 0
