"""The HDF5 store of packings and their analyses.

Layout of one file (all floating-point data float64)::

    /packings/<name>                 group, one per packing
        centers      (N, 3)  rod centres (nm)
        axes         (N, 3)  unit axes
        quaternions  (N, 4)  (w, x, y, z), rotating +z onto the axis
        lengths      (N,)    backbone lengths l (nm)
        diameters    (N,)    diameters d (nm)
        box          (3, 3)  rows are OpenMM's box vectors a, b, c (nm)
        attributes: n, alpha, phi, seed, converged, stop_reason, steps, energy,
                    max_force, max_torque, wall_time, platform, precision,
                    method, version, and whatever else the producer recorded
                    (pressure, target_pressure, phi_start, pressure_rounds ...)
        analysis/ , moduli/bulk , moduli/shear   written by the analysis commands

Writing is crash-safe: every write goes to a temporary copy of the file in
the same directory, which then atomically replaces the original
(``os.replace``). A run killed mid-write leaves the old file untouched and,
at worst, a stray ``*.partial`` file.
"""

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from openmm_sc.packing import Packing

PACKING_DATASETS = ("centers", "axes", "quaternions", "lengths", "diameters", "box")


def software_version():
    """The openmm-sc version string stored in every file."""
    from openmm_sc import __version__

    return __version__


@contextmanager
def atomic_update(path):
    """Open a temporary copy of ``path`` for writing; replace ``path`` with it on success.

    Parameters
    ----------
    path : str or Path
        The HDF5 file (created if missing).

    Yields
    ------
    h5py.File
        The temporary copy, open for writing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".partial")
    os.close(handle)
    try:
        if path.exists():
            shutil.copyfile(path, temporary)
        else:
            os.remove(temporary)
        with h5py.File(temporary, "a") as h5:
            yield h5
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def _attribute(value):
    if value is None:
        return "none"
    if isinstance(value, bool | np.bool_):
        return bool(value)
    return value


def write_packing(path, name, packing):
    """Write a packing to ``/packings/<name>``, replacing any earlier one of that name.

    Parameters
    ----------
    path : str or Path
        The HDF5 file.
    name : str
        The packing's name.
    packing : Packing
        Its rods, box and metadata (written as attributes).
    """
    arrays = {"centers": packing.centers, "axes": packing.axes, "quaternions": packing.quaternions,
              "lengths": packing.lengths, "diameters": packing.diameters, "box": packing.box}
    attributes = {**packing.metadata, "n": packing.n, "alpha": packing.alpha, "phi": packing.phi,
                  "seed": -1 if packing.seed is None else int(packing.seed), "version": software_version()}
    with atomic_update(path) as h5:
        group_path = f"packings/{name}"
        if group_path in h5:
            del h5[group_path]
        group = h5.create_group(group_path)
        for key, value in arrays.items():
            group.create_dataset(key, data=np.asarray(value, dtype=np.float64))
        for key, value in attributes.items():
            group.attrs[key] = _attribute(value)


def write_results(path, group_path, datasets=None, attributes=None):
    """Write datasets and attributes to a group, replacing the group if it exists.

    Parameters
    ----------
    path : str or Path
        The HDF5 file.
    group_path : str
        e.g. ``"packings/<name>/analysis"``.
    datasets : dict of array_like, optional
        Written as float64 unless integer or boolean.
    attributes : dict, optional
        Scalars and strings.
    """
    with atomic_update(path) as h5:
        if group_path in h5:
            del h5[group_path]
        group = h5.create_group(group_path)
        for key, value in (datasets or {}).items():
            value = np.asarray(value)
            group.create_dataset(key, data=value if value.dtype.kind in "iub" else value.astype(np.float64))
        for key, value in (attributes or {}).items():
            group.attrs[key] = _attribute(value)
        group.attrs["version"] = software_version()


def packing_names(path):
    """Names of the packings in a file, sorted."""
    with h5py.File(path, "r") as h5:
        return sorted(h5["packings"].keys()) if "packings" in h5 else []


def plain_value(value):
    """An HDF5 attribute as a plain Python value (bytes decoded, numpy scalars unwrapped)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_packing(path, name=None):
    """Read one packing back.

    Parameters
    ----------
    path : str or Path
        The HDF5 file.
    name : str, optional
        The packing; the only one in the file by default.

    Returns
    -------
    Packing

    Raises
    ------
    KeyError
        If the name is missing or ambiguous.
    """
    names = packing_names(path)
    if name is None:
        if len(names) != 1:
            raise KeyError(f"read_packing: {path} holds {len(names)} packings {names}; name one")
        name = names[0]
    with h5py.File(path, "r") as h5:
        if f"packings/{name}" not in h5:
            raise KeyError(f"read_packing: {path} has no packing {name!r} (it has {names})")
        group = h5[f"packings/{name}"]
        data = {key: group[key][()] for key in PACKING_DATASETS}
        metadata = {key: plain_value(value) for key, value in group.attrs.items()}
    seed = metadata.pop("seed", -1)
    alpha = float(metadata.pop("alpha"))
    return Packing(data["centers"], data["axes"], data["lengths"], data["diameters"], data["box"], alpha,
                   None if seed == -1 else int(seed), metadata)
