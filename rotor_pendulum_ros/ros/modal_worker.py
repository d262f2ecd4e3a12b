"""Natural frequencies in a separate process, so that a node's threads never wait for them.

A modal analysis takes tens of milliseconds of mostly Python-level numpy calls (seconds
for a wide band); in the node's process it would hold the interpreter lock against the
subscription callbacks and the root-load worker.  ``ModalWorker`` runs it in a
``concurrent.futures.ProcessPoolExecutor`` of one spawned process (no ROS imports in it;
it is spawned with SIGINT and SIGTERM blocked, as multiprocessing starts its resource
tracker, and its initializer puts it in its own session and ignores them before
unblocking, so that a Ctrl-C for the node's process group never reaches it, not even
while it imports -- the node ends it) and returns the result without mode shapes.

Every job can be given up: a newer request supersedes a running one, and each has a time
limit (``modal_timeout``).  Both go through a shared event that the analysis checks at
every march (``BladeSystem.cancel``), so the worker is free again within one march; a job
that does not stop within a grace period after that has its process killed and the pool
is made anew.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import threading
import time

import numpy as np

from ..modal_chain import without_main_script as _without_main_script

_CACHE = {}
_STATE = {}


_SIGNALS = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def _signals_blocked():
    """SIGINT and SIGTERM blocked in the calling thread while it may spawn the worker: the
    child inherits the mask through fork and exec, so a signal to the process group while
    the child imports stays pending there until ``_init`` ignores it.  The node's own
    signals are not lost: another thread takes them, or they wait until the mask returns."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _init(cancel_event, pid_value):
    parent = os.getppid()
    os.setsid()
    for s in _SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
    threading.Thread(target=_exit_with, args=(parent,), name="orphan-watch", daemon=True).start()
    _STATE["cancel"] = cancel_event
    pid_value.value = os.getpid()


def _exit_with(parent, period=0.5):
    """End the worker when the node's process is gone (killed with SIGKILL, say): it is in
    a session of its own and ignores signals, so nothing else would."""
    while os.getppid() == parent:
        time.sleep(period)
    os._exit(0)


def _key(params):
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in params.items()))


def modal_job(params, rotor_speed, timeout):
    """The modal result at ``rotor_speed`` without shapes (runs in the worker)."""
    from ..core.errors import Cancelled
    from ..core.estimator import Estimator

    event = _STATE.get("cancel")
    deadline = time.monotonic() + float(timeout)

    def cancel():
        if event is not None and event.is_set():
            raise Cancelled("superseded by a newer request")
        if time.monotonic() > deadline:
            raise Cancelled(f"took longer than modal_timeout ({timeout:g} s)")

    key = _key(params)
    est = _CACHE.get(key)
    if est is None:
        _CACHE.clear()
        est = _CACHE[key] = Estimator.from_parameters(params)
    modal, _ = est.natural_frequencies(rotor_speed, force=True, cancel=cancel)
    for m in modal.modes:
        m.x = np.zeros(0)
        m.shape = np.zeros((0, 10))
    return modal


class ModalWorker:
    """A child process computing natural frequencies; ``compute`` blocks the caller until
    the result, a newer request (``supersede``), the time limit or ``shutdown``."""

    GRACE = 5.0

    def __init__(self):
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._pool = None
        self._cancel = self._ctx.Event()
        self._pid = self._ctx.Value("i", 0)
        self._closed = False

    def _executor(self):
        if self._pool is None:
            self._cancel.clear()
            self._pool = cf.ProcessPoolExecutor(
                max_workers=1,
                mp_context=self._ctx,
                initializer=_init,
                initargs=(self._cancel, self._pid),
            )
        return self._pool

    def start(self):
        """Start the process now (a spawned interpreter takes a few hundred ms)."""
        with self._lock, _without_main_script(), _signals_blocked():
            if not self._closed:
                self._executor().submit(os.getpid)

    def supersede(self):
        """Ask a running job to stop (a newer request has come)."""
        self._cancel.set()

    def compute(self, params, rotor_speed, timeout, newer=lambda: False):
        """Natural frequencies at ``rotor_speed``; raises ``Cancelled`` when ``newer()``
        turns true or the time limit passes, RuntimeError if the worker died."""
        from ..core.errors import Cancelled

        with self._lock:
            if self._closed:
                raise Cancelled("the node is shutting down")
            pool = self._executor()
            self._cancel.clear()
            with _without_main_script(), _signals_blocked():
                fut = pool.submit(modal_job, dict(params), float(rotor_speed), float(timeout))
        t_end = time.monotonic() + float(timeout) + self.GRACE
        asked = False
        while True:
            try:
                return fut.result(timeout=0.05)
            except cf.TimeoutError:
                pass
            except cf.process.BrokenProcessPool:
                self._reset()
                raise RuntimeError("the modal worker process died") from None
            if not asked and (newer() or self._closed):
                self._cancel.set()
                asked = True
                t_end = min(t_end, time.monotonic() + self.GRACE)
            if time.monotonic() > t_end:
                self._reset(kill=True)
                raise Cancelled("the modal worker did not stop in time: restarted")

    def _reset(self, kill=False):
        with self._lock:
            pool, self._pool = self._pool, None
            pid = self._pid.value
        if pool is None:
            return
        if kill and pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        pool.shutdown(wait=False, cancel_futures=True)

    def shutdown(self):
        with self._lock:
            self._closed = True
        self._cancel.set()
        pool = self._pool
        if pool is None:
            return
        t = threading.Thread(
            target=pool.shutdown, kwargs={"wait": True, "cancel_futures": True}, daemon=True
        )
        t.start()
        t.join(self.GRACE)
        if t.is_alive():
            self._reset(kill=True)
