"""WBC Studio controller: the operational-space whole-body controller of Lee et al. (IEEE Access 2021).

The paper's equation numbers are quoted in the docstrings of the modules that implement them.
"""

import os
import sys as _sys

# The controller's matrices are small (≤ 34 × 34): multi-threaded BLAS only adds wake-up latency and, on
# this 2-core machine with the simulator and a second controller thread running, spinning BLAS threads
# made one dynamics snapshot take 16 ms instead of 0.74 ms (measured). Must run before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# Lock-step runs must be bit-for-bit repeatable. proxsuite's AVX2/AVX-512 builds are not: identical QP inputs
# gave solutions 1.2e-11 apart depending on the heap alignment of the solver's workspace, growing to ~1e-9 in
# the closed loop within 0.3 s (measured). Its portable build is repeatable and measured no slower here
# (0.418 vs 0.426 ms per controller step). proxsuite picks the first build that imports, so marking the
# vectorised ones as unavailable before its first import selects the portable one;
# WBC_PROXSUITE_SIMD=1 keeps proxsuite's own choice.
if "proxsuite" not in _sys.modules and os.environ.get("WBC_PROXSUITE_SIMD") != "1":
    for _name in ("proxsuite.proxsuite_pywrap_avx512", "proxsuite.proxsuite_pywrap_avx2"):
        _sys.modules.setdefault(_name, None)  # type: ignore[arg-type]
