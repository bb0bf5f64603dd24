"""openmm-sc: soft frictionless spherocylinders in OpenMM.

Importing this package loads the plugin into OpenMM, so that
:class:`SpherocylinderForce` works on the Reference and CPU platforms (and on
OpenCL and CUDA where those are built and available).
"""

from openmm_sc import _plugin  # noqa: F401  (loads the platform libraries)
from openmm_sc._plugin import plugin_load_failures
from openmm_sc.rods import (
    RodFrames,
    add_rods,
    axes_to_quaternions,
    find_spherocylinder_force,
    rod_frames,
    spherocylinder_inertia,
    spherocylinder_volume,
)
from openmm_sc.swig_plugin import SpherocylinderForce

__version__ = "0.1.0"

__all__ = [
    "RodFrames",
    "SpherocylinderForce",
    "add_rods",
    "axes_to_quaternions",
    "find_spherocylinder_force",
    "plugin_load_failures",
    "rod_frames",
    "spherocylinder_inertia",
    "spherocylinder_volume",
]
