"""Resource failures are one line: replay and reindex under a file-size limit (what a full
disk does to a write, RLIMIT_FSIZE in the test's child) exit 2 with one line, and leave
what they wrote marked partial (replay) or nothing half made (reindex), so that the next
run is not blocked."""

import json
import os
import resource
import shutil
import subprocess
import sys

import pytest

from rotor_pendulum_ros.io.safe import MANIFEST

from helpers import ROOT, SAMPLE

LIMIT = 64 * 1024  # bytes a child may write to one file


def _limited(*args):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))

    return subprocess.run(
        [sys.executable, "-m", "rotor_pendulum_ros", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300, preexec_fn=limit,
    )


@pytest.mark.process
def test_replay_under_a_file_size_limit_is_one_line_and_marks_its_outputs_partial(tmp_path):
    out = tmp_path / "out"
    p = _limited("replay", SAMPLE, "--out", str(out), "--no-plots")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "partial" in lines[0] and "--force" in lines[0]
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["files"]["replay.csv"] == "partial"
    # the next run, given room, replaces the partial outputs with --force
    from helpers import run

    p = run("replay", SAMPLE, "--out", str(out), "--no-plots", "--force")
    assert p.returncode == 0, p.stderr
    assert isinstance(json.loads((out / MANIFEST).read_text())["files"]["replay.csv"], dict)


@pytest.mark.process
def test_reindex_under_a_file_size_limit_is_one_line_and_leaves_nothing_half_made(tmp_path):
    bag = tmp_path / "bag"
    shutil.copytree(SAMPLE, bag)
    os.remove(bag / "metadata.yaml")
    mcap = bag / "sample_runup_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) - 100])  # cut: reindex recovers it into a new file
    p = _limited("reindex", str(bag))
    before = sorted(os.listdir(bag))
    if p.returncode == 0:  # the recovered file fitted the limit: nothing to show here
        pytest.skip("the recovered file fits the limit")
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr, p.stderr
    assert not [f for f in before if f.endswith(".recovered.mcap")], before
    from helpers import run

    p = run("reindex", str(bag))  # not blocked by anything the failed run left
    assert p.returncode == 0, p.stderr


@pytest.mark.network
@pytest.mark.process
@pytest.mark.slow
def test_the_node_says_when_its_recording_stops(tmp_path):
    """The node recording under a file-size limit: when a write fails the ``node`` status
    turns ERROR naming the recording, the estimates go on, and it exits 0 on SIGINT with
    the recording closed as far as it got."""
    pytest.importorskip("rclpy")
    import signal

    from ros_harness import Peer, domain_id

    peer = Peer(tmp_path / "peer_bag", discovery="LOCALHOST", offset=83)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id(83)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (16 * 1024, 16 * 1024))

    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_pendulum_ros.ros.entry", "--ros-args", "-p",
         f"record_path:={tmp_path / 'node_bag'}", "-p", "diagnostics_period:=0.2"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
        preexec_fn=limit,
    )
    try:
        assert peer.spin_until(lambda: peer.node.count_subscribers("rotor_speed") >= 2, 60)
        k = 0

        def stopped():
            return any(lv == 2 and "recording stopped" in msg
                       for lv, msg, _ in peer.statuses(": node"))

        while not stopped() and k < 20_000:  # 16 KiB hold a few hundred messages
            assert proc.poll() is None
            peer.speed(30.0 + (k % 100) * 0.01)
            peer.load(l_z=1000.0)
            k += 1
            peer.spin(0.002)
        assert stopped(), f"{k} inputs sent, no word of the recording"
        n = peer.outputs()
        peer.speed(31.0)
        assert peer.spin_until(lambda: peer.outputs() > n, 30)  # the estimates go on
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        peer.close()
    assert proc.returncode == 0, err.decode()[-2000:]
    assert "recording closed" in err.decode() and "incomplete" in err.decode()


SHRINKING = """
import os, sys
from rotor_pendulum_ros.core.errors import RotorPendulumError
from rotor_pendulum_ros.io.bag import BagReader
path = sys.argv[1]
(mcap,) = [os.path.join(path, f) for f in os.listdir(path) if f.endswith(".mcap")]
r = BagReader(path)
r.scan()  # sizes and chunks known ...
os.truncate(mcap, os.path.getsize(mcap) // 3)  # ... then the file shrinks under the reader
n = 0
try:
    for m in r.messages():
        n += 1
except RotorPendulumError as exc:
    print("refused:", exc)
    sys.exit(2)
print("read", n, "skipped", len(r.skipped))
"""


@pytest.mark.process
def test_a_file_that_shrinks_while_read_is_a_clear_error_not_a_crash(tmp_path):
    """The reader reads by pread, not through a memory map: a file cut while it is read is
    a one-line error or damage read past, never SIGBUS."""
    bag = tmp_path / "bag"
    shutil.copytree(SAMPLE, bag)
    p = subprocess.run([sys.executable, "-c", SHRINKING, str(bag)], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert p.returncode in (0, 2), (p.returncode, p.stderr[-500:])
    assert "Traceback" not in p.stderr, p.stderr


def _absorbers(n):
    """The paper's Table 2 spherical case with its pendulum split into ``n`` equal ones
    spread over the outer 80 % of the span (the same total mass)."""
    from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper

    p = flat_parameters(paper.cases()["paper_table2_spherical"])
    base = {k.split(".")[-1]: v for k, v in p.items() if k.startswith("absorbers.pendulum.")}
    for k in [k for k in p if k.startswith("absorbers.")]:
        del p[k]
    R = p["blade.span"]
    names = [f"p{i}" for i in range(n)]
    p["absorbers.names"] = names
    for i, name in enumerate(names):
        for key, v in base.items():
            p[f"absorbers.{name}.{key}"] = v
        p[f"absorbers.{name}.station"] = round(0.2 * R + 0.8 * R * (i + 0.5) / n, 4)
        p[f"absorbers.{name}.mass"] = base["mass"] / n
    return config_from_parameters(p)


@pytest.mark.slow
def test_natural_frequencies_of_many_absorbers_stay_within_the_march_budget():
    """Sixteen spherical pendulums (37 unknowns): the counted search's determinant and the
    mode shapes are taken in chunks of BladeSystem.MARCH_BYTES, so numpy's peak allocation
    (tracemalloc) stays below two chunks' worth -- one chunk's march and what is kept of
    the others.  Whole batches took 617 MB here (and 3.9 GB with 32 pendulums, 9 GB and
    more with the 64 the rules allow)."""
    import tracemalloc

    from rotor_pendulum_ros.core import BladeSystem, system_for
    from rotor_pendulum_ros.core.modes import modal_analysis

    cfg = _absorbers(16)
    s = system_for(cfg, cfg.rotor_speed, cfg.max_frequency)
    tracemalloc.start()
    try:
        res = modal_analysis(s, cfg.max_frequency)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(res.modes) > 16  # every pendulum has its modes in the band
    assert peak < 2 * BladeSystem.MARCH_BYTES, f"peak {peak / 1e6:.0f} MB"
