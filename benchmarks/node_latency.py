#!/usr/bin/env python3
"""Node latency at 200 Hz from an independent process (benchmark 11).

    .venv/bin/python benchmarks/node_latency.py [--inputs 10000] [--rate 200] [--echo]
        [--json OUT]

Starts the node in its own process (``rotor_pendulum_ros.ros.entry``, the embedded
default), waits until its subscription is matched, then publishes ``rotor_speed`` at
``rate`` Hz from this process on a timer thread, each message a new rotor speed near the
design speed (a slow sweep of +-1 rad/s and a 0.05 rad/s ripple, so the modal worker is
asked again from time to time, as in flight).  The latency of an input is the time from
its publish call to the arrival of the ``root_loads/real`` that carries its stamp.  No
warm-up is discarded: the first message is measured like the others, so a model built
at the first message shows as the maximum.  Prints median, p99, max and the count of
inputs without an answer (coalesced by the node or lost).  ``--echo`` measures the same
path against a node that only copies each input's stamp into a WrenchStamped (this
module's ``echo_node``): the transport's own latency, the floor under the node's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)


def echo_node():
    """A node that answers each rotor_speed with a WrenchStamped of its stamp."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("rotor_vibration_estimator")
    pub = node.create_publisher(WrenchStamped, "root_loads/real", 10)

    def answer(m):
        w = WrenchStamped()
        w.header = m.header
        pub.publish(w)

    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT
    )
    node.create_subscription(JointState, "rotor_speed", answer, qos)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass


def stream_peer(ctx, name, subscriptions):
    """A peer node on ``ctx`` with the node's rotor_speed QoS (best effort, depth 100) and
    ``subscriptions`` [(type, topic, callback, depth)], spun by a thread of its own:
    (peer, publisher, stop); ``stop.set()`` then ``stop.thread.join()`` ends the spin."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    peer = rclpy.create_node(name, context=ctx)
    for msg_type, topic, callback, depth in subscriptions:
        peer.create_subscription(msg_type, topic, callback, depth)
    pub = peer.create_publisher(
        JointState,
        "rotor_speed",
        QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT
        ),
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(peer)
    stop = threading.Event()

    def spinner():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.01)

    stop.thread = threading.Thread(target=spinner, daemon=True)
    stop.thread.start()
    return peer, pub, stop


def measure(inputs=10000, rate=200.0, startup_timeout=60.0, log=print, echo=False):
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from rotor_pendulum_ros.ros.messages import time_msg

    dom = str(1 + (os.getpid() + 41) % 100)
    env = dict(os.environ, ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    t_launch = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--echo-node"]
        if echo
        else [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    sent = {}
    got = {}

    def on_out(m):
        got.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, time.perf_counter())

    peer, pub, stop = stream_peer(
        ctx, "bench_latency", [(WrenchStamped, "root_loads/real", on_out, 1000)]
    )
    try:
        t_end = time.monotonic() + startup_timeout
        while peer.count_subscribers("rotor_speed") == 0 and time.monotonic() < t_end:
            time.sleep(0.01)
        if peer.count_subscribers("rotor_speed") == 0:
            raise RuntimeError("the node did not subscribe to rotor_speed")
        matched = time.monotonic() - t_launch
        time.sleep(0.5)  # discovery of our subscription by the node's publisher
        W0 = 37.699111843077517
        period = 1.0 / rate
        t0 = time.perf_counter()
        stamp0 = 1_000_000_000
        for i in range(inputs):
            nxt = t0 + i * period
            dt = nxt - time.perf_counter()
            if dt > 0:
                time.sleep(dt)  # no busy wait: this process must not starve the node
            el = i * period
            W = W0 + 1.0 * math.sin(2 * math.pi * el / 25.0) + 0.05 * math.sin(2 * math.pi * el)
            stamp = stamp0 + i * int(period * 1e9)
            m = JointState(name=["main_rotor"], velocity=[W])
            m.header.stamp = time_msg(stamp)
            sent[stamp] = time.perf_counter()
            pub.publish(m)
        time.sleep(1.0)
    finally:
        stop.set()
        stop.thread.join(timeout=2)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        peer.destroy_node()
        rclpy.try_shutdown(context=ctx)
    lat = np.array([got[s] - t for s, t in sent.items() if s in got]) * 1e3
    out = {
        "inputs": inputs,
        "rate_hz": rate,
        "answered": int(lat.size),
        "unanswered": int(inputs - lat.size),
        "median_ms": float(np.median(lat)) if lat.size else math.nan,
        "p99_ms": float(np.percentile(lat, 99)) if lat.size else math.nan,
        "max_ms": float(lat.max()) if lat.size else math.nan,
        "first_ms": float(got[stamp0] - sent[stamp0]) * 1e3 if stamp0 in got else math.nan,
        "subscribed_after_s": matched,
    }
    log(
        f"    {out['answered']}/{inputs} answered, median {out['median_ms']:.2f} ms, "
        f"p99 {out['p99_ms']:.2f} ms, max {out['max_ms']:.1f} ms, first {out['first_ms']:.1f} ms"
        f" (node subscribed {matched:.1f} s after launch)"
    )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=10000)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--echo", action="store_true", help="against the echo node (the floor)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--echo-node", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.echo_node:
        return echo_node()
    out = measure(a.inputs, a.rate, echo=a.echo)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
