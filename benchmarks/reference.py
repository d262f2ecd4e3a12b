"""The benchmarks' timer and their reference workload (no package imports, so that
``scale.py``'s worker can use it beside any tree's package; import after numpy's BLAS
threads are set)."""

import statistics
import time


def timeit(fn, repeat=7, number=1):
    """Median over ``repeat`` runs of the time of one call of ``fn`` [s]."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t) / number)
    return statistics.median(times)


def reference():
    """The time of a fixed numpy workload, 1000 batched 10x10 products [s]: the unit the
    figures are also given in, so that their ratio holds on a noisy machine."""
    import numpy as np

    a = np.random.default_rng(0).random((1000, 10, 10))
    return timeit(lambda: a @ a, repeat=9, number=20)
