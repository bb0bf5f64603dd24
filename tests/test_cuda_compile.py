"""The CUDA side without a GPU: the common kernel source compiles with nvcc for sm_90.

See tests/cuda_kernel_check.py for what this covers (OpenMM's compilation
prelude, every precision, scenes with each specialisation on and off) and
what only a GPU run proves (tests/test_platforms.py with CUDA).
"""

import cuda_kernel_check
import pytest


def test_kernel_source_compiles_for_sm90(capsys):
    status = cuda_kernel_check.main([])
    output = capsys.readouterr().out
    if status == cuda_kernel_check.SKIP:
        pytest.skip(output.strip())
    assert status == 0, output
