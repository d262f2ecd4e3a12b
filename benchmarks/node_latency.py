#!/usr/bin/env python3
"""Node latency at 200 Hz from an independent process (benchmark 11).

    .venv/bin/python benchmarks/node_latency.py [--inputs 10000] [--rate 200] [--echo]
        [--record] [--load N] [--matrix] [--storm SETS] [--json OUT]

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
``--record`` sets the node's record_path (and counts the speeds its bag holds), ``--load
N`` runs N busy processes beside it, and ``--matrix`` runs the echo node, the node and the
recording node alternately without and with two busy processes and prints them side by
side: the node's p99 against the echo's, inputs the node counts lost, speeds not in the
bag.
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


def _teardown(proc, peer, stop, ctx):
    """Stop the peer's spin thread, SIGINT the node (it closes its recording; killed after
    10 s) and shut the peer's context down."""
    import rclpy

    stop.set()
    stop.thread.join(timeout=2)
    proc.send_signal(2)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    peer.destroy_node()
    rclpy.try_shutdown(context=ctx)


def busy(n):
    """``n`` busy processes (``python -c 'while 1: pass'``), the CPU load of a loaded stack;
    the list to end with :func:`unbusy`."""
    return [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]


def unbusy(procs):
    for p in procs:
        p.kill()
        p.wait()


def measure(inputs=10000, rate=200.0, startup_timeout=60.0, log=print, echo=False,
            record=False):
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
    import tempfile

    rec_dir = tempfile.mkdtemp(prefix="latency_rec_") if record and not echo else None
    cmd = (
        [sys.executable, os.path.abspath(__file__), "--echo-node"]
        if echo
        else [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"]
        + (["--ros-args", "-p", f"record_path:={rec_dir}/bag"] if rec_dir else [])
    )
    diags = []
    proc = subprocess.Popen(
        cmd,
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

    from diagnostic_msgs.msg import DiagnosticArray

    peer, pub, stop = stream_peer(
        ctx, "bench_latency", [(WrenchStamped, "root_loads/real", on_out, 1000),
                               (DiagnosticArray, "/diagnostics", diags.append, 100)]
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
        _teardown(proc, peer, stop, ctx)
    lost = None  # inputs the node counts lost (its inputs status, from sequence gaps)
    for arr in diags:
        for st in arr.status:
            if st.name.endswith(": inputs"):
                lost = {kv.key: kv.value for kv in st.values}.get("lost", lost)
    recorded = None
    if rec_dir:
        import shutil

        from rotor_pendulum_ros.io.bag import BagReader

        with BagReader(os.path.join(rec_dir, "bag")) as r:
            recorded = sum(1 for m in r.messages() if m.topic == "/rotor_speed")
        shutil.rmtree(rec_dir, ignore_errors=True)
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
        "lost_by_node": None if lost is None else int(lost),
        "speeds_recorded": recorded,
    }
    log(
        f"    {out['answered']}/{inputs} answered, median {out['median_ms']:.2f} ms, "
        f"p99 {out['p99_ms']:.2f} ms, max {out['max_ms']:.1f} ms, first {out['first_ms']:.1f} ms"
        f" (node subscribed {matched:.1f} s after launch)"
        + (f", node counts {out['lost_by_node']} lost" if lost is not None else "")
        + (f", bag holds {recorded} speeds" if recorded is not None else "")
    )
    return out


def storm(sets=1000, seconds=5.0, rate=160.0, startup_timeout=60.0, log=print):
    """``sets`` parameter sets over ``seconds`` while speeds come at ``rate`` Hz: answered
    by the storm's end, seconds until the last answer, outputs a second before and during
    the storm."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rcl_interfaces.srv import SetParameters
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from rotor_pendulum_ros.ros.messages import time_msg

    dom = str(1 + (os.getpid() + 43) % 100)
    env = dict(os.environ, ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    outs = []
    peer, pub, stop = stream_peer(
        ctx, "bench_storm",
        [(WrenchStamped, "root_loads/real", lambda m: outs.append(time.monotonic()), 1000)],
    )
    speeding = threading.Event()
    try:
        t_end = time.monotonic() + startup_timeout
        while peer.count_subscribers("rotor_speed") == 0 and time.monotonic() < t_end:
            time.sleep(0.01)
        cli = peer.create_client(SetParameters, "/rotor_vibration_estimator/set_parameters")
        if not cli.wait_for_service(timeout_sec=startup_timeout):
            raise RuntimeError("the node's set_parameters service did not appear")

        def speeds():
            t0, i = time.perf_counter(), 0
            while not speeding.is_set():
                dt = t0 + i / rate - time.perf_counter()
                if dt > 0:
                    time.sleep(dt)
                m = JointState(name=["main_rotor"], velocity=[37.7 + 0.3 * math.sin(i / 50)])
                m.header.stamp = time_msg(10**9 + i * int(1e9 / rate))
                pub.publish(m)
                i += 1

        threading.Thread(target=speeds, daemon=True).start()
        time.sleep(3.0)  # the model built, the outputs flowing
        t0 = time.monotonic()
        futures = []
        for k in range(sets):
            nxt = t0 + k * seconds / sets
            dt = nxt - time.monotonic()
            if dt > 0:
                time.sleep(dt)
            value = 1.2 + 1e-4 * k
            futures.append(cli.call_async(SetParameters.Request(parameters=[
                Parameter("absorbers.pendulum.station", value=value).to_parameter_msg()
            ])))
        t1 = time.monotonic()
        by_end = sum(f.done() for f in futures)
        while not all(f.done() for f in futures) and time.monotonic() < t1 + 300.0:
            time.sleep(0.01)
        t_all = time.monotonic() - t0
        answered = sum(f.done() for f in futures)
    finally:
        speeding.set()
        _teardown(proc, peer, stop, ctx)
    before = sum(1 for t in outs if t0 - 1.0 <= t < t0)
    during = sum(1 for t in outs if t0 <= t <= t1) / (t1 - t0)
    out = {"sets": sets, "storm_s": t1 - t0, "answered_by_storm_end": by_end,
           "answered": answered, "last_answer_s": t_all, "outputs_per_s_before": before,
           "outputs_per_s_during": during}
    log(f"  {sets} parameter sets in {t1 - t0:.1f} s: {by_end} answered by its end, "
        f"{answered} in all, the last {t_all:.1f} s after the first was sent; outputs "
        f"{before}/s before, {during:.0f}/s during (speeds at {rate:g} Hz)")
    return out


def matrix(inputs, rate, log=print):
    """The node and the echo node alternately, with and without recording, with and
    without two busy processes: p50/p99/max and unanswered of each, the node's p99 against
    the echo's of the same load, inputs lost by the node and speeds missing from its bag."""
    rows = []
    for load in (0, 2):
        extra = busy(load)
        try:
            for name, kw in (("echo", {"echo": True}), ("node", {}),
                             ("node + recording", {"record": True})):
                log(f"  {name}, {load} busy process(es):")
                r = measure(inputs, rate, log=log, **kw)
                rows.append(dict(r, name=name, load=load))
        finally:
            unbusy(extra)
    log("")
    log(f"{'':<18} {'load':>4} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'unanswered':>10} "
        f"{'p99/echo':>8} {'lost':>5} {'not in bag':>10}")
    for r in rows:
        echo = next(e for e in rows if e["name"] == "echo" and e["load"] == r["load"])
        ratio = r["p99_ms"] / echo["p99_ms"] if echo["p99_ms"] else math.nan
        missing = "" if r["speeds_recorded"] is None else str(inputs - r["speeds_recorded"])
        lost = "" if r["lost_by_node"] is None else str(r["lost_by_node"])
        log(f"{r['name']:<18} {r['load']:>4} {r['median_ms']:>8.2f} {r['p99_ms']:>8.2f} "
            f"{r['max_ms']:>8.1f} {r['unanswered']:>10} {ratio:>8.2f} {lost:>5} {missing:>10}")
    log("targets: p99 <= 3x the echo's p99; 0 inputs lost by the node to recording; every "
        "speed in the bag")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=10000)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--echo", action="store_true", help="against the echo node (the floor)")
    ap.add_argument("--record", action="store_true", help="the node with record_path set")
    ap.add_argument("--load", type=int, default=0, help="busy processes beside the run")
    ap.add_argument("--matrix", action="store_true",
                    help="node and echo alternately, with and without recording and load")
    ap.add_argument("--storm", type=int, default=0, metavar="SETS",
                    help="parameter sets over 5 s while speeds flow")
    ap.add_argument("--json", default=None)
    ap.add_argument("--echo-node", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.echo_node:
        return echo_node()
    if a.storm:
        extra = busy(a.load)
        try:
            out = storm(a.storm)
        finally:
            unbusy(extra)
    elif a.matrix:
        out = matrix(a.inputs, a.rate)
    else:
        extra = busy(a.load)
        try:
            out = measure(a.inputs, a.rate, echo=a.echo, record=a.record)
        finally:
            unbusy(extra)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
