"""Natural frequencies in a worker process, for replay and for the node (no ROS in it).

A modal analysis takes tens of milliseconds of mostly Python-level numpy calls (seconds
for a wide band); in the caller's process it holds the interpreter lock against what
else the process does.  Both users run it in one spawned process of a
``concurrent.futures.ProcessPoolExecutor`` set up the same way (:func:`_pool`):

* the child starts with SIGINT and SIGTERM blocked (the mask is inherited through fork
  and exec) and its initializer puts it in its own session and ignores them before
  unblocking, so that a Ctrl-C for the caller's process group never reaches it, not even
  while it imports -- the caller ends it; it also ends itself when the caller's process
  is gone (killed with SIGKILL, say);
* its BLAS is single-threaded (its matrices are 10 x 10; two processes each starting a
  thread per core oversubscribe a small machine, ``rotor_pendulum_ros.blas``);
* the caller's main script is not run again in the child (:func:`without_main_script`).

:class:`ModalChain` (replay): each computation continues the roots of the ones before it
(``Estimator.natural_frequencies``), so the chain runs in order; with ``parallel`` it runs
in the worker while the replay estimates, encodes and writes.  :class:`ModalWorker` (the
node): one request at a time, each of which can be given up -- a newer request supersedes
a running one, and each has a time limit (``modal_timeout``); both go through a shared
event that the analysis checks at every march (``BladeSystem.cancel``), and a job that
does not stop within a grace period has its process killed and the pool made anew.
Results are those of the same code in-process; mode shapes are dropped (the users need
frequencies, labels and the pendulum flags only).  :func:`background_pool` is a process set
up the same way for replay's figures, which draws them on every core at the end by
forking itself (:func:`run_forked`: the children have its imports warm).
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

from .blas import VARS as BLAS_VARS

if TYPE_CHECKING:  # annotations only: no import at run time (no cycle)
    from .core.estimator import Estimator
    from .core.modes import ModalResult
    from .core.rotor import RotorConfig
    from .core.settings import Settings

__all__ = [
    "ModalChain", "ModalWorker", "background_pool", "modal_job", "prepare_job",
    "without_main_script",
]

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: BLAS threads of the worker
WORKER_BLAS_THREADS = "1"
#: the worker's state: its estimator (and the token it was made for), the cancel event
_STATE: dict = {}


@contextlib.contextmanager
def without_main_script() -> Iterator[None]:
    """Start spawned processes without re-running the parent's main script.

    multiprocessing imports a main module given by file path in the child, which would
    start a second node if a user's script creates one at module level (a ``-m`` module,
    or ``ros2 run``'s guarded entry, is safe).  The child needs nothing from it.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None) if getattr(main, "__spec__", None) is None else None
    if path is not None:
        del main.__file__
    try:
        yield
    finally:
        if path is not None:
            main.__file__ = path


@contextlib.contextmanager
def _spawning() -> Iterator[None]:
    """What a spawn needs around it: no main script, signals blocked, one BLAS thread."""
    saved = {v: os.environ.get(v) for v in BLAS_VARS}
    os.environ.update({v: WORKER_BLAS_THREADS for v in BLAS_VARS})
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        with without_main_script():
            yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for v, value in saved.items():
            if value is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = value


def _init(cancel_event, pid_value, config=None, settings=None, quick_exit=False) -> None:
    """The worker's initializer: its own session, signals ignored, an orphan watch; with
    ``quick_exit`` the interpreter's teardown skipped when the pool ends it
    (:func:`_exit_now`)."""
    parent = os.getppid()
    if quick_exit:
        atexit.register(_exit_now)
    os.setsid()
    for s in _SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
    threading.Thread(target=_exit_with, args=(parent,), name="orphan-watch", daemon=True).start()
    _STATE["cancel"] = cancel_event
    if pid_value is not None:
        pid_value.value = os.getpid()
    if config is not None:
        _estimator(None, config, settings)


def _flush_std() -> None:
    """Flush this process's stdout and stderr (before an ``os._exit``, which does not)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass


def _exit_now() -> None:
    """The end of a worker that holds nothing to write: out without tearing the
    interpreter down (0.15 s for one that imported matplotlib, which a shutdown would wait
    for); multiprocessing has finalised and flushed before the atexit handlers run."""
    _flush_std()
    os._exit(0)


def _exit_with(parent: int, period: float = 0.5) -> None:
    """End the worker when its parent is gone (it ignores signals; nothing else would)."""
    while os.getppid() == parent:
        time.sleep(period)
    os._exit(0)


def _pool(ctx, cancel_event, pid_value, config=None, settings=None, quick_exit=False):
    """A started one-process pool (a spawned interpreter takes a few hundred ms)."""
    pool = cf.ProcessPoolExecutor(
        max_workers=1,
        mp_context=ctx,
        initializer=_init,
        initargs=(cancel_event, pid_value, config, settings, quick_exit),
    )
    with _spawning():
        pool.submit(os.getpid)
    return pool


def background_pool(warm: Callable[[], object] | None = None) -> cf.ProcessPoolExecutor | None:
    """
    Start a one-process pool for work off the caller's critical path (replay's figures).

    Set up as the modal worker's (:func:`_pool`), ``warm`` run in it first (an import, while
    the caller works on). None where this process cannot have one (a daemonic process, as a
    Dask worker is) or the system refuses it.
    """
    if multiprocessing.current_process().daemon:
        return None
    try:
        pool = _pool(multiprocessing.get_context("spawn"), None, None, quick_exit=True)
        if warm is not None:
            with _spawning():
                pool.submit(warm)
    except (OSError, RuntimeError):
        return None
    return pool


def run_forked(calls: Sequence[tuple], workers: int) -> None:
    """
    Make ``calls`` [(fn, args), ...], ``workers`` at a time, their results discarded.

    The first here, the others split between ``workers - 1`` children forked from this
    process, which have what it imported and warmed (the figures' process: matplotlib and
    its fonts), so that a background pool's one process draws on two cores at the end.
    A child dies with this process and ignores the signals it ignores; one that fails (its
    traceback on stderr) makes a RuntimeError here once all have ended.  All here, in
    order, with one worker or off Linux (a share whose fork is refused, too).
    """
    n = max(1, min(int(workers), len(calls)))
    if n == 1 or not sys.platform.startswith("linux"):  # fork elsewhere: not with macOS's BLAS
        for fn, args in calls:
            fn(*args)
        return
    parent = os.getpid()
    children, here = [], [calls[0]]
    _flush_std()  # what is buffered now is written once, not once more by each child
    try:
        for i in range(n - 1):
            share = calls[1 + i:: n - 1]
            try:
                pid = os.fork()
            except OSError:  # no more processes: this one makes them
                here += share
                continue
            if pid == 0:  # the child: its share, then out without the parent's clean-up
                code = 1
                try:
                    _die_with(parent)
                    for fn, args in share:
                        fn(*args)
                    code = 0
                except BaseException:
                    import traceback

                    traceback.print_exc()
                finally:
                    _flush_std()
                    os._exit(code)
            children.append(pid)
        for fn, args in here:
            fn(*args)
    finally:
        failed = [pid for pid in children if os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])]
    if failed:
        raise RuntimeError(
            f"{len(failed)} of {len(children)} forked children failed (tracebacks on stderr)"
        )


def _die_with(parent: int) -> None:
    """This forked child gets SIGKILL when its parent ends (Linux's PR_SET_PDEATHSIG);
    out now if it already has."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(1)


def _estimator(token, config, settings):
    """The worker's estimator of (config, settings), made anew when ``token`` changes."""
    from .core.estimator import Estimator

    if config is not None and (_STATE.get("token") != token or "estimator" not in _STATE):
        _STATE["estimator"] = Estimator(config, settings)
        _STATE["token"] = token
    return _STATE["estimator"]


def _strip(modal):
    """A modal result without its mode shapes (what crosses the process boundary)."""
    import numpy as np

    for m in modal.modes:
        m.x = np.zeros(0)
        m.shape = np.zeros((0, 10))
    return modal


def _chain(speeds, est=None, cancel=None):
    """The modal results at ``speeds`` in order (the worker's estimator by default);
    ``cancel`` as for ``Estimator.natural_frequencies``."""
    est = _STATE["estimator"] if est is None else est
    return [_strip(est.natural_frequencies(W, force=True, cancel=cancel)[0]) for W in speeds]


def prepare_job(token: int, config: RotorConfig, settings: Settings, rotor_speed: float) -> bool:
    """
    Build the worker's estimator and the speed family of ``rotor_speed``'s rung.

    Runs in the worker (``Estimator.prepare_modes``); False where the family cannot serve.
    """
    from .core.errors import RotorPendulumError

    try:
        return _estimator(token, config, settings).prepare_modes(rotor_speed)
    except RotorPendulumError:  # the request that follows meets it and reports it
        return False


def modal_job(
    token: int,
    config: RotorConfig,
    settings: Settings,
    rotor_speed: float,
    timeout: float,
) -> ModalResult:
    """Return the modal result at ``rotor_speed`` without shapes (runs in the worker)."""
    from .core.errors import Cancelled

    event = _STATE.get("cancel")
    deadline = time.monotonic() + float(timeout)

    def cancel():
        if event is not None and event.is_set():
            raise Cancelled("superseded by a newer request")
        if time.monotonic() > deadline:
            raise Cancelled(f"took longer than modal_timeout ({timeout:g} s)")

    est = _estimator(token, config, settings)
    modal, _ = est.natural_frequencies(rotor_speed, force=True, cancel=cancel)
    return _strip(modal)


class _Done:
    """A finished future of an in-process result."""

    def __init__(self, value):
        self._value = value

    def done(self) -> bool:
        return True

    def result(self):
        return self._value


class ModalChain:
    """
    Natural frequencies at a sequence of rotor speeds, each continued from the previous.

    ``submit(speeds)`` gives a future of the modal results at ``speeds`` (in order);
    ``close()`` ends the worker. With ``parallel`` they are computed in the worker
    process, else at once in this one.
    """

    def __init__(
        self,
        estimator: Estimator,
        parallel: bool = False,
        cancel: Callable[[], None] | None = None,
    ) -> None:
        """``cancel``: checked at every march of an in-process computation (a time limit);
        it raises ``Cancelled``."""
        self.estimator = estimator
        self.cancel = cancel
        self.pool = None
        if parallel:
            ctx = multiprocessing.get_context("spawn")
            self.pool = _pool(ctx, None, None, estimator.config, estimator.settings)

    def submit(self, speeds: Sequence[float]) -> "cf.Future | _Done":
        """Return a future of the modal results at ``speeds``, continued in order."""
        speeds = [float(W) for W in speeds]
        if self.pool is None:
            return _Done(_chain(speeds, self.estimator, self.cancel))
        if not speeds:
            return _Done([])
        with without_main_script():
            return self.pool.submit(_chain, speeds)

    def close(self) -> None:
        """End the worker (its pending jobs cancelled)."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


class ModalWorker:
    """
    A child process computing natural frequencies.

    ``compute`` blocks the caller until the result, a newer request (``supersede``), the time limit
    or ``shutdown``.
    """

    GRACE = 5.0

    def __init__(self):
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._pool = None
        self._cancel = self._ctx.Event()
        self._pid = self._ctx.Value("i", 0)
        self._closed = False
        self._preparing = None  # the future of a family's build ahead of the requests

    def _executor(self):
        if self._pool is None:
            self._cancel.clear()
            self._pool = _pool(self._ctx, self._cancel, self._pid)
        return self._pool

    def start(self) -> None:
        """Start the process now."""
        with self._lock:
            if not self._closed:
                self._executor()

    def prepare(
        self, token: int, config: RotorConfig, settings: Settings, rotor_speed: float
    ) -> None:
        """
        Build the estimator of (config, settings) and its speed family in the worker now.

        Before the first request (``prepare_job``, for ``rotor_speed``'s rung); a request
        made meanwhile waits for it, as it would have built the family itself.
        """
        with self._lock:
            if self._closed:
                return
            pool = self._executor()
            with _spawning():
                self._preparing = pool.submit(
                    prepare_job, token, config, settings, float(rotor_speed)
                )

    def supersede(self) -> None:
        """Ask a running job to stop (a newer request has come)."""
        self._cancel.set()

    def compute(
        self,
        token: int,
        config: RotorConfig,
        settings: Settings,
        rotor_speed: float,
        timeout: float,
        newer: Callable[[], bool] = lambda: False,
    ) -> ModalResult:
        """
        Natural frequencies of (config, settings) at ``rotor_speed``.

        ``token`` names the (config, settings): the worker keeps its estimator, and the
        roots it continues, while the token stays.  Raises ``Cancelled`` when ``newer()``
        turns true or the time limit passes, RuntimeError if the worker died.
        """
        from .core.errors import Cancelled

        with self._lock:
            if self._closed:
                raise Cancelled("the node is shutting down")
            pool = self._executor()
            self._cancel.clear()
            with _spawning():
                fut = pool.submit(
                    modal_job, token, config, settings, float(rotor_speed), float(timeout)
                )
        t_end = time.monotonic() + float(timeout) + self.GRACE
        prep = self._preparing
        asked = False
        while True:
            try:
                return fut.result(timeout=0.05)
            except cf.TimeoutError:
                pass
            except cf.process.BrokenProcessPool:
                self._reset()
                raise RuntimeError("the modal worker process died") from None
            if prep is not None and not prep.done():  # the request's clock starts after it
                t_end = max(t_end, time.monotonic() + float(timeout) + self.GRACE)
            if not asked and (newer() or self._closed):
                self._cancel.set()
                asked = True
                t_end = min(t_end, time.monotonic() + self.GRACE)
            if time.monotonic() > t_end:
                self._reset(kill=True)
                raise Cancelled("the modal worker did not stop in time: restarted")

    def _reset(self, kill: bool = False) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
            pid = self._pid.value
            self._preparing = None
        if pool is None:
            return
        if kill and pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        pool.shutdown(wait=False, cancel_futures=True)

    def shutdown(self) -> None:
        """End the worker; a job that does not stop within GRACE is killed."""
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
