"""Replay, sample bag, CDR codec: readable by independent readers, equal to the live node,
robust to truncated and foreign files."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from rotor_pendulum_ros.config import paper
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.io import cdr
from rotor_pendulum_ros.io.bag import BagReader, BagWriter
from rotor_pendulum_ros.replay import replay
from rotor_pendulum_ros.contract import offered

from helpers import ROOT, SAMPLE, domain_id, paper_config, run, short_bag  # noqa: E402
from helpers import read_bag as rosbags_read  # noqa: E402

BEST_EFFORT = offered("rotor_speed")


@pytest.mark.process
def test_sample_bag_small_readable_and_regenerable(tmp_path):
    size = sum(os.path.getsize(os.path.join(SAMPLE, f)) for f in os.listdir(SAMPLE))
    assert size < 500_000
    assert os.path.exists(os.path.join(SAMPLE, "metadata.yaml"))
    msgs = rosbags_read(SAMPLE)
    speeds = [m.velocity[0] for m in msgs["/rotor_speed"]]
    assert speeds[0] == 0.0 and speeds[-1] == pytest.approx(paper.OMEGA_360RPM)
    assert all(b >= a for a, b in zip(speeds, speeds[1:]))  # a run-up and a hold
    assert msgs["/harmonic_load"][-1].wrench.force.z == pytest.approx(500 * paper.LBF)
    # the committed script regenerates the same messages
    out = tmp_path / "regen"
    subprocess.run(
        [sys.executable, os.path.join(ROOT, "bags", "make_sample_bag.py"), str(out)],
        check=True,
        capture_output=True,
    )
    a = list(BagReader(SAMPLE).messages())
    b = list(BagReader(out).messages())
    assert [(m.log_time, m.topic, m.data) for m in a] == [(m.log_time, m.topic, m.data) for m in b]


@pytest.mark.network
def test_cdr_codec_against_rosbags_and_rclpy():
    """Our encoder's bytes are what rosbags and rclpy decode; our decoder reads bytes that
    rclpy/FastDDS produced on the wire (recorded by the node tests' recorder)."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    b = cdr.encode_joint_state(
        1_234_567_890_123, "blade_root", ["a/theta1", "b"], [1.5, -2.0], [3.0, 4.0], []
    )
    m = ts.deserialize_cdr(b, "sensor_msgs/msg/JointState")
    assert list(m.name) == ["a/theta1", "b"] and list(m.position) == [1.5, -2.0]
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (
        1234,
        567_890_123,
        "blade_root",
    )
    w = cdr.encode_wrench_stamped(5, "x", (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    mw = ts.deserialize_cdr(w, "geometry_msgs/msg/WrenchStamped")
    assert (mw.wrench.force.z, mw.wrench.torque.x) == (3.0, 4.0)
    d = cdr.encode_diagnostic_array(
        7, [{"level": 1, "name": "n", "message": "m", "values": {"k": "v"}}]
    )
    md = ts.deserialize_cdr(d, "diagnostic_msgs/msg/DiagnosticArray")
    assert md.status[0].level == 1 and md.status[0].values[0].value == "v"
    assert cdr.decode_diagnostic_array(d)["status"][0]["values"] == {"k": "v"}
    rclpy = pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    r = deserialize_message(b, JointState)
    assert list(r.velocity) == [3.0, 4.0] and r.header.frame_id == "blade_root"
    # wire bytes (a raw subscription of a real publisher)
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        n = rclpy.create_node("cdr_probe", context=ctx)
        got = []
        n.create_subscription(JointState, "probe", got.append, 10, raw=True)
        pub = n.create_publisher(JointState, "probe", 10)
        msg = JointState(name=["main_rotor", "x"], velocity=[37.7, 1.0], position=[0.5, 0.25])
        msg.header.frame_id = "hub"
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(n)
        for _ in range(200):
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.01)
            if got:
                break
        dec = cdr.decode_joint_state(got[0])
        assert dec["name"] == ["main_rotor", "x"] and dec["velocity"] == [37.7, 1.0]
        assert dec["position"] == [0.5, 0.25] and dec["frame_id"] == "hub"
        assert cdr.encode_joint_state(
            0, "hub", ["main_rotor", "x"], [0.5, 0.25], [37.7, 1.0]
        ) == bytes(got[0])
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.process
@pytest.mark.slow
def test_replay_sample_bag_outputs(tmp_path):
    p = run("replay", SAMPLE, "--out", str(tmp_path / "out"), "--json", check_rc=0)
    s = json.loads(p.stdout)
    assert s["messages_read"] == {"/rotor_speed": 3001, "/harmonic_load": 601}
    assert s["computed"] == 3600 and s["error"] is None and s["warnings"] == []
    assert s["rejections"] == {"rotor_speed(at rest)": 2}
    assert s["peak_root_loads"]["v_z"]["abs"] > 0
    for key in ("root_loads_png", "campbell_png", "csv", "bag"):
        assert os.path.exists(s["files"][key])
    out = rosbags_read(s["files"]["bag"])  # independent reader
    assert len(out["/root_loads/real"]) == 3600 and len(out["/pendulum_deflection/imag"]) == 3600
    # the node's rule (README), applied here to the bag's speed messages, at rest too:
    # recompute when Omega moved more than frequency_tolerance (0.5 rad/s) from the last
    # computation, or once it has stayed within a tenth of that for modes_hold (0.5 s of
    # stamps) at a speed other than the last computation's
    expected, last, ref = 0, None, None
    for m in rosbags_read(SAMPLE)["/rotor_speed"]:
        W, t = m.velocity[0], m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        if last is None or abs(W - last) > 0.5:
            due = True
        elif ref is None or abs(W - ref[0]) > 0.05 or t < ref[1]:
            ref, due = (W, t), False
        else:
            due = t - ref[1] >= 500_000_000 and abs(W - last) > 1e-9 * max(W, 1.0)
        if due:
            expected, last, ref = expected + 1, W, (W, t)
    assert len(out["/natural_frequencies"]) == expected
    # mcap_ros2's decoder reads it too (it parses our ros2msg schemas)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(os.path.join(s["files"]["bag"], "replay_0.mcap"), "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        first = next(r.iter_decoded_messages(topics=["/root_loads/real"]))
        assert first.decoded_message.header.frame_id == "blade_root"
    # the hold at 360 rpm with the 4/rev tip load: the node's Table 2 spherical numbers
    est = Estimator(paper_config("paper_table2_spherical")).estimate(
        paper.OMEGA_360RPM, (0, 0, 500 * paper.LBF)
    )
    last = out["/root_loads/real"][-1]
    assert last.wrench.force.z == pytest.approx(est.root_loads["v_z"].real, rel=1e-9)
    import csv

    rows = list(csv.DictReader(open(s["files"]["csv"])))
    assert len(rows) == 3600 and float(rows[-1]["rotor_speed_rad_s"]) == pytest.approx(
        paper.OMEGA_360RPM
    )
    # nanoseconds kept: every row has its own stamp; seconds counted from the first output
    stamps = [int(r["stamp_ns"]) for r in rows]
    assert len(set(stamps)) == 3600 and stamps == sorted(stamps)
    assert float(rows[0]["time_s"]) == 0.0
    assert float(rows[-1]["time_s"]) == pytest.approx((stamps[-1] - stamps[0]) * 1e-9, abs=1e-9)
    assert {"m_x_abs_N_m", "v_z_abs_N", "pendulum_theta2_abs_deg", "level"} <= set(rows[0])


@pytest.mark.network
def test_replay_equals_live_node(tmp_path):
    """The node given the bag's messages one at a time publishes what replay computes."""
    pytest.importorskip("rclpy")
    from ros_harness import Peer
    from rotor_pendulum_ros.ros.node import EstimatorNode

    bag = short_bag(tmp_path / "in")
    s = replay(
        bag, Estimator(paper_config("paper_table2_spherical")), tmp_path / "rep", plots=False
    )
    rep = rosbags_read(s.files["bag"])["/root_loads/real"]
    rep_i = rosbags_read(s.files["bag"])["/root_loads/imag"]
    peer = Peer(tmp_path / "live")
    node = EstimatorNode(
        context=peer.ctx,
        cli_args=[
            "--ros-args",
            "--params-file",
            os.path.join(ROOT, "config", "paper_table2_spherical.yaml"),
        ],
    )
    peer.add_node(node)
    try:
        from rclpy.serialization import deserialize_message
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState

        for m in BagReader(bag).messages():
            before = peer.outputs()
            speed = m.topic == "/rotor_speed"
            pub = peer.pub_speed if speed else peer.pub_load
            pub.publish(deserialize_message(m.data, JointState if speed else WrenchStamped))
            assert peer.spin_until(lambda: peer.outputs() > before, timeout=5.0)
        live = peer.received["root_loads/real"]
        live_i = peer.received["root_loads/imag"]
        assert len(live) == len(rep) == 50
        for a, b, ai, bi in zip(live, rep, live_i, rep_i):
            assert (a.header.stamp.sec, a.header.stamp.nanosec) == (
                b.header.stamp.sec,
                b.header.stamp.nanosec,
            )
            va = np.array(
                [
                    a.wrench.torque.x,
                    a.wrench.torque.y,
                    a.wrench.torque.z,
                    a.wrench.force.y,
                    a.wrench.force.z,
                    ai.wrench.force.z,
                ]
            )
            vb = np.array(
                [
                    b.wrench.torque.x,
                    b.wrench.torque.y,
                    b.wrench.torque.z,
                    b.wrench.force.y,
                    b.wrench.force.z,
                    bi.wrench.force.z,
                ]
            )
            # replay superposes unit-load solutions: equal to round-off
            np.testing.assert_allclose(va, vb, rtol=1e-9, atol=1e-9 * np.abs(vb).max())
    finally:
        node.destroy_node()
        peer.close()


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.95])
def test_truncated_bag_keeps_results_and_names_the_offset(tmp_path, fraction):
    src = os.path.join(SAMPLE, "sample_runup_0.mcap")
    data = open(src, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    p = run("replay", str(cut), "--out", str(tmp_path / "out"), "--json", "--no-plots")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["error"] and "cut.mcap" in s["error"] and "skipped" in s["error"]
    assert any("cut.mcap: bytes" in w for w in s["warnings"])
    assert 0 < s["computed"] <= 3600  # cut in the summary section: all data is there
    assert os.path.exists(os.path.join(s["files"]["bag"], "metadata.yaml"))
    assert len(rosbags_read(s["files"]["bag"])["/root_loads/real"]) == s["computed"]


@pytest.mark.process
def test_not_a_bag_exit_2(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    p = run("replay", str(junk), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "junk.mcap" in p.stderr and "not an MCAP file" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    p = run("replay", str(tmp_path / "missing"), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "missing" in p.stderr


@pytest.mark.process
@pytest.mark.slow
def test_report_tables_and_figures(tmp_path):
    p = run(
        "report", "paper_table2_spherical", "--out", str(tmp_path / "rep"), "--json", check_rc=0
    )
    files = json.loads(p.stdout)
    text = open(files["report"]).read()
    assert "Table 1" in text and "Table 2" in text and "| 1 | 40.04 | F | 40.04 | F |" in text
    for k in ("campbell", "determinant", "frequency_response"):
        assert open(files[k], "rb").read(4) == b"\x89PNG"


@pytest.mark.network
@pytest.mark.process
@pytest.mark.slow
def test_demo_main_job(tmp_path):
    """The README's main job: node on the default, sample bag over DDS, recording, replay."""
    pytest.importorskip("rclpy")
    out = tmp_path / "demo"
    p = subprocess.run(
        [sys.executable, "-m", "rotor_pendulum_ros", "demo", "--rate", "12", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id(61))),
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "node stopped with exit status 0" in p.stdout
    live = rosbags_read(out / "live_bag")
    played = rosbags_read(SAMPLE)
    # every message played is in the recording (the player records what it sends)
    for t in ("/rotor_speed", "/harmonic_load"):
        assert len(live[t]) == len(played[t]), t
    assert len(live["/root_loads/real"]) > 100
    for f in ("replay.csv", "root_loads.png", "campbell.png", "summary.json"):
        assert (out / "replay" / f).exists()
    import re

    m = re.search(
        r"(\d+) live outputs, (\d+) with a replay output of the same stamp, (\d+) of them equal",
        p.stdout,
    )
    assert m, p.stdout
    total, matched, agree = map(int, m.groups())
    assert total > 100 and matched == total
    # Each live output that differs from the replay's of its stamp was computed on another
    # interleaving of the two topics (the executor takes the two subscriptions in its own
    # order, so at 12x real time the load it holds may be some messages older than the
    # newest speed, or the speed older than the newest load): it must equal, to 1e-6, the
    # estimate of a recorded speed and a recorded load both stamped up to 12 s (of bag
    # time, 1 s at 12x) before it -- a pair of real inputs, never a mixture or garbage.
    # On a loaded machine a 0.54 s old load has been seen, and beside a second test
    # worker (pytest -n 2) a pair older than 3 s of bag time; the window is about the
    # machine, the 1e-6 is about the numbers.  The root loads are linear in the load, so
    # each candidate speed gives the one load that would fit, which must be recorded.
    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    (config_lz,) = [p.l_z.real for p in cfg.loads.point]
    speeds = sorted((_ns(mm.header.stamp), mm.velocity[0]) for mm in live["/rotor_speed"])
    loads = sorted((_ns(mm.header.stamp), mm.wrench.force.z) for mm in live["/harmonic_load"])
    replayed = {
        _ns(mm.header.stamp): _vec(mm)
        for mm in rosbags_read(out / "replay" / "bag")["/root_loads/real"]
    }
    WINDOW_NS = 12_000_000_000
    differing = set()
    last = {}
    unit = {}
    for mm in live["/root_loads/real"]:
        st, v = _ns(mm.header.stamp), _vec(mm)
        last[st] = v
        if np.max(np.abs(v - replayed[st])) <= 1e-6 * max(np.max(np.abs(replayed[st])), 1e-9):
            continue
        differing.add(st)
        # the recorded loads, and the config's point load: the node's load until the first
        # wrench reaches it (a speed may overtake the first wrench over DDS)
        lz = np.array([f for t, f in loads if st - WINDOW_NS <= t <= st] + [config_lz])
        cand = [W for t, W in speeds if st - WINDOW_NS <= t <= st and W > 0.0]

        def same(W):
            if W not in unit:
                r = est.estimate(W, (0, 0, 1.0)).root_loads
                unit[W] = np.array([r[k].real for k in ("m_x", "m_y", "m_z", "v_y", "v_z")])
            r1 = unit[W]
            f = float(v @ r1 / (r1 @ r1))  # the load that fits best at this speed
            fits = np.max(np.abs(f * r1 - v)) <= 1e-6 * np.max(np.abs(f * r1))
            return fits and lz.size and np.min(np.abs(lz - f)) <= 1e-6 * max(abs(f), 1.0)

        assert any(
            same(W) for W in cand
        ), f"live output at {st} ns matches no recent input pair"
    # the demo's own count: the last output of each stamp (several share the newest stamp
    # when older speeds arrive after a load)
    assert (
        sum(
            1
            for st in last
            if np.max(np.abs(last[st] - replayed[st]))
            > 1e-6 * max(np.max(np.abs(replayed[st])), 1e-9)
        )
        == matched - agree
    )


def _vec(m):
    w = m.wrench
    return np.array([w.torque.x, w.torque.y, w.torque.z, w.force.y, w.force.z])


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_replay_of_a_bag_whose_inputs_are_all_rejected(tmp_path):
    """Negative rotor speeds and wrenches before any valid speed: nothing to compute, every
    input counted as rejected with its reason, and an empty but valid output bag."""
    with BagWriter(tmp_path / "in", name="bad") as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", BEST_EFFORT)
        w.add_topic("/harmonic_load", "geometry_msgs/msg/WrenchStamped", BEST_EFFORT)
        for k in range(5):
            t = 1_000_000_000 + k * 10_000_000
            w.write(
                "/rotor_speed", cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [-1.0 - k]), t
            )
            if k < 2:
                w.write(
                    "/harmonic_load", cdr.encode_wrench_stamped(t + 1, "", (0.0, 0.0, 1.0)), t + 1
                )
    s = replay(
        tmp_path / "in",
        Estimator(paper_config("paper_table2_spherical")),
        tmp_path / "out",
        plots=False,
    )
    assert s.computed == 0 and s.rejected == 7 and s.error is None
    assert set(s.rejections) == {"rotor_speed", "harmonic_load"}
    out = rosbags_read(s.files["bag"])
    assert not out.get("/root_loads/real")
    assert open(s.files["csv"]).read().count("\n") == 1  # the header only


@pytest.mark.slow
def test_parallel_replay_equals_in_process(tmp_path):
    """The natural frequencies computed in the worker process (worker.ModalChain) give the same
    outputs as in-process: the CSV byte for byte, the bag message for message, the
    frequencies to 1e-12 relative (the worker's BLAS runs single-threaded, the test
    process's may not: sums reordered, roundoff at 1e-15 relative, nothing else)."""
    outs = {}
    for par in (False, True):
        s = replay(SAMPLE, Estimator(paper_config("paper_table2_spherical")), tmp_path / str(par),
                   plots=False, parallel=par)
        outs[par] = (open(s.files["csv"]).read(), rosbags_read(s.files["bag"]))
    assert outs[False][0] == outs[True][0]
    a, b = outs[False][1], outs[True][1]
    assert set(a) == set(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
    for ma, mb in zip(a["/natural_frequencies"], b["/natural_frequencies"]):
        assert list(ma.name) == list(mb.name)
        assert np.allclose(ma.velocity, mb.velocity, rtol=1e-12, atol=0)


@pytest.mark.process
@pytest.mark.network
def test_a_killed_demo_stops_its_node(tmp_path):
    """SIGKILL to the demo once its node is up (no finally runs): the node, in a session of
    its own that no terminal's Ctrl-C reaches, is told by the kernel (its parent-death
    signal, SIGINT) and exits; without that signal it outlives the demo."""
    pytest.importorskip("rclpy")
    import signal
    import time

    out = tmp_path / "demo"
    p = subprocess.Popen(
        [sys.executable, "-m", "rotor_pendulum_ros", "demo", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id(62))),
    )
    try:
        line = p.stdout.readline()  # "node started (pid N, ..."
        assert line.startswith("node started (pid "), line
        pid = int(line.split("pid ", 1)[1].split(",")[0])
    finally:
        p.kill()
        p.wait()

    def alive():
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().split()[2] != "Z"
        except FileNotFoundError:
            return False

    t_end = time.monotonic() + 60.0
    while alive() and time.monotonic() < t_end:
        time.sleep(0.1)
    if alive():
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the node outlived its killed demo by 60 s")


def test_campbell_draws_the_replays_own_natural_frequencies(tmp_path, monkeypatch):
    """The run-up's campbell.png is drawn from the natural frequencies the replay computed
    (no fan diagram made for it: making one raises here); a bag held at one speed has too
    few of them (fewer than CAMPBELL_MIN_SPEEDS distinct speeds) and gets its fan made,
    once.  The record of them stays bounded: 1,000 analyses keep at most 512, thinned
    evenly."""
    import rotor_pendulum_ros.core.fan as fan_module
    from rotor_pendulum_ros.core.modes import Mode, ModalResult
    from rotor_pendulum_ros.replay.writers import ModalRecord

    real = fan_module.fan_diagram
    calls = []

    def refuse(*a, **k):
        raise AssertionError("a fan diagram was made")

    monkeypatch.setattr(fan_module, "fan_diagram", refuse)
    est = Estimator(paper_config(paper.DEFAULT_CASE))
    s = replay(SAMPLE, est, tmp_path / "runup", parallel=False)  # drawn here, patched
    assert os.path.getsize(s.files["campbell_png"]) > 10_000

    def counted(*a, **k):
        calls.append(a[2])
        return real(*a, **k)

    monkeypatch.setattr(fan_module, "fan_diagram", counted)
    steady = tmp_path / "steady"
    with BagWriter(str(steady), name="steady") as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", offered("rotor_speed"))
        w.add_topic("/harmonic_load", "geometry_msgs/msg/WrenchStamped", offered("rotor_speed"))
        for k in range(20):
            t = 1_000_000_000 + k * 10_000_000
            w.write("/rotor_speed", cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [30.0]),
                    t)
            w.write("/harmonic_load", cdr.encode_wrench_stamped(
                t + 1, "", (0.0, 0.0, 2000.0), (0.0, 0.0, 0.0)), t + 1)
    s = replay(str(steady), Estimator(paper_config(paper.DEFAULT_CASE)), tmp_path / "out",
               parallel=False)
    assert len(calls) == 1 and os.path.exists(s.files["campbell_png"])
    record = ModalRecord()
    mode = Mode(10.0, 0.0, "F", False, {}, {}, np.zeros(0), np.zeros((0, 10)))
    for i in range(1000):
        record.add(ModalResult(float(i), 100.0, [mode], {}))
    speeds = np.unique(record.points()[0])
    assert 256 <= speeds.size <= 512 and speeds[0] == 0.0
    assert np.ptp(np.diff(speeds)) == 0.0  # evenly thinned


def test_the_root_loads_figure_shows_the_resonances_not_the_floor(tmp_path, monkeypatch):
    """root_loads.png: the rotor speed, the three moments together, the two shears
    together; a panel's log axis runs from REPLAY_DECADES below its peak (loads near rest
    fall to the 1e-12 floor: 18 decades to it left the resonances' peaks a sliver), with
    every load's line and its name in the legend."""
    from rotor_pendulum_ros import plots

    seen = {}

    def keep(fig, path, plt, **kw):
        seen["axes"] = [
            (ax.get_yscale(), ax.get_ylim(), [ln.get_label() for ln in ax.get_lines()])
            for ax in fig.axes
        ]
        plt.close(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    t = np.linspace(0.0, 30.0, 300)
    mags = np.outer(np.linspace(0.0, 1.0, 300) ** 8, [1e2, 5e5, 4e5, 1e5, 3e5])
    plots.replay_plot(t, 1.2 * t, mags, str(tmp_path / "r.png"))
    axes = seen["axes"]
    assert len(axes) == 3 and axes[0][0] == "linear"
    for (scale, (lo, hi), labels), peak, names in zip(
        axes[1:], (5e5, 3e5), (("m_x", "m_z", "m_y"), ("v_y", "v_z"))
    ):
        assert scale == "log"
        assert lo == pytest.approx(peak * 10.0 ** -plots.REPLAY_DECADES) and hi > peak
        assert [lab.split()[0] for lab in labels] == list(names)


@pytest.mark.process
def test_figures_drawn_in_their_own_process_are_the_ones_drawn_here(tmp_path, monkeypatch):
    """With two cores the figures are drawn in a process of their own that imported
    matplotlib while the replay ran (``parallel="auto"``): the three PNGs are byte for byte
    those drawn in the replay's process (``parallel=False``; Agg is deterministic and its
    PNGs carry no time), each written once through ``io.safe.create``.  A replay that
    stops (its time limit, before the figures) ends that process too: no child is left."""
    import multiprocessing

    from rotor_pendulum_ros.replay import run as run_module
    from rotor_pendulum_ros.replay.errors import ReplayError

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    pools = []
    real = run_module._drawer

    def recorded():
        pools.append(real())
        return pools[-1]

    monkeypatch.setattr(run_module, "_drawer", recorded)
    outs = {}
    for par in ("auto", False):
        s = replay(SAMPLE, Estimator(paper_config(paper.DEFAULT_CASE)), tmp_path / str(par),
                   parallel=par)
        outs[par] = {k: open(s.files[k], "rb").read()
                     for k in ("root_loads_png", "campbell_png", "hub_loads_png")}
    assert len(pools) == 1 and pools[0] is not None
    for key, data in outs[False].items():
        assert outs["auto"][key] == data, key
    assert multiprocessing.active_children() == []
    with pytest.raises(ReplayError, match="time limit"):
        replay(SAMPLE, Estimator(paper_config(paper.DEFAULT_CASE)), tmp_path / "stopped",
               time_limit=1e-6)
    assert len(pools) == 2 and pools[1] is not None
    assert multiprocessing.active_children() == []
    assert not os.path.exists(tmp_path / "stopped" / "root_loads.png")
