"""Child of the repeatability test: two lock-step runs in one fresh interpreter → JSON on stdout.

proxsuite's AVX2/AVX-512 builds give results that depend on the heap alignment of the solver's workspace
(measured: the same H, g, A, b, C, l, u solve to x differing by 1.2e-11 between two QP objects, growing to
~1e-9 in the closed loop within 0.3 s). Its portable build does not. Blocking the vectorised builds *before*
proxsuite is imported makes proxsuite fall back to the portable one, so this child checks the runner's own
determinism; ``--simd`` keeps the default build to show the difference.
"""

from __future__ import annotations

import json
import sys

if "--simd" not in sys.argv:
    for _name in ("proxsuite.proxsuite_pywrap_avx512", "proxsuite.proxsuite_pywrap_avx2"):
        sys.modules[_name] = None  # type: ignore[assignment]  # proxsuite then loads its portable build

import numpy as np

from controller.runtime.headless import RunOptions, run

TIMING = {"rt_ms", "nonrt_ms"}  # wall-clock measurements: the only signals allowed to differ


def main() -> None:
    """Run paper-1 for 0.3 s twice; print the differing signals and the largest difference."""
    a, b = (run(RunOptions("paper-1", duration=0.3, snapshot_every=2)).recorder.arrays() for _ in range(2))
    differing = {
        key: float(np.nanmax(np.abs(np.asarray(a[key]) - np.asarray(b[key]))))
        for key in sorted(set(a) - TIMING)
        if not np.array_equal(a[key], b[key], equal_nan=True)
    }
    import proxsuite

    build = proxsuite.proxqp.__name__  # e.g. "proxsuite.proxsuite_pywrap.proxqp" (the portable build)
    print(json.dumps({"ticks": int(a["t"].size), "differing": differing, "proxsuite": build}))


if __name__ == "__main__":
    main()
