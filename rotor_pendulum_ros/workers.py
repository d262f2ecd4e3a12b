"""Natural frequencies in a separate process, so that a node's threads never wait for them.

A modal analysis takes tens of milliseconds of mostly Python-level numpy calls; in the
node's process it would hold the interpreter lock against the subscription callbacks and
the root-load worker.  ``ModalWorker`` runs it in a child Python process (``python -m
rotor_pendulum_ros.workers``, no ROS in it) that answers pickled requests on its pipes,
and hands back the result without mode shapes.  The child exits when its stdin closes.
"""
from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading

import numpy as np

_CACHE = {}


def _key(params):
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in params.items()))


def modal_job(params, rotor_speed):
    """The modal result at ``rotor_speed`` without shapes (runs in the child)."""
    from .core.estimator import Estimator
    key = _key(params)
    est = _CACHE.get(key)
    if est is None:
        _CACHE.clear()
        est = _CACHE[key] = Estimator.from_parameters(params)
    modal, _ = est.natural_frequencies(rotor_speed, force=True)
    for m in modal.modes:
        m.x = np.zeros(0)
        m.shape = np.zeros((0, 10))
    return modal


def _send(fh, obj):
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(struct.pack("<Q", len(data)) + data)
    fh.flush()


def _recv(fh):
    head = fh.read(8)
    if len(head) < 8:
        raise EOFError("worker pipe closed")
    (n,) = struct.unpack("<Q", head)
    data = fh.read(n)
    if len(data) < n:
        raise EOFError("worker pipe closed")
    return pickle.loads(data)


class ModalWorker:
    """A child process computing natural frequencies; ``compute`` blocks the caller."""

    def __init__(self):
        self._lock = threading.Lock()
        self._proc = None

    def _start(self):
        env = dict(os.environ)
        # its own session: a Ctrl-C or SIGTERM for the node's process group must not reach
        # it (the node ends it by closing its stdin; it also ends when the node dies)
        self._proc = subprocess.Popen([sys.executable, "-m", "rotor_pendulum_ros.workers"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                                      start_new_session=True)

    def compute(self, params, rotor_speed):
        with self._lock:
            if self._proc is None or self._proc.poll() is not None:
                self._start()
            _send(self._proc.stdin, (dict(params), float(rotor_speed)))
            ok, value = _recv(self._proc.stdout)
        if not ok:
            raise RuntimeError(value)
        return value

    def shutdown(self):
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _serve():
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr          # nothing else may write on the pipe
    while True:
        try:
            params, W = _recv(inp)
        except EOFError:
            return 0
        try:
            _send(out, (True, modal_job(params, W)))
        except Exception as exc:  # report, keep serving
            _send(out, (False, f"{type(exc).__name__}: {exc}"))


if __name__ == "__main__":
    sys.exit(_serve())
