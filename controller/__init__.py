"""WBC Studio controller: the operational-space whole-body controller of Lee et al. (IEEE Access 2021).

The paper's equation numbers are quoted in the docstrings of the modules that implement them.
"""

import os

# The controller's matrices are small (≤ 34 × 34): multi-threaded BLAS only adds wake-up latency and, on
# this 2-core machine with the simulator and a second controller thread running, spinning BLAS threads
# made one dynamics snapshot take 16 ms instead of 0.74 ms (measured). Must run before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
