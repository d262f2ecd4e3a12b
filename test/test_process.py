"""The node as a process, the way ``ros2 run`` starts it: a signal at any moment of its
start exits 0 without a traceback; a second node of the same fully qualified name on the
graph refuses to run (exit 3) while the first goes on; a refused configuration is one
FATAL line and exit 2."""

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.network  # every test here talks over DDS

pytest.importorskip("rclpy")
from ros_harness import domain_id  # noqa: E402

from helpers import CONFIG_DIR  # noqa: E402

ENTRY = [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"]


def _env(offset):
    return dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain_id(offset)),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
    )


def _start(tmp_path, tag, offset, *ros_args):
    err = open(tmp_path / f"{tag}.err", "w+")
    proc = subprocess.Popen(
        ENTRY + ["--ros-args", *ros_args],
        env=_env(offset),
        stdout=subprocess.DEVNULL,
        stderr=err,
        start_new_session=True,
    )
    return proc, err


def _text(err):
    err.flush()
    with open(err.name) as fh:
        return fh.read()


def _wait_for(err, text, timeout):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if text in _text(err):
            return True
        time.sleep(0.05)
    return False


def _handlers_installed(pid):
    """The process catches SIGTERM (``/proc/<pid>/status`` SigCgt): the entry point's
    handlers are in place (the interpreter itself catches only SIGINT)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        pass
    return False


# Times after the entry point's handlers are in place (the first thing it does, before
# rclpy, numpy or the node are imported) at which the signal comes: at once, while the
# interpreter imports rclpy and numpy, while the node builds its model and spawns the
# modal worker, and once it spins.  Counted from that event, not from the process start:
# the interpreter's own start, before any line of ours runs, takes from 30 ms to a second
# by the machine's load, and is the one window no Python program can cover.
DELAYS = [
    (signal.SIGINT, 0.0),
    (signal.SIGTERM, 0.05),
    (signal.SIGINT, 0.2),
    (signal.SIGTERM, 0.4),
    (signal.SIGINT, 0.7),
    (signal.SIGTERM, 1.0),
    (signal.SIGINT, 1.5),
    (signal.SIGTERM, 3.0),
]


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("sig,delay", DELAYS, ids=[f"{s.name}@{d}s" for s, d in DELAYS])
def test_a_signal_at_any_moment_of_the_start_exits_0(tmp_path, sig, delay):
    """Sent to the process group as a terminal's Ctrl-C is (the modal worker included)."""
    proc, err = _start(tmp_path, "node", 60, "-p", f"record_path:={tmp_path / 'bag'}")
    while not _handlers_installed(proc.pid):
        assert proc.poll() is None, _text(err)
        time.sleep(0.002)
    time.sleep(delay)
    os.killpg(proc.pid, sig)
    try:
        rc = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"{sig.name} at {delay} s was swallowed: the node is still running")
    text = _text(err)
    assert rc == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    if (tmp_path / "bag").exists():  # a recording begun is a finished file
        from helpers import read_bag

        read_bag(tmp_path / "bag")


@pytest.mark.slow
def test_a_second_node_of_the_same_name_refuses_to_run(tmp_path):
    first, err1 = _start(tmp_path, "first", 61)
    second = None
    try:
        assert _wait_for(err1, "topics:", 30), _text(err1)
        time.sleep(6.0)  # the first is past its own check (DUPLICATE_WINDOW, 5 s)
        second, err2 = _start(tmp_path, "second", 61)
        rc = second.wait(timeout=30)
        text = _text(err2)
        assert rc == 3, text
        assert "another node named /rotor_vibration_estimator is on the graph" in text
        assert "FATAL" in text and "Traceback" not in text
        assert first.poll() is None  # the first goes on
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                p.wait(timeout=30)
    assert first.returncode == 0


@pytest.mark.process
def test_a_refused_configuration_is_one_fatal_line_and_exit_2(tmp_path):
    p = subprocess.run(
        ENTRY
        + [
            "--ros-args",
            "--params-file",
            os.path.join(CONFIG_DIR, "paper_table2_blade.yaml"),
            "-p",
            "blade.hub_ofset:=0.1",
        ],
        env=_env(62),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "FATAL" in lines[0] and "blade.hub_ofset" in lines[0], p.stderr


def _children(pid):
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{d}/cmdline", "rb") as fh:
                    cmd = fh.read()
            except (OSError, ValueError, IndexError):
                continue
            if ppid == pid and b"spawn_main" in cmd:
                out.append(int(d))
    return out


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_killed_node_leaves_no_worker_behind(tmp_path):
    """The modal worker ignores signals in a session of its own (so a Ctrl-C never reaches
    it); when the node is SIGKILLed it must still end, not linger as an orphan."""
    proc, err = _start(tmp_path, "node", 63)
    try:
        assert _wait_for(err, "topics:", 30), _text(err)
        t_end = time.monotonic() + 20
        while not _children(proc.pid) and time.monotonic() < t_end:
            time.sleep(0.1)
        workers = _children(proc.pid)
        assert workers
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    t_end = time.monotonic() + 5
    while any(os.path.exists(f"/proc/{w}") for w in workers) and time.monotonic() < t_end:
        time.sleep(0.1)
    alive = [w for w in workers if os.path.exists(f"/proc/{w}")]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, "the worker outlived its node"


REPLAY_FOREVER = """
import sys
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.config import default_config
from rotor_pendulum_ros.replay import replay
est = Estimator(default_config())
k = 0
while True:  # replays of the sample bag, the natural frequencies in the worker process
    k += 1
    print("replay", k, flush=True)
    replay(sys.argv[1], est, f"{sys.argv[2]}/{k}", plots=False, parallel=True)
"""


@pytest.mark.process
@pytest.mark.slow
def test_a_killed_replay_leaves_no_worker_behind(tmp_path):
    """replay's worker process (and multiprocessing's resource tracker) end when the replay
    is SIGKILLed, not linger as orphans."""
    from helpers import SAMPLE

    proc = subprocess.Popen(
        [sys.executable, "-c", REPLAY_FOREVER, SAMPLE, str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    # Poll: a replay's worker lives only while that replay runs, so a look only between
    # replays (as this test once did, blocked on the child's stdout) can miss every one.
    try:
        workers = []
        t_give_up = time.monotonic() + 300  # many replays even on a loaded machine
        while not workers and time.monotonic() < t_give_up:
            assert proc.poll() is None, "the replay loop ended"
            workers = _children(proc.pid)
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    assert workers, "no worker seen in 300 s of replays"
    t_end = time.monotonic() + 10  # the orphan watch looks every 0.5 s
    while any(os.path.exists(f"/proc/{w}") for w in workers) and time.monotonic() < t_end:
        time.sleep(0.1)
    alive = [w for w in workers if os.path.exists(f"/proc/{w}")]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, "the worker outlived its replay"


@pytest.mark.process
@pytest.mark.parametrize(
    "case",
    ["number_for_a_string_in_a_file", "number_for_a_string_on_the_command_line",
     "missing_params_file", "params_file_not_yaml"],
)
def test_every_refused_start_is_one_fatal_line_and_exit_2(tmp_path, case):
    """A number for a string parameter (``frame_id: 12``; ``-p rotor_joint:=3``), a params
    file that is missing or not YAML: the one FATAL line naming the key or the file, exit
    status 2 -- never a crash at the first input or rcl's traceback."""
    good = os.path.join(CONFIG_DIR, "paper_table2_blade.yaml")
    if case == "number_for_a_string_in_a_file":
        f = tmp_path / "p.yaml"
        text = open(good).read()
        f.write_text(text.replace("ros__parameters:", "ros__parameters:\n    frame_id: 12", 1))
        args, key = ["--params-file", str(f)], "frame_id"
    elif case == "number_for_a_string_on_the_command_line":
        args, key = ["--params-file", good, "-p", "rotor_joint:=3"], "rotor_joint"
    elif case == "missing_params_file":
        args, key = ["--params-file", str(tmp_path / "nowhere.yaml")], "nowhere.yaml"
    else:
        f = tmp_path / "bad.yaml"
        f.write_text("{[: not yaml\n")
        args, key = ["--params-file", str(f)], "bad.yaml"
    p = subprocess.run(ENTRY + ["--ros-args", *args], env=_env(64), capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "FATAL" in lines[0] and key in lines[0], p.stderr
