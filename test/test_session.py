"""The session's rules on their own (no ROS, no bag): the modal schedule, rejections and
the status records the node and replay both publish."""

import collections
import os
import sys
import time

import numpy as np
import pytest

from rotor_pendulum_ros.core.errors import InputError
from rotor_pendulum_ros.core.estimator import ERROR, OK, WARN, Estimator, ModalSchedule
from rotor_pendulum_ros.session import Session

from helpers import paper_config

S = 1_000_000_000


def test_a_held_speed_with_jitter_is_computed_once():
    """A speed held 10 s with +-3 mrad/s of jitter (far below the 0.5 rad/s tolerance) after
    one computation: nothing more is due (it was due at every hold, 0.5 s, and each request
    superseded the one in progress)."""
    sched = ModalSchedule(0.5, 0.5)
    rng = np.random.default_rng(3)
    due = []
    for k in range(1000):
        W = 37.7 + rng.uniform(-3e-3, 3e-3)
        if sched.due(W, k * S // 100):
            sched.done(W, k * S // 100)
            due.append(k)
    assert due == [0]


def test_a_speed_held_elsewhere_than_the_last_computation_is_computed_after_the_hold():
    """A run-up that stops 0.3 rad/s past its last computation (inside the tolerance): the
    frequencies of the held speed are due once it has held for ``hold`` (0.5 s), then not
    again."""
    sched = ModalSchedule(0.5, 0.5)
    assert sched.due(37.4, 0)
    sched.done(37.4, 0)
    due = []
    for k in range(1, 200):
        if sched.due(37.7, k * S // 100):
            sched.done(37.7, k * S // 100)
            due.append(k)
    assert due == [51]  # the first stamp 0.5 s after the hold began (at 0.01 s)


def test_rejections_and_the_inputs_status():
    est = Estimator(paper_config("paper_table2_spherical"))
    s = Session(est, now_s=0.0)
    try:
        s.rotor_speed(["tail_rotor"], [30.0], [], S, S)
    except InputError as exc:
        s.reject(str(exc))
    s.rotor_speed(["main_rotor"], [30.0], [], 2 * S, 2 * S)
    st = s.input_status(2.0)
    assert st.level == ERROR and "rejected 1 input(s)" in st.message
    assert st.values["rejected"] == 1 and st.values["rotor_speed_in"] == 2
    assert st.values["rotor_speed_rate_hz"] == 1.0  # two inputs over the 2 s period
    assert s.input_status(3.0).level == OK  # the next period: no new rejection


def test_an_estimate_at_rest_warns_and_is_not_a_rejection():
    est = Estimator(paper_config("paper_table2_spherical"))
    s = Session(est)
    assert s.estimate_failed(0.0, InputError("rotor_speed", 0.0, "is zero")) is None
    assert s.estimate.level == WARN and s.counts["rejected"] == 0
    reason = s.estimate_failed(30.0, RuntimeError("boom"))
    assert s.counts["rejected"] == 1 and reason.startswith("estimate: RuntimeError")


def test_a_noisy_tachometer_is_not_a_moving_rotor():
    """A speed held at 37.7 rad/s read by a tachometer with 1 rad/s of Gaussian noise at
    1 kHz for 2 s (tolerance 0.5 rad/s): the frequencies are due at most ten times, at the
    first readings, before the noise is known (eight second differences), then a 4.2-sigma
    event of the difference of two readings; by the tolerance alone they are due at 1,468 of the
    2,000 readings (a difference of two noisy readings exceeds 0.5 rad/s 72 % of the
    time).  The noise estimate is within 30 % of 1 rad/s (64 second differences: about
    +-15 % one sigma).  A noise-free
    run-up in steps of 3 mrad/s is due every 167 steps (0.501 > 0.5 > 0.498), as without
    the noise rule: 1 + floor(12000 / 167) = 72 times."""
    rng = np.random.default_rng(11)
    sched = ModalSchedule(0.5, 0.5)
    due = 0
    for k in range(2000):
        W = 37.7 + rng.normal(0.0, 1.0)
        if sched.due(W, k * S // 1000):
            sched.done(W, k * S // 1000)
            due += 1
    assert 1 <= due <= 10, due
    assert 0.7 < sched.noise() < 1.3
    sched = ModalSchedule(0.5, 0.5)
    due = []
    for k in range(12001):
        W = 0.003 * k
        if sched.due(W, k * S // 1000):
            sched.done(W, k * S // 1000)
            due.append(k)
    assert len(due) == 1 + 12000 // 167 and due[1] == 167


class _Sink:
    """A live session's sink that keeps its log lines."""

    def __init__(self):
        self.lines = []

    def publish_estimate(self, est, stamp_ns):
        pass

    def publish_modes(self, modal, stamp_ns):
        pass

    def publish_sensing(self, res):
        pass

    def publish_diagnostics(self):
        pass

    def log(self, level, text, throttle=False):
        self.lines.append((level, text))


@pytest.mark.slow
def test_a_storm_of_retunes_builds_the_newest_once():
    """50 re-tunes 5 ms apart (a storm of parameter sets, each validated by the executor in
    milliseconds) are built as one model, the newest: each build holds the interpreter the
    executor needs to answer the next set.  The settle is widened to 5 s so that the storm
    (0.25 s) falls inside it even when a loaded machine stalls the test between two
    re-tunes; without it the build thread, woken by each re-tune, builds one after another
    (all 50 here)."""
    from rotor_pendulum_ros.session.live import LiveSession

    cfg = paper_config("paper_table2_spherical")
    session = Session(Estimator(cfg))
    live = LiveSession(session, _Sink())
    live.retune_settle = (5.0, 60.0)
    storm = [Estimator(cfg) for _ in range(50)]
    live.start()
    try:
        for e in storm:
            live.retune(e)
            time.sleep(0.005)
        deadline = time.monotonic() + 60.0
        # the line is logged after the model is in use (and its worker told): wait for it
        while (live.building or session.generation == 0 or not live.sink.lines) and \
                time.monotonic() < deadline:
            time.sleep(0.01)
        assert session.generation == 1
        assert session.estimator is storm[-1]
        assert session.counts["retunes"] == 50
        assert live.sink.lines == [("info", "re-tuned model in service")]
    finally:
        live.stop()


class _Worker:
    """A modal worker that records what it is asked (no process)."""

    calls: list = []

    def start(self):
        self.calls.append(("start",))

    def prepare(self, token, config, settings, rotor_speed):
        self.calls.append(("prepare", token, rotor_speed))

    def supersede(self):
        pass

    def compute(self, *args, **kwargs):
        from rotor_pendulum_ros.core.errors import Cancelled

        raise Cancelled("not computed here")

    def shutdown(self):
        pass


@pytest.mark.slow
def test_the_worker_builds_the_speed_family_before_the_first_speed(monkeypatch):
    """At start the modal worker is asked to build the design speed's family (so that the
    run-up's first natural frequencies do not wait 0.2 s for it at their second analysis),
    and a re-tune's at the current rotor speed once it is in service."""
    from rotor_pendulum_ros import worker
    from rotor_pendulum_ros.session.live import LiveSession

    monkeypatch.setattr(worker, "ModalWorker", _Worker)
    monkeypatch.setattr(_Worker, "calls", [])
    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    session = Session(est)
    live = LiveSession(session, _Sink())
    live.retune_settle = (0.0, 0.0)
    live.start()
    try:
        assert _Worker.calls == [("start",), ("prepare", est.token, cfg.rotor_speed)]
        assert live.rotor_speed(["main_rotor"], [12.0], [], 10**9, 10**9)
        new = Estimator(cfg)
        live.retune(new)
        deadline = time.monotonic() + 60.0
        while session.estimator is not new and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _Worker.calls[2:] == [("prepare", new.token, 12.0)]
    finally:
        live.stop()


def _through_a_queue(publishers, rounds, depth, take_every, seed, rates=None):
    """Messages of ``publishers`` publishers (``rates[p]`` of them a round, default 1), each
    round's order shuffled, through a keep-last queue of ``depth`` from which 1-3 are taken
    every ``take_every`` arrivals (a node behind a burst): (sequence numbers taken, in
    order; the losses counted from each publisher's own numbers between its first and
    last taken message)."""
    rng = np.random.default_rng(seed)
    rates = rates or [1] * publishers
    seq = [0] * publishers
    queue = collections.deque(maxlen=depth)
    taken = collections.defaultdict(list)
    arrival = []

    def take_one():
        p, s = queue.popleft()
        taken[p].append(s)
        arrival.append(s)

    n = 0
    for r in range(rounds):
        for p in rng.permutation([p for p in range(publishers) for _ in range(rates[p])]):
            seq[p] += 1
            queue.append((p, seq[p]))
            n += 1
            if n % take_every == 0:
                for _ in range(min(int(rng.integers(1, 4)), len(queue))):
                    take_one()
    while queue:
        take_one()
    truth = sum(v[-1] - v[0] + 1 - len(v) for v in taken.values())
    return arrival, truth


def test_losses_of_fifty_publishers_are_counted_from_their_numbers_alone():
    """50 publishers on one topic, nothing saying which sent a message (rclpy's MessageInfo
    has no publisher identity): behind a burst (a keep-last queue of 100, two messages
    taken every three arrivals: 31 % lost) the gaps total the losses counted publisher by
    publisher (the truth, from the senders' own numbers), also with publishers at 1 and 20
    messages a round side by side;
    behind heavier losses the count stays a lower bound (what the status then says).  A
    tracker of 8 streams, first fit, counts 0 of the 1,528-1,594 of the first case."""
    from rotor_pendulum_ros.session.session import SequenceGaps

    def counted(arrival):
        gaps = SequenceGaps()
        for s in arrival:
            gaps.take(s)
        return gaps.lost

    for seed in range(3):
        arrival, truth = _through_a_queue(50, 100, 100, 3, seed)
        assert truth > 1000 and counted(arrival) == truth
        arrival, truth = _through_a_queue(10, 100, 100, 3, seed, rates=[1, 20] * 5)
        assert truth > 1000 and counted(arrival) == truth
        for take_every in (7, 20):
            arrival, truth = _through_a_queue(50, 100, 100, take_every, seed)
            assert 0 < counted(arrival) <= truth


class _Job:
    """A worker's future that is done once it has been polled ``after`` times (each poll
    waits its timeout, as a running job's does)."""

    def __init__(self, after, value=None):
        self.after, self.value, self.polls = after, value, 0

    def done(self):
        return self.polls >= self.after

    def result(self, timeout=None):
        import concurrent.futures as cf

        self.polls += 1
        if not self.done():
            time.sleep(timeout or 0.0)
            raise cf.TimeoutError
        return self.value


def test_a_request_behind_the_family_build_is_not_timed_out_by_it():
    """The modal worker's first request waits behind the family build asked at the node's
    start (``ModalWorker.prepare``): its time limit starts once that is done.  Here the
    build takes 20 polls of the request (1 s), far beyond a 0.1 s ``modal_timeout`` with
    no grace: the request is not abandoned and the worker not killed and restarted (the
    limit counted from the request's submission would), and its result comes once the
    build is done.  No process: the worker's pool is a stand-in whose futures finish
    when polled enough, so the outcome does not depend on the machine's speed."""
    from rotor_pendulum_ros.worker import ModalWorker

    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    job = _Job(20, value="modes")

    class Pool:
        def submit(self, fn, *args):
            return job

        def shutdown(self, wait=True, cancel_futures=False):
            pass

    w = ModalWorker()
    w.GRACE = 0.0
    w._pool = Pool()
    build = _Job(0)
    build.done = job.done  # the build ends as the request can start
    w._preparing = build
    assert w.compute(est.token, cfg, est.settings, cfg.rotor_speed, 0.1) == "modes"
    assert job.polls == 20


def test_a_daemonic_process_draws_its_figures_itself(monkeypatch):
    """A daemonic process (a Dask worker) cannot have children: ``background_pool`` gives
    None there (replay then draws in its own process) and starts nothing."""
    import multiprocessing

    from rotor_pendulum_ros import worker

    started = []
    monkeypatch.setattr(worker, "_pool", lambda *a, **k: started.append(a))
    monkeypatch.setattr(multiprocessing.current_process(), "daemon", True)
    assert worker.background_pool() is None and started == []


def _touch(path, fail=False):
    """A file at ``path`` holding this process's id (``run_forked``'s calls)."""
    if fail:
        raise ValueError("refused")
    with open(path, "w") as fh:
        fh.write(str(os.getpid()))


def test_forked_calls_run_beside_this_process_and_report_a_failure(tmp_path, monkeypatch):
    """``worker.run_forked`` (the figures' process draws on two cores): the first call here,
    the others in one child forked from this process, every call made once; a call that
    fails in the child is a RuntimeError here once all have ended (the others done, no
    child left to wait for); a child's buffered output comes out once (it flushes before
    its ``os._exit``), and so does this process's from before the fork; with one worker
    all are made here, in order."""
    from rotor_pendulum_ros.worker import run_forked

    paths = [tmp_path / f"{i}.txt" for i in range(3)]
    with open(tmp_path / "stdout.txt", "w") as fh:  # a buffered stdout, as a pipe's
        monkeypatch.setattr(sys, "stdout", fh)
        print("before the fork", end="")  # left in this process's buffer
        run_forked([(_touch, (paths[0],)), (_touch, (paths[1],)), (_touch, (paths[2],)),
                    (_say, ("said in the child",))], 2)
        monkeypatch.undo()
    out = (tmp_path / "stdout.txt").read_text()
    assert out.count("before the fork") == 1 and out.count("said in the child") == 1
    pids = [int(p.read_text()) for p in paths]
    assert pids[0] == os.getpid() and pids[1] == pids[2] != os.getpid()
    with pytest.raises(ChildProcessError):
        os.waitpid(pids[1], os.WNOHANG)  # the child was waited for: not left a zombie
    bad = [(_touch, (tmp_path / "a.txt",)), (_touch, (tmp_path / "b.txt", True)),
           (_touch, (tmp_path / "c.txt",))]
    with pytest.raises(RuntimeError, match="1 of 2 forked children failed"):
        run_forked(bad, 3)
    assert (tmp_path / "a.txt").exists() and (tmp_path / "c.txt").exists()
    assert not (tmp_path / "b.txt").exists()
    run_forked([(_touch, (tmp_path / "d.txt",)), (_touch, (tmp_path / "e.txt",))], 1)
    assert {int((tmp_path / f).read_text()) for f in ("d.txt", "e.txt")} == {os.getpid()}


def _say(text):
    """Print ``text`` to the process's stdout, buffered (a pipe or file: not flushed)."""
    print(text)


@pytest.mark.process
def test_the_figures_process_ends_without_losing_its_output(capfd):
    """The figures' pool skips its interpreter's teardown when it is shut down
    (``worker._exit_now``, an atexit ``os._exit``): what a job printed, left in the buffer
    of a stdout that is not a terminal, must still come out -- the quick exit has to come
    after multiprocessing's own flush of the streams (an ``os._exit`` any earlier, in the
    worker's loop or its initializer, loses it) -- and the pool ends."""
    from rotor_pendulum_ros.worker import background_pool

    pool = background_pool()
    assert pool is not None
    pool.submit(_say, "drawn in the figures' process").result()
    pool.shutdown(wait=True)
    assert "drawn in the figures' process" in capfd.readouterr().out
