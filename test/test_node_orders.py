"""The node with several blade orders (``harmonic_orders``) and its hub loads, in one
process (launch-free), against the core's single-order estimators and the time-domain
blade sum of ``test_hub`` (not the node's own code path)."""

import dataclasses
import os

import numpy as np
import pytest

from ros_harness import RELIABLE, SENSOR, Peer, read_bag, rclpy  # noqa: F401

from geometry_msgs.msg import WrenchStamped

from rotor_pendulum_ros.core import load_config
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.ros.messages import time_msg
from rotor_pendulum_ros.ros.node import EstimatorNode

from conftest import CONFIG_DIR
from test_hub import _time_domain_hub

NAMES = ("m_x", "m_z", "m_y", "v_y", "v_z")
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


def _complex_root(r, i):
    return {
        "m_x": complex(r.wrench.torque.x, i.wrench.torque.x),
        "m_y": complex(r.wrench.torque.y, i.wrench.torque.y),
        "m_z": complex(r.wrench.torque.z, i.wrench.torque.z),
        "v_y": complex(r.wrench.force.y, i.wrench.force.y),
        "v_z": complex(r.wrench.force.z, i.wrench.force.z),
    }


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
        r = _complex_root(
            newest[f"root_loads/order_{k}/real"], newest[f"root_loads/order_{k}/imag"]
        )
        for nm in NAMES:  # the node adapts the core: the single-order estimator's numbers
            assert r[nm] == roots[k][nm]
    assert peer.output_for_newest() == roots[4]
    ((f, m),) = _time_domain_hub(roots, 4, 0.3, [4]).values()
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
    from test_node import _set

    assert _set(peer, "excitation.harmonic", 9).successful
    assert node._hub_topics == {4: None}
    node.destroy_node()
    bag = read_bag(tmp_path / "node_bag")
    assert "/hub_loads/real" in bag and "/harmonic_load/order_3" in bag
    assert "/root_loads/order_5/imag" in bag
