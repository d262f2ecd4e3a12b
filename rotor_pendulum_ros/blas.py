"""One BLAS thread per process, set before numpy loads.

The numerics are batches of 10 x 10 (at most ~20 x 20) matrices: a multithreaded BLAS
gains nothing on them, and its threads, which spin while they wait for work, take the
cores from the process that does (replay's natural-frequency worker, the node's modal
worker; docs/benchmarks.md gives the figures).  The executables call
:func:`single_threaded` first; a variable the user set is kept
(``OPENBLAS_NUM_THREADS=2 rotor-pendulum ...``).
"""

import os
import sys

VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded():
    """Default the BLAS thread variables to 1 if numpy is not loaded yet (then they would
    have no effect); True if they now apply."""
    if "numpy" in sys.modules:
        return False
    for v in VARS:
        os.environ.setdefault(v, "1")
    return True
