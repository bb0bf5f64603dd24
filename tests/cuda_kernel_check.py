"""Compile the common spherocylinder kernel source for CUDA (sm_90) without a GPU.

OpenMM's CUDA platform compiles a kernel as: its compilation defines
(precision, ``make_real*``, math macros), the ``real``/``mixed`` typedefs, its
``common.cu``, the kernel's own defines, then ``vectorOps.cu`` and the source
(CudaContext::createModule and compileProgram). The two ``.cu`` files are
taken from the installed ``libOpenMMCUDA.so`` (they are stored there as
strings), the rest is rebuilt here, for every precision and for scenes that
switch each specialisation on and off. Each variant is compiled with
``nvcc -arch=sm_90 --ptx``.

This proves that the source is valid CUDA with the defines OpenMM passes; it
does not run it (a GPU run does: tests/test_platforms.py on a CUDA machine).

Usage: ``python tests/cuda_kernel_check.py [--nvcc PATH]``; exit status 0 on
success, 77 (skipped) when nvcc or libOpenMMCUDA.so is absent.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL = ROOT / "platforms" / "common" / "src" / "kernels" / "spherocylinder.cc"
SKIP = 77

SCENES = {
    "open-several-diameters": {},
    "rectangular-band-diameters": {"USE_PERIODIC": "1", "USE_BAND": "1", "SIN2_THRESHOLD": "9.9996666e-05"},
    "triclinic-band-damping": {"USE_PERIODIC": "1", "TRICLINIC": "1", "USE_BAND": "1",
                               "SIN2_THRESHOLD": "9.9996666e-05", "USE_DAMPING": "1", "DAMPING": "0.5",
                               "SINGLE_DIAMETER": "1", "DIAMETER": "1.0"},
}


def openmm_cuda_library():
    """Path of OpenMM's CUDA platform library from the openmm-cuda wheel, or None."""
    import openmm

    plugins = Path(openmm.__file__).resolve().parents[1] / "OpenMM.libs" / "lib" / "plugins"
    path = plugins / "libOpenMMCUDA.so"
    return path if path.exists() else None


def embedded_source(data, marker):
    """The NUL-terminated string of ``data`` that contains ``marker``."""
    index = data.find(marker)
    if index < 0:
        raise RuntimeError(f"{marker!r} not found in libOpenMMCUDA.so")
    start = data.rfind(b"\0", 0, index) + 1
    end = data.find(b"\0", index)
    return data[start:end].decode()


def openmm_prelude(precision):
    """OpenMM's compilation defines and typedefs for a precision (as in CudaContext)."""
    double = precision == "double"
    mixed = precision == "mixed"
    defines = {"SYNC_WARPS": "__syncwarp();", "SHFL(var, srcLane)": "__shfl_sync(0xffffffff, var, srcLane);",
               "BALLOT(var)": "__ballot_sync(0xffffffff, var);"}
    if double:
        defines["USE_DOUBLE_PRECISION"] = "1"
    if mixed:
        defines["USE_MIXED_PRECISION"] = "1"
    real = "double" if double else "float"
    mixed_type = "double" if (double or mixed) else "float"
    for n in (2, 3, 4):
        defines[f"make_real{n}"] = f"make_{real}{n}"
        defines[f"make_mixed{n}"] = f"make_{mixed_type}{n}"
    for name, function in (("SQRT", "sqrt"), ("RSQRT", "rsqrt"), ("EXP", "exp"), ("LOG", "log"), ("POW", "pow"),
                           ("COS", "cos"), ("SIN", "sin"), ("FABS", "fabs"), ("FMA", "fma")):
        defines[name] = function if double else function + "f"
    defines["RECIP"] = "1.0/" if double else "1.0f/"
    lines = [f"#define {key} {value}" for key, value in defines.items()]
    for n in ("", "2", "3", "4"):
        lines.append(f"typedef {real}{n} real{n};")
    for n in ("", "2", "3", "4"):
        lines.append(f"typedef {mixed_type}{n} mixed{n};")
    lines.append("typedef unsigned int tileflags;")
    return "\n".join(lines) + "\n"


def kernel_defines(precision, scene):
    """The defines CommonCalcSpherocylinderForceKernel::compile() passes, for one scene."""
    suffix = "" if precision != "single" else "f"
    defines = {"NUM_RODS": "1000", "SAMPLES_PER_ROD": "4", "TABLE_MASK": "8191", "PADDED_NUM_ATOMS": "4032",
               "SPRING_CONSTANT": "1.0" + suffix, "PARALLEL_SIN2": "1e-14" + suffix, "SPHERE_LENGTH2": "1e-24" + suffix,
               "SKIN": "0.35" + suffix, "HALF_SKIN2": "0.030625" + suffix, "MAX_HALF_LENGTH": "7.0" + suffix,
               "CELL_REACH": "1", "CHECK_BLOCK": "64", "SCAN_BLOCK": "256"}
    if scene == "open-several-diameters":  # the other neighbour-list options: the classic rebuild test, finer cells
        defines["REBUILD_EACH"] = "1"
        defines["CELL_REACH"] = "2"
    for key, value in SCENES[scene].items():
        defines[key] = value + suffix if value[0].isdigit() and "." in value else value
    # Extended force accumulation is the default in mixed and double; the first scene keeps the fixed path.
    if precision != "single" and scene != "open-several-diameters":
        defines["EXTENDED_FORCES"] = "1"
        defines["NUM_FORCE_GROUPS"] = "1000"
        if precision == "mixed":
            defines["REMOVE_AXIAL"] = "1"
    return defines


def build_source(common, vector_ops, kernel, precision, scene):
    text = openmm_prelude(precision) + common + "\n"
    text += "".join(f"#define {k} {v}\n" for k, v in kernel_defines(precision, scene).items())
    return text + vector_ops + kernel


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nvcc", default=shutil.which("nvcc") or "/usr/local/cuda/bin/nvcc")
    parser.add_argument("--arch", default="sm_90")
    args = parser.parse_args(argv)
    if not os.path.exists(args.nvcc):
        print(f"SKIPPED: nvcc not found ({args.nvcc})")
        return SKIP
    library = openmm_cuda_library()
    if library is None:
        print("SKIPPED: libOpenMMCUDA.so not found (pip install openmm-cuda-13==8.6.1)")
        return SKIP
    data = library.read_bytes()
    common = embedded_source(data, b"This file contains CUDA definitions for the macros")
    vector_ops = embedded_source(data, b"This file defines vector operations")
    kernel = KERNEL.read_text()
    failures = 0
    with tempfile.TemporaryDirectory() as work:
        for precision in ("single", "mixed", "double"):
            for scene in SCENES:
                source = Path(work) / f"spherocylinder_{precision}_{scene}.cu"
                source.write_text(build_source(common, vector_ops, kernel, precision, scene))
                command = [args.nvcc, f"-arch={args.arch}", "--ptx", "-o", str(source.with_suffix(".ptx")),
                           str(source)]
                result = subprocess.run(command, capture_output=True, text=True, check=False)
                status = "ok" if result.returncode == 0 else "FAILED"
                print(f"{precision:6s} {scene:28s} {status}")
                if result.returncode != 0:
                    failures += 1
                    print(result.stderr[-4000:])
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
