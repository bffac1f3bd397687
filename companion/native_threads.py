"""One thread for the native maths libraries (OpenBLAS, OpenMP) in every companion process.

Their worker pools busy-wait after each call. On the 2-core test machine one idle OpenBLAS
thread in the simulated LiDAR held a whole core (100% measured, with 10 Hz scans) and made
the control loop's ticks up to 5 ms late. On the vehicle the pools would take the cores the
loop runs on. Every process of ours is single-threaded in its maths by design, so one native
thread loses nothing. This must run before numpy or Open3D is imported; a value the user put
in the environment wins.
"""

from __future__ import annotations

import os

NATIVE_THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def limit_native_threads() -> None:
    for name in NATIVE_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
