"""The node with several blade orders (``harmonic_orders``) and its hub loads, in one
process (launch-free), against the core's single-order estimators and the time-domain
blade sum of ``test_hub`` (not the node's own code path)."""

import dataclasses
import os

import numpy as np
import pytest

from ros_harness import RELIABLE, SENSOR, Peer, complex_root, read_bag, rclpy  # noqa: F401

from geometry_msgs.msg import WrenchStamped

from rotor_pendulum_ros.config import load_config
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.ros.messages import time_msg
from rotor_pendulum_ros.ros.node import EstimatorNode

from helpers import NAMES, CONFIG_DIR
from helpers import time_domain_hub

pytestmark = pytest.mark.network  # every test here talks over DDS

CONFIG = os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml")
LOADS = {4: (10.0, 200.0, 2000.0), 3: (0.0, 300.0 + 150j, 0.0), 5: (20j, 0.0, 800.0)}
TOPICS = [
    "root_loads/order_3/real",
    "root_loads/order_3/imag",
    "root_loads/order_5/real",
    "root_loads/order_5/imag",
    "hub_loads/real",
    "hub_loads/imag",
]


def _ns(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


@pytest.fixture
def node_with_orders(tmp_path):
    peer = Peer(tmp_path / "peer_bag")
    args = [
        "--ros-args",
        "--params-file",
        CONFIG,
        "-p",
        "harmonic_orders:=[3,5]",
        "-p",
        "blade.hub_offset:=0.3",
        "-p",
        f"record_path:={tmp_path / 'node_bag'}",
    ]
    node = EstimatorNode(context=peer.ctx, cli_args=args)
    peer.add_node(node)
    got = {t: [] for t in TOPICS}
    for t in TOPICS:
        peer.node.create_subscription(WrenchStamped, t, got[t].append, RELIABLE)
    pubs = {
        k: (
            peer.node.create_publisher(WrenchStamped, f"harmonic_load/order_{k}", SENSOR),
            peer.node.create_publisher(
                WrenchStamped, f"harmonic_load/order_{k}/quadrature", SENSOR
            ),
        )
        for k in (3, 5)
    }
    pubs[4] = (peer.pub_load, peer.pub_quad)
    yield peer, node, got, pubs
    if node.handle is not None:  # (the test may have destroyed it to read its recording)
        node.destroy_node()
    peer.close()


def _send(peer, pubs, k, load):
    q, ly, lz = (complex(v) for v in load)
    for pub, part in zip(pubs[k], (np.real, np.imag)):
        m = WrenchStamped()
        m.header.stamp = time_msg(peer.next_stamp())
        m.wrench.torque.x, m.wrench.force.y, m.wrench.force.z = map(
            float, (part(q), part(ly), part(lz))
        )
        pub.publish(m)
        peer.spin(0.02)


def test_node_publishes_every_order_and_the_hub_loads(node_with_orders, tmp_path):
    peer, node, got, pubs = node_with_orders
    W = 35.0
    peer.speed(W)
    peer.spin(0.1)
    for k, load in LOADS.items():
        _send(peer, pubs, k, load)
    want = peer._stamp

    def done():
        return all(any(_ns(m) == want for m in got[t]) for t in TOPICS)

    assert peer.spin_until(done, timeout=20.0), {t: len(v) for t, v in got.items()}
    newest = {t: [m for m in got[t] if _ns(m) == want][-1] for t in TOPICS}
    cfg = load_config(CONFIG)
    cfg.blade = dataclasses.replace(cfg.blade, hub_offset=0.3)
    roots = {}
    for k, load in LOADS.items():
        roots[k] = Estimator(dataclasses.replace(cfg, harmonic=k)).estimate(W, load).root_loads
    for k in (3, 5):
        r = complex_root(
            newest[f"root_loads/order_{k}/real"], newest[f"root_loads/order_{k}/imag"]
        )
        for nm in NAMES:  # the node adapts the core: the single-order estimator's numbers
            assert r[nm] == roots[k][nm]
    assert peer.output_for_newest() == roots[4]
    ((f, m),) = time_domain_hub(roots, 4, 0.3, [4]).values()
    hr, hi = newest["hub_loads/real"], newest["hub_loads/imag"]
    assert hr.header.frame_id == "hub"
    hf = np.array(
        [complex(getattr(hr.wrench.force, a), getattr(hi.wrench.force, a)) for a in "xyz"]
    )
    hm = np.array(
        [complex(getattr(hr.wrench.torque, a), getattr(hi.wrench.torque, a)) for a in "xyz"]
    )
    scale = max(abs(v) for r in roots.values() for v in r.values())
    # round-off of the 256-sample blade sum relative to the largest root load
    assert np.abs(hf - f).max() / scale < 1e-12 and np.abs(hm - m).max() / scale < 1e-12
    # a re-tune to orders the hub topics do not carry is taken (the topics, made at start,
    # keep their orders: the plain hub topic stays 4/rev; 8/rev has none and is logged)
    from ros_harness import set_parameter

    assert set_parameter(peer, "excitation.harmonic", 9).successful
    assert sorted(t for t in node.pubs if t.startswith("hub_loads")) == [
        "hub_loads/imag",
        "hub_loads/real",
    ]
    node.destroy_node()
    bag = read_bag(tmp_path / "node_bag")
    assert "/hub_loads/real" in bag and "/harmonic_load/order_3" in bag
    assert "/root_loads/order_5/imag" in bag


def _sensing_run(tmp_path, length_factor, noise):
    """The node on the paper's Table 2 case; measured root loads at 200 Hz (stamps in the
    past, so that none leads the clock) from the forward model of a tip load at 4/rev on a
    blade whose pendulum is ``length_factor`` x the configured one, with ``noise`` x their
    amplitude of Gaussian noise, and the rotor speed with its position at 100 Hz."""
    import math
    import time as _time

    from rotor_pendulum_ros.core import BladeSystem
    from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
    from rotor_pendulum_ros.core.response import forced_response
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401

    peer = Peer(tmp_path / "peer_bag")
    node = EstimatorNode(context=peer.ctx, cli_args=["--ros-args", "--params-file", CONFIG])
    peer.add_node(node)
    got = {"re": [], "im": []}
    peer.node.create_subscription(WrenchStamped, "estimated_load/real", got["re"].append, RELIABLE)
    peer.node.create_subscription(WrenchStamped, "estimated_load/imag", got["im"].append, RELIABLE)
    pub = peer.node.create_publisher(WrenchStamped, "measured_root_loads", SENSOR)
    cfg = load_config(CONFIG)
    (a,) = cfg.absorbers
    a = dataclasses.replace(a, length=a.length * length_factor)
    W, R = cfg.rotor_speed, cfg.blade.span
    load = {"q": 40.0 + 10j, "l_y": 250.0 - 80j, "l_z": 2000.0 + 300j}
    # the model as the node's sensor builds it (core.sensing), the load at its station
    s = BladeSystem(cfg.blade, [a], W, cfg.max_frequency, extra_stations=[R])
    r = forced_response(s, LoadCase([PointLoad(R, span=R, **load)]), [4 * W])
    ph = {k: complex(v[0]) for k, v in r.root_loads.items()}
    rng = np.random.default_rng(11)
    t0 = _time.time_ns() - 3_000_000_000
    try:
        counts = node.session.counts
        sent = 0
        for i in range(300):  # 1.5 s of stamps: 9 revolutions
            ns = t0 + i * 5_000_000
            psi = W * (ns - t0) * 1e-9
            if i % 2 == 0:
                js = JointState()
                js.header.stamp = time_msg(ns)
                js.name, js.velocity = ["main_rotor"], [W]
                js.position = [math.fmod(psi, 2 * math.pi)]
                peer.pub_speed.publish(js)
                assert peer.spin_until(lambda: counts["rotor_speed_in"] > i // 2)
            m = WrenchStamped()
            m.header.stamp = time_msg(ns + 1)
            val = {k: (v * np.exp(4j * psi)).real + noise * abs(v) * rng.standard_normal()
                   for k, v in ph.items()}
            m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (
                val["m_x"], val["m_y"], val["m_z"])
            m.wrench.force.y, m.wrench.force.z = val["v_y"], val["v_z"]
            pub.publish(m)
            sent += 1
            # every sample taken before the next is sent (a test of the model, not of the
            # middleware's queue: best-effort samples sent faster than taken may drop)
            assert peer.spin_until(lambda: counts["measured_in"] >= sent)
        assert peer.spin_until(lambda: got["re"] and got["im"], timeout=60.0)
        peer.spin_until(lambda: peer.statuses(": sensing"), timeout=5.0)
        return load, got, peer.statuses(": sensing")
    finally:
        node.destroy_node()
        peer.close()


@pytest.mark.slow
def test_node_identifies_the_load_from_measured_root_loads(tmp_path):
    """Noise-free measurements: the published estimated_load is the tip load (1e-6: the
    demodulation's round-off over the window; DDS may drop a few best-effort samples)."""
    load, got, _ = _sensing_run(tmp_path, 1.0, 0.0)
    re, im = got["re"][-1], got["im"][-1]
    est = {"q": complex(re.wrench.torque.x, im.wrench.torque.x),
           "l_y": complex(re.wrench.force.y, im.wrench.force.y),
           "l_z": complex(re.wrench.force.z, im.wrench.force.z)}
    for k, v in load.items():
        assert abs(est[k] - v) < 1e-6 * abs(load["l_z"]), (k, est[k], v)


def test_node_warns_when_the_pendulum_is_longer_than_configured(tmp_path):
    """Measurements of a blade whose pendulum is 10 % longer, 0.5 % noise: the sensing
    status turns WARN with the chi-square p-value (p about 1e-16 here, far below 0.01)."""
    _, _, statuses = _sensing_run(tmp_path, 1.1, 0.005)
    assert statuses and statuses[-1][0] == 1, statuses[-1:]
    assert "inconsistent" in statuses[-1][1] and float(statuses[-1][2]["p_value"]) < 0.01


@pytest.mark.slow
def test_every_sample_of_a_200_hz_stream_is_taken_and_consistent(tmp_path):
    """Noise-free root-load samples of the configured model at 200 Hz in real time (not
    paced by the node), the rotor speed with its position at 100 Hz, for 6 s: the node
    takes every sample its peer sent (a queue of 1,000 for them: 5 s through any pause) and
    every sensing status is consistent (the node took 100-963 of 1,200 and warned
    "inconsistent" in 15 of 38 statuses).  Counts what arrived; the pacing only sets the
    rate."""
    import math
    import time as _time

    from sensor_msgs.msg import JointState

    peer = Peer(tmp_path / "peer_bag")
    node = EstimatorNode(context=peer.ctx, cli_args=["--ros-args", "--params-file", CONFIG])
    peer.add_node(node)
    pub = peer.node.create_publisher(WrenchStamped, "measured_root_loads", SENSOR)
    cfg = load_config(CONFIG)
    W = cfg.rotor_speed
    est = Estimator(cfg)
    ph = est.estimate(W, (40.0 + 10j, 250.0 - 80j, 2000.0 + 300j)).root_loads
    counts = node.session.counts
    try:
        assert peer.spin_until(lambda: pub.get_subscription_count() > 0)
        t0 = _time.time_ns() - 2_000_000_000
        start = _time.monotonic()
        n = 1200
        for i in range(n):
            ns = t0 + i * 5_000_000
            psi = W * (ns - t0) * 1e-9
            if i % 2 == 0:
                js = JointState()
                js.header.stamp = time_msg(ns)
                js.name, js.velocity = ["main_rotor"], [W]
                js.position = [math.fmod(psi, 2 * math.pi)]
                peer.pub_speed.publish(js)
            m = WrenchStamped()
            m.header.stamp = time_msg(ns)
            v = {k: (c * np.exp(4j * psi)).real for k, c in ph.items()}
            m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = v["m_x"], v["m_y"], v["m_z"]
            m.wrench.force.y, m.wrench.force.z = v["v_y"], v["v_z"]
            pub.publish(m)
            due = start + (i + 1) * 0.005
            peer.spin_until(lambda: _time.monotonic() >= due, timeout=1.0)
        assert peer.spin_until(lambda: counts["measured_in"] >= n, timeout=60.0), counts
        assert counts["measured_in"] == n
        # a window a revolution once the first 4 revolutions are in: about 30 in 6 s

        def identified():
            st = peer.statuses(": sensing")
            return st and int(st[-1][2].get("identifications", 0)) >= 25

        assert peer.spin_until(identified, timeout=30.0), peer.statuses(": sensing")[-1:]
        statuses = peer.statuses(": sensing")
        assert all(level == 0 for level, *_ in statuses), [s[1] for s in statuses if s[0]]
    finally:
        node.destroy_node()
        peer.close()
