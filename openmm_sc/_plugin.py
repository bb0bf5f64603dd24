"""Load the compiled openmm-sc plugin libraries into OpenMM.

``import openmm_sc`` imports :mod:`openmm`, which registers OpenMM's own
platforms, and then loads this package's platform libraries from
``openmm_sc/lib`` with :meth:`openmm.Platform.loadPluginLibrary`, which calls
their ``registerKernelFactories``. A platform library whose OpenMM platform is
absent (OpenCL without a driver, CUDA without ``openmm-cuda-13``) is skipped
and reported by :func:`plugin_load_failures`.
"""

from pathlib import Path

import openmm

LIBRARY_DIR = Path(__file__).resolve().parent / "lib"
PLATFORM_LIBRARIES = {
    "Reference": "libOpenMMSpherocylinderReference.so",
    "CPU": "libOpenMMSpherocylinderCPU.so",
    "OpenCL": "libOpenMMSpherocylinderOpenCL.so",
    "CUDA": "libOpenMMSpherocylinderCUDA.so",
}
_failures: dict[str, str] = {}


def _platform_names():
    return {openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())}


def load_plugins():
    """Load every built platform library of openmm-sc whose OpenMM platform exists."""
    available = _platform_names()
    for platform, name in PLATFORM_LIBRARIES.items():
        path = LIBRARY_DIR / name
        if not path.exists():
            _failures[platform] = f"{path} was not built"
            continue
        if platform not in available:
            _failures[platform] = f"OpenMM has no {platform} platform here"
            continue
        try:
            openmm.Platform.loadPluginLibrary(str(path))
        except Exception as error:  # noqa: BLE001 - a broken GPU driver must not break import
            _failures[platform] = str(error)


def plugin_load_failures():
    """Return ``{platform: reason}`` for the platform libraries that were not loaded."""
    return dict(_failures)


load_plugins()
