"""The natural frequencies of a replay, in order, optionally in a second process.

A replay recomputes the natural frequencies at the rotor speeds the node's schedule picks
(``Estimator.schedule``); each computation continues the roots of the ones before it
(``Estimator.natural_frequencies``), so they form a chain that has to run in order.  With
``parallel`` the chain runs in one spawned worker process (``concurrent.futures``) while
the replay's own process estimates, encodes and writes: on a machine with two cores the
two halves overlap.  Results are the same as in-process (the same code on the same
inputs in the same order); mode shapes are dropped (replay needs frequencies, labels and
the pendulum flags only).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys

from .blas import VARS as BLAS_VARS

_WORKER = {}
#: BLAS threads of the worker: its matrices are 10 x 10, and two processes each starting a
#: thread per core oversubscribe a small machine (rotor_pendulum_ros.blas)
WORKER_BLAS_THREADS = "1"


def _strip(modal):
    import numpy as np

    for m in modal.modes:
        m.x = np.zeros(0)
        m.shape = np.zeros((0, 10))
    return modal


def _init(config, settings):
    from .core.estimator import Estimator

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends us
    _WORKER["estimator"] = Estimator(config, settings)


def _chain(speeds, est=None):
    """The modal results at ``speeds`` in order (the worker's estimator by default)."""
    est = _WORKER["estimator"] if est is None else est
    return [_strip(est.natural_frequencies(W, force=True)[0]) for W in speeds]


@contextlib.contextmanager
def without_main_script():
    """Start spawned processes without re-running the parent's main script: multiprocessing
    imports a main module given by file path in the child, which would start a second node
    if a user's script creates one at module level (a ``-m`` module, or ``ros2 run``'s
    guarded entry, is safe).  The child needs nothing from it: the job is this module's."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None) if getattr(main, "__spec__", None) is None else None
    if path is not None:
        del main.__file__
    try:
        yield
    finally:
        if path is not None:
            main.__file__ = path


class _Done:
    def __init__(self, value):
        self._value = value

    def done(self):
        return True

    def result(self):
        return self._value


class ModalChain:
    """``submit(speeds)`` -> a future of the modal results at ``speeds`` (in order, each
    continued from the previous); ``close()`` ends the worker."""

    def __init__(self, estimator, parallel=False):
        self.estimator = estimator
        self.pool = None
        if parallel:
            ctx = multiprocessing.get_context("spawn")
            self.pool = cf.ProcessPoolExecutor(
                max_workers=1,
                mp_context=ctx,
                initializer=_init,
                initargs=(estimator.config, estimator.settings),
            )
            # start the worker now, its environment limiting BLAS to one thread (the
            # variables are read when numpy loads, which unpickling the config does)
            saved = {v: os.environ.get(v) for v in BLAS_VARS}
            os.environ.update({v: WORKER_BLAS_THREADS for v in BLAS_VARS})
            try:
                with without_main_script():
                    self.pool.submit(os.getpid)
            finally:
                for v, old in saved.items():
                    if old is None:
                        os.environ.pop(v, None)
                    else:
                        os.environ[v] = old

    def submit(self, speeds):
        speeds = [float(W) for W in speeds]
        if self.pool is None:
            return _Done(_chain(speeds, self.estimator))
        if not speeds:
            return _Done([])
        with without_main_script():
            return self.pool.submit(_chain, speeds)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
