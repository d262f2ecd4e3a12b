"""Launch-free ROS 2 test harness: a private rclpy Context, an executor, a peer node that
talks to the estimator, and a recorder writing every test's topics to an MCAP bag.

DDS isolation: each harness sets its own ROS_DOMAIN_ID (from the process id) and, for
in-process tests, ROS_AUTOMATIC_DISCOVERY_RANGE=OFF (nodes of the same process still talk);
cross-process tests use LOCALHOST.
"""

from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from rotor_pendulum_ros import contract  # noqa: E402
from rotor_pendulum_ros.ros.messages import level_of  # noqa: E402
from helpers import domain_id, read_bag  # noqa: E402,F401

SENSOR = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT
)
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: what a peer records: the principal inputs and outputs of the contract
TOPICS = {
    **{t: mt for t, mt in contract.input_topics().items() if t != "measured_root_loads"},
    **contract.output_topics(),
}


def complex_root(r, i):
    """The five complex root loads of a (real, imag) pair of root_loads WrenchStamped."""
    return {
        "m_x": complex(r.wrench.torque.x, i.wrench.torque.x),
        "m_y": complex(r.wrench.torque.y, i.wrench.torque.y),
        "m_z": complex(r.wrench.torque.z, i.wrench.torque.z),
        "v_y": complex(r.wrench.force.y, i.wrench.force.y),
        "v_z": complex(r.wrench.force.z, i.wrench.force.z),
    }


def isolate(discovery="OFF", offset=0):
    os.environ["ROS_DOMAIN_ID"] = str(domain_id(offset))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
    os.environ.pop("ROS_LOCALHOST_ONLY", None)


class Peer:
    """The test's side of the graph: publishers, collected outputs, a recorder."""

    def __init__(self, bag_dir, discovery="OFF", offset=0, extra_nodes=()):
        from rotor_pendulum_ros.ros.recorder import TopicRecorder

        isolate(discovery, offset)
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("test_peer", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        for n in extra_nodes:
            self.executor.add_node(n)
        self.received = {
            t: []
            for t in (
                "root_loads/real",
                "root_loads/imag",
                "pendulum_deflection/real",
                "pendulum_deflection/imag",
                "natural_frequencies",
                "/diagnostics",
            )
        }
        for t in ("root_loads/real", "root_loads/imag"):
            self.node.create_subscription(WrenchStamped, t, self._keep(t), RELIABLE)
        for t in ("pendulum_deflection/real", "pendulum_deflection/imag"):
            self.node.create_subscription(JointState, t, self._keep(t), RELIABLE)
        self.node.create_subscription(
            JointState, "natural_frequencies", self._keep("natural_frequencies"), LATCHED
        )
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._keep("/diagnostics"), RELIABLE
        )
        self.pub_speed = self.node.create_publisher(JointState, "rotor_speed", SENSOR)
        self.pub_load = self.node.create_publisher(WrenchStamped, "harmonic_load", SENSOR)
        self.pub_quad = self.node.create_publisher(
            WrenchStamped, "harmonic_load/quadrature", SENSOR
        )
        self.recorder = TopicRecorder(self.node, str(bag_dir), TOPICS)
        self._stamp = 1_000_000_000

    def add_node(self, node):
        self.executor.add_node(node)

    def _keep(self, topic):
        return lambda m: self.received[topic].append(m)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def next_stamp(self):
        self._stamp += 1_000_000
        return self._stamp

    def speed(self, W, joint="main_rotor", names=None, velocities=None):
        from rotor_pendulum_ros.ros.messages import time_msg

        m = JointState()
        m.header.stamp = time_msg(self.next_stamp())
        m.name = names if names is not None else [joint]
        m.velocity = velocities if velocities is not None else [float(W)]
        self.pub_speed.publish(m)
        return m

    def load(self, q=0.0, l_y=0.0, l_z=0.0, quadrature=False, raw=None):
        from rotor_pendulum_ros.ros.messages import time_msg

        m = WrenchStamped()
        m.header.stamp = time_msg(self.next_stamp())
        if raw is not None:
            (
                m.wrench.force.x,
                m.wrench.force.y,
                m.wrench.force.z,
                m.wrench.torque.x,
                m.wrench.torque.y,
                m.wrench.torque.z,
            ) = raw
        else:
            m.wrench.torque.x, m.wrench.force.y, m.wrench.force.z = (
                float(q),
                float(l_y),
                float(l_z),
            )
        (self.pub_quad if quadrature else self.pub_load).publish(m)
        return m

    def output_for_newest(self, timeout=10.0):
        """Wait for the output stamped with the newest input's stamp (computed after it)."""
        want = self._stamp

        def done():
            for m in self.received["root_loads/imag"]:
                if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == want:
                    return True
            return False

        assert self.spin_until(done, timeout=timeout), "no output for the newest input"
        r = [
            m
            for m in self.received["root_loads/real"]
            if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == want
        ][-1]
        i = [
            m
            for m in self.received["root_loads/imag"]
            if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == want
        ][-1]
        return complex_root(r, i)

    def outputs(self):
        """Number of complete (real and imaginary) root-load outputs received."""
        return min(len(self.received["root_loads/real"]), len(self.received["root_loads/imag"]))

    def last_root(self):
        """The newest complete root-load output (its real and imaginary messages)."""
        self.spin_until(
            lambda: len(self.received["root_loads/imag"]) >= len(self.received["root_loads/real"]),
            timeout=2.0,
        )
        k = self.outputs() - 1
        r, i = self.received["root_loads/real"][k], self.received["root_loads/imag"][k]
        return complex_root(r, i)

    def statuses(self, name_part):
        out = []
        for arr in self.received["/diagnostics"]:
            for s in arr.status:
                if name_part in s.name:
                    out.append((level_of(s), s.message, {kv.key: kv.value for kv in s.values}))
        return out

    def close(self):
        self.recorder.close()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def set_parameter(peer, name, value):
    """Set a parameter through the node's parameter service, as `ros2 param set` does."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = peer.node.create_client(SetParameters, "/rotor_vibration_estimator/set_parameters")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(
        SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    )
    assert peer.spin_until(fut.done, timeout=5.0)
    peer.node.destroy_client(cli)
    return fut.result().results[0]


def wait_retuned(peer, node, generation, timeout=10.0):
    """Wait until a re-tuned model is in service: /diagnostics' node status reports a
    newer generation (the set itself only validates; the model is built beside the old)."""

    def done():
        st = peer.statuses(": node")
        return bool(st) and int(st[-1][2]["generation"]) > generation and st[-1][1] == "running"

    assert peer.spin_until(done, timeout=timeout), "the re-tuned model did not come into service"
