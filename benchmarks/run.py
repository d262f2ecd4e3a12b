#!/usr/bin/env python3
"""Benchmark suite: speed figures of the core, the node and replay, each against its target.

    .venv/bin/python benchmarks/run.py [--quick] [--soak-seconds S] [--json OUT.json]

Prints a table (median of repeated runs) and writes the figures as JSON.  Each figure is
measured beside a baseline in the same run: the transfer matrix against scipy's solve_ivp
(DOP853) at the same accuracy; the other figures against ``ref``, the time of a fixed
numpy workload (1000 batched 10x10 products), so that their ratio holds on a noisy
machine.  Not part of the test suite's pass/fail.
"""

from __future__ import annotations

import argparse
import math
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
from rotor_pendulum_ros.blas import single_threaded  # noqa: E402

single_threaded()  # as the executables run (before numpy loads)

import numpy as np  # noqa: E402

from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper  # noqa: E402
from rotor_pendulum_ros.core import BladeSystem, system_for  # noqa: E402
from rotor_pendulum_ros.core.estimator import Estimator  # noqa: E402
from rotor_pendulum_ros.core.fan import fan_diagram  # noqa: E402
from rotor_pendulum_ros.core.field import section_matrices  # noqa: E402
from rotor_pendulum_ros.core.modes import natural_frequencies  # noqa: E402

sys.path.insert(0, HERE)
from reference import reference, timeit  # noqa: E402


def case(name):
    return config_from_parameters(flat_parameters(paper.cases()[name]), source=name)


ROWS = []


def row(name, value, unit, target, met, ref=None, **extra):
    r = {"figure": name, "value": value, "unit": unit, "target": target, "met": bool(met)}
    if ref is not None:
        r["ratio_to_ref"] = value / ref if unit in ("s", "ms") else None
    r.update(extra)
    ROWS.append(r)
    flag = "met" if met else "MISSED"
    print(f"{name:<58} {value:>12.4g} {unit:<7} target {target:<14} {flag}", flush=True)


# 1 ---------------------------------------------------------------------------------------
def bench_transfer(ref):
    cfg = case("paper_table1_spherical")
    w = 300.0
    # ours, refined until T(R) is good to 1e-6 (sixth order: 1.6x the frequency segmentation)
    sysm = BladeSystem(cfg.blade, cfg.absorbers, cfg.rotor_speed, 450.0, refinement=1.6)
    a = sysm.absorbers[0]
    e_abs = sysm.edge_of(a.station)

    from rotor_pendulum_ros.core.field import expm_batched

    def ours():
        # root-to-tip: each Magnus step's exponent is the negated backward one of the march
        props = expm_batched(-sysm.segments.exponents(np.array([w * w]))[0])
        P = a.point_matrix(np.array([w]))[0]
        T = np.eye(10, dtype=complex)
        for s in range(props.shape[0]):
            T = props[s] @ T
            if s + 1 == e_abs:
                T = P @ T
        return T

    def ivp(rtol):
        from scipy.integrate import solve_ivp

        blade = cfg.blade

        def rhs(x, y):
            Ac, AW, Aw = section_matrices(
                blade,
                np.array([x]),
                blade.interval_index(np.array([x])),
                sysm.tension_per_omega2(np.array([x])),
            )
            A = Ac[0] + sysm.rotor_speed**2 * AW[0] + w * w * Aw[0]
            return (A @ y.reshape(10, 10)).ravel()

        s1 = solve_ivp(
            rhs, (0.0, a.station), np.eye(10).ravel(), method="DOP853", rtol=rtol, atol=rtol * 1e-3
        )
        T1 = a.point_matrix(np.array([w]))[0] @ s1.y[:, -1].reshape(10, 10)
        s2 = solve_ivp(
            rhs,
            (a.station, blade.span),
            np.eye(10).ravel(),
            method="DOP853",
            rtol=rtol,
            atol=rtol * 1e-3,
        )
        return s2.y[:, -1].reshape(10, 10) @ T1

    exact = ivp(1e-13)

    def err(T):
        return float(np.max(np.linalg.norm(T - exact, axis=0) / np.linalg.norm(exact, axis=0)))

    e_ours = err(ours())
    rtol = 1e-6
    while err(ivp(rtol)) > max(e_ours, 1e-6) and rtol > 1e-12:
        rtol /= 3.0
    e_ivp = err(ivp(rtol))
    t_ours = timeit(ours, repeat=9, number=20)
    t_ivp = timeit(lambda: ivp(rtol), repeat=3)
    row(
        "1 transfer matrix, one frequency (Magnus-6)",
        t_ours * 1e3,
        "ms",
        ">= 100x DOP853",
        t_ivp / t_ours >= 100,
        ref,
        accuracy=e_ours,
        baseline_ms=t_ivp * 1e3,
        baseline_accuracy=e_ivp,
        baseline_rtol=rtol,
        speedup=t_ivp / t_ours,
    )
    print(
        f"    DOP853 at rtol {rtol:.1e}: {t_ivp * 1e3:.1f} ms (accuracy {e_ivp:.1e}); ours "
        f"{t_ours * 1e3:.3f} ms (accuracy {e_ours:.1e}): {t_ivp / t_ours:.0f}x"
    )


# 2, 3, 4 ----------------------------------------------------------------------------------
def bench_core(ref, quick):
    cfg = case("paper_table1_spherical")
    s = system_for(cfg)
    t = timeit(lambda: natural_frequencies(s, 450.0), repeat=5 if quick else 9)
    row(
        "2 all natural frequencies < 450 rad/s (Table 1 spherical)",
        t * 1e3,
        "ms",
        "<= 20 ms",
        t <= 0.020,
        ref,
    )
    speeds = np.linspace(0.0, 45.0, 60)
    t = timeit(
        lambda: fan_diagram(cfg.blade, cfg.absorbers, speeds, 450.0), repeat=1 if quick else 3
    )
    row("3 fan diagram, 60 speeds, MAC tracking", t, "s", "<= 1 s", t <= 1.0, ref)
    e = Estimator(case("paper_table2_spherical"))
    W = paper.OMEGA_360RPM
    e.estimate(W, (0, 0, 2224.0))
    k = [0]

    def one():
        k[0] += 1
        e.estimate(W + 1e-9 * k[0], (0, 0, 2224.0))  # a new speed every call: no caching

    t = timeit(one, repeat=9, number=50)
    row(
        "4 root forces at one (Omega, omega), Table 2 spherical",
        t * 1e3,
        "ms",
        "<= 0.2 ms",
        t <= 0.0002,
        ref,
    )
    # natural frequencies at a new rotor speed, continued as the node does (0.6 rad/s steps)
    e.natural_frequencies(20.0, force=True)
    ts = []
    for i in range(1, 31):
        t0 = time.perf_counter()
        e.natural_frequencies(20.0 + 0.6 * i, force=True)
        ts.append(time.perf_counter() - t0)
    t = statistics.median(ts)
    row(
        "4b natural frequencies at a new speed (continued, node)",
        t * 1e3,
        "ms",
        "<= 10 ms",
        t <= 0.010,
        ref,
        max_ms=max(ts) * 1e3,
    )


# 5, 6 -------------------------------------------------------------------------------------
def _rss_kb(pid):
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def bench_node(ref, quick, soak_seconds):
    try:
        import rclpy  # noqa: F401
    except ImportError:
        print("    (rclpy not available: node figures skipped)")
        return
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray
    from rotor_pendulum_ros.ros.messages import time_msg

    def latency(node_in_process, n):
        dom = str(1 + (os.getpid() + (7 if node_in_process else 13)) % 100)
        os.environ["ROS_DOMAIN_ID"] = dom
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF" if node_in_process else "LOCALHOST"
        ctx = Context()
        rclpy.init(context=ctx)
        peer = rclpy.create_node("bench_peer", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        proc = node = None
        if node_in_process:
            from rotor_pendulum_ros.ros.node import EstimatorNode

            node = EstimatorNode(context=ctx)
            ex.add_node(node)
        else:
            env = dict(os.environ)
            proc = subprocess.Popen(
                [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        ex.add_node(peer)
        got = {}
        peer.create_subscription(
            WrenchStamped,
            "root_loads/real",
            lambda m: got.setdefault(
                m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, time.perf_counter()
            ),
            100,
        )
        pub = peer.create_publisher(
            JointState,
            "rotor_speed",
            QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=100,
                reliability=ReliabilityPolicy.BEST_EFFORT,
            ),
        )
        lat = []
        stamp = 1_000_000_000
        try:
            t_end = time.monotonic() + 20
            while peer.count_subscribers("rotor_speed") == 0 and time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
            for i in range(n + 20):
                stamp += 1_000_000
                m = JointState(name=["main_rotor"], velocity=[37.0 + 1e-4 * i])
                m.header.stamp = time_msg(stamp)
                t0 = time.perf_counter()
                pub.publish(m)
                deadline = t0 + 2.0
                while stamp not in got and time.perf_counter() < deadline:
                    ex.spin_once(timeout_sec=0.0005)
                if stamp in got and i >= 20:  # the first 20 warm up
                    lat.append(got[stamp] - t0)
        finally:
            if node is not None:
                node.destroy_node()
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=10)
            peer.destroy_node()
            rclpy.try_shutdown(context=ctx)
        return np.array(lat)

    n = 300 if quick else 1000
    for inproc in (True, False):
        lat = latency(inproc, n)
        if lat.size == 0:
            row(
                f"5 node latency ({'one process' if inproc else 'two processes'})",
                float("nan"),
                "ms",
                "median <= 2 ms" if inproc else "-",
                False,
                ref,
            )
            continue
        med, p99 = float(np.median(lat)) * 1e3, float(np.percentile(lat, 99)) * 1e3
        row(
            f"5 node latency, median ({'one process' if inproc else 'two processes'})",
            med,
            "ms",
            "<= 2 ms" if inproc else "(reported)",
            med <= 2.0 if inproc else True,
            ref,
            p99_ms=p99,
            samples=int(lat.size),
        )
        row(
            f"5 node latency, p99 ({'one process' if inproc else 'two processes'})",
            p99,
            "ms",
            "(reported)",
            True,
            ref,
        )

    # 6: 1 kHz for soak_seconds against the node in its own process
    dom = str(1 + (os.getpid() + 29) % 100)
    env = dict(os.environ, ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_DOMAIN_ID=dom, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    ctx = Context()
    rclpy.init(context=ctx)
    diag = []
    outs = [0]
    sys.path.insert(0, HERE)
    from node_latency import stream_peer

    peer, pub, spin = stream_peer(
        ctx,
        "bench_stream",
        [
            (DiagnosticArray, "/diagnostics", diag.append, 10),
            (WrenchStamped, "root_loads/real", lambda m: outs.__setitem__(0, outs[0] + 1), 1000),
        ],
    )
    t_end = time.monotonic() + 20
    while peer.count_subscribers("rotor_speed") == 0 and time.monotonic() < t_end:
        time.sleep(0.05)
    # warm-up, 3 s at 10 Hz: the node builds its model and interpolant at the first
    # message and starts its modal worker; the memory figure is the growth after that
    for k in range(30):
        pub.publish(JointState(name=["main_rotor"], velocity=[30.0 + 0.1 * k]))
        time.sleep(0.1)
    rss0 = _rss_kb(proc.pid)
    sent = 0
    t0 = time.perf_counter()
    W0 = 30.0
    while time.perf_counter() - t0 < soak_seconds:
        el = time.perf_counter() - t0
        m = JointState(
            name=["main_rotor"], velocity=[W0 + 7.0 * (0.5 - 0.5 * np.cos(2 * np.pi * el / 20.0))]
        )
        pub.publish(m)
        sent += 1
        nxt = t0 + sent * 0.001
        while time.perf_counter() < nxt:
            time.sleep(0.0002)
    time.sleep(2.0)
    rss1 = _rss_kb(proc.pid)
    stats = {}
    for arr in reversed(diag):
        for s in arr.status:
            if s.name.endswith("inputs"):
                stats = {kv.key: kv.value for kv in s.values}
                break
        if stats:
            break
    spin.set()
    spin.thread.join(timeout=2)
    proc.terminate()
    rc = proc.wait(timeout=10)
    peer.destroy_node()
    rclpy.try_shutdown(context=ctx)
    rin = int(stats.get("rotor_speed_in", 0))
    comp = int(stats.get("computations", 0))
    dropped = sent + 30 - rin  # the 30 warm-up messages are counted by the node too
    growth = (rss1 - rss0) / rss0 if rss0 and rss1 else float("nan")
    row(
        f"6 node at 1 kHz for {soak_seconds:g} s: inputs dropped",
        dropped,
        "msgs",
        "0 (no backlog)",
        dropped <= 0.001 * sent,
        ref,
        sent=sent,
        received=rin,
        computations=comp,
        outputs_received=outs[0],
        coalesced=int(stats.get("coalesced", 0)),
        exit_status=rc,
    )
    row(
        f"6 node at 1 kHz for {soak_seconds:g} s: resident memory growth",
        100 * growth,
        "%",
        "within 5 %",
        abs(growth) <= 0.05,
        ref,
        rss_start_kb=rss0,
        rss_end_kb=rss1,
    )
    print(
        f"    sent {sent}, node received {rin}, computations {comp}, outputs received {outs[0]}, "
        f"RSS {rss0} -> {rss1} kB, exit {rc}"
    )


# 7 ---------------------------------------------------------------------------------------
def stand_bag(path, seconds=60.0, rate=1000.0, load_rate=100.0):
    """A test-stand bag: the sample bag's run-up (20 s to 360 rpm) then a hold, rotor speed
    at ``rate`` and the 4/rev tip load at ``load_rate`` (written through the mcap library)."""
    from rotor_pendulum_ros.io import cdr
    from rotor_pendulum_ros.io.bag import BagWriter
    from rotor_pendulum_ros.contract import offered

    Wf = paper.OMEGA_360RPM
    t = np.arange(int(seconds * rate) + 1) / rate
    W = Wf * 0.5 * (1.0 - np.cos(np.pi * np.minimum(np.mod(t, 60.0), 20.0) / 20.0))
    ns = (1_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    step = int(round(rate / load_rate))
    nl = ns[::step] + 1
    lz = 500 * paper.LBF * (W[::step] / Wf) ** 2
    zeros = np.zeros((nl.size, 3))
    speeds = cdr.batch_joint_state(ns, "", ["main_rotor"], np.zeros((t.size, 1)), W[:, None])
    loads = cdr.batch_wrench_stamped(
        nl, "blade_root", np.stack([zeros[:, 0], zeros[:, 1], lz], 1), zeros
    )
    with BagWriter(path, name="stand", flush_period=None, chunk_size=1 << 20) as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", offered("rotor_speed"))
        w.add_topic("/harmonic_load", "geometry_msgs/msg/WrenchStamped", offered("harmonic_load"))
        j = 0
        for i in range(t.size):
            w.write("/rotor_speed", speeds[i].tobytes(), int(ns[i]))
            if i % step == 0:
                w.write("/harmonic_load", loads[j].tobytes(), int(nl[j]))
                j += 1
    return path, t.size + nl.size


def bench_replay(ref, quick):
    import tempfile
    from rotor_pendulum_ros.replay import replay

    sample = os.path.join(ROOT, "bags", "sample_runup")
    with tempfile.TemporaryDirectory() as d:
        stand, n_stand = stand_bag(os.path.join(d, "stand"), seconds=20.0 if quick else 60.0)
        replay(sample, Estimator(case(paper.DEFAULT_CASE)), os.path.join(d, "warm"), plots=False)
        for label, bag in (
            ("sample bag, 100 Hz run-up, 30 s", sample),
            (f"test-stand bag, 1 kHz, {20 if quick else 60} s", stand),
        ):
            for modes, tol in (
                ("natural frequencies as the node", None),
                ("root loads only", math.inf),
            ):
                out_dir = os.path.join(d, f"out_{len(ROWS)}")
                t0 = time.perf_counter()
                s = replay(
                    bag,
                    Estimator(case(paper.DEFAULT_CASE)),
                    out_dir,
                    plots=False,
                    modes_tolerance=tol,
                )
                el = time.perf_counter() - t0
                n = sum(s.messages_read.values())
                row(
                    f"7 replay throughput, {label} ({modes})",
                    n / el,
                    "msgs/s",
                    ">= 20000/s",
                    n / el >= 20000,
                    ref,
                    messages=n,
                    seconds=el,
                    computed=s.computed,
                )
                print(f"    {n} messages in {el:.3f} s")


_PEAK_RSS = (
    "import resource, sys, time\n"
    "from rotor_pendulum_ros.blas import single_threaded\n"
    "single_threaded()\n"
    "from rotor_pendulum_ros.core import config_from_parameters, flat_parameters, paper\n"
    "from rotor_pendulum_ros.core.estimator import Estimator\n"
    "from rotor_pendulum_ros.replay import replay\n"
    "cfg = config_from_parameters(flat_parameters(paper.cases()[paper.DEFAULT_CASE]))\n"
    "t = time.perf_counter()\n"
    "s = replay(sys.argv[1], Estimator(cfg), sys.argv[2], plots=True)\n"
    "el = time.perf_counter() - t\n"
    "print(sum(s.messages_read.values()), el, s.computed,\n"
    "      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
)


def bench_replay_memory(ref, quick):
    """Peak RSS of a replay (its own process, plots on) of a long stand bag against one a
    tenth as long: streaming means the ratio stays near 1, not 10."""
    import tempfile

    long_s = 182.0 if quick else 910.0  # 1,000 Hz speeds + 100 Hz loads: 1.1 k msgs/s
    with tempfile.TemporaryDirectory() as d:
        got = {}
        for secs in (long_s / 10.0, long_s):
            bag, n = stand_bag(os.path.join(d, f"stand_{int(secs)}"), seconds=secs)
            out = subprocess.run(
                [sys.executable, "-c", _PEAK_RSS, bag, bag + "_out"],
                capture_output=True,
                text=True,
                cwd=ROOT,
                check=True,
            )
            msgs, el, computed, rss_kb = out.stdout.split()
            got[secs] = (int(msgs), float(el), int(rss_kb))
            mb = int(rss_kb) / 1024
            print(f"    {int(msgs)} messages in {float(el):.1f} s, peak RSS {mb:.1f} MB")
        (n0, _, r0), (n1, el1, r1) = got[long_s / 10.0], got[long_s]
        ratio = r1 / r0
        row(
            f"8 replay memory, {n1:,} vs {n0:,} messages (peak RSS ratio)",
            ratio,
            "x",
            "<= 1.5x",
            ratio <= 1.5,
            ref,
            peak_rss_short_kb=r0,
            peak_rss_long_kb=r1,
            long_msgs_per_s=n1 / el1,
        )


# 9 ---------------------------------------------------------------------------------------
def bench_campaign(ref, quick):
    """A campaign of stand bags (1 kHz rotor speed, 100 Hz load; the node's natural-frequency
    rule) on a LocalCluster of 1 and of 2 workers: messages/s, the speed-up, and each
    worker's peak RSS (the machine's cores bound the speed-up)."""
    import shutil
    import tempfile

    try:
        from rotor_pendulum_ros.campaign import run_campaign
    except ImportError:
        print("    campaign: dask not installed (requirements/campaign.txt)")
        return
    from rotor_pendulum_ros.core.estimator import Settings, default_load_station
    from rotor_pendulum_ros.core.estimator import default_max_rotor_speed

    n_bags, secs = (8, 20.0) if quick else (40, 60.0)
    cfg = case(paper.DEFAULT_CASE)
    settings = Settings(default_load_station(cfg), max_rotor_speed=default_max_rotor_speed(cfg))
    with tempfile.TemporaryDirectory() as d:
        first, n = stand_bag(os.path.join(d, "bags", "stand00"), seconds=secs)
        for k in range(1, n_bags):
            shutil.copytree(first, os.path.join(d, "bags", f"stand{k:02d}"))
        rates = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            res = run_campaign(
                [os.path.join(d, "bags")],
                cfg,
                settings,
                os.path.join(d, f"out{workers}"),
                workers=workers,
                report=False,
            )
            el = time.perf_counter() - t0
            assert res["failed"] == 0, [b["error"] for b in res["bags"] if b["error"]]
            rates[workers] = res["messages"] / el
            rss = max(res["worker_peak_rss_kb"].values()) / 1024
            row(
                f"9 campaign, {n_bags} stand bags of {secs:g} s, {workers} worker(s)",
                rates[workers],
                "msgs/s",
                "report",
                True,
                ref,
                seconds=el,
                messages=res["messages"],
                peak_rss_per_worker_mb=rss,
            )
            print(
                f"    {res['messages']:,} messages in {el:.1f} s (client and start-up "
                f"included), peak RSS per worker {rss:.0f} MB"
            )
        speedup = rates[2] / rates[1]
        row(
            f"9 campaign speed-up, 2 vs 1 workers ({os.cpu_count()} cores)",
            speedup,
            "x",
            "report",
            True,
            ref,
        )


# 10 --------------------------------------------------------------------------------------
def bench_sensing(ref):
    """Virtual sensing: the demodulator's cost per 1 kHz sample (orders 1-6, five root
    loads, 4 revolutions), a window's phasors, and an identification at a new rotor speed
    and at the same one (unit responses reused); the latency is half the window."""
    from rotor_pendulum_ros.core.demodulate import SlidingDemodulator
    from rotor_pendulum_ros.core.sensing import VirtualSensor

    cfg = case(paper.DEFAULT_CASE)
    W = cfg.rotor_speed
    d = SlidingDemodulator(tuple(range(1, 7)), channels=5, revolutions=4.0)
    n = 5000
    t = np.arange(n) * 1e-3
    y = np.random.default_rng(0).normal(size=(n, 5))
    t0 = time.perf_counter()
    for i in range(n):
        d.add(t[i], W * t[i], y[i])
    per = (time.perf_counter() - t0) / n
    row("10 demodulation, cost per 1 kHz sample (6 orders, 5 loads)", per * 1e6, "us",
        "< 1000 us (1 kHz)", per < 1e-3, ref)
    ph_t = timeit(d.phasors, repeat=20)
    row("10 demodulation, phasors of a 4-revolution window", ph_t * 1e3, "ms", "report", True,
        ref)
    from rotor_pendulum_ros.core.estimator import Estimator

    sensor = VirtualSensor(Estimator(cfg))
    sensor.on_rotor_speed(W, 0.0, 0)
    for i in range(n):
        sensor.on_measurement(i * 1_000_000, dict(zip(("m_x", "m_z", "m_y", "v_y", "v_z"),
                                                      y[i])))
    snap = sensor.snapshot(n * 1_000_000)
    t0 = time.perf_counter()
    sensor.solve(snap)
    first = time.perf_counter() - t0
    speeds = iter(np.linspace(0.9, 1.0, 100) * W)
    again = timeit(lambda: sensor.solve((next(speeds),) + snap[1:]), repeat=20)
    row("10 identification, the first (builds the rung's interpolant, once)", first * 1e3,
        "ms", "report", True, ref)
    row("10 identification at a new rotor speed after that (interpolant)", again * 1e3, "ms",
        "< 1 revolution", again < 2 * math.pi / W, ref)
    latency = 0.5 * 4.0 * 2 * math.pi / W
    print(f"    latency: half the window, {latency:.3f} s at {W:.1f} rad/s with 4 revolutions")


# 11-14 -----------------------------------------------------------------------------------
def bench_scale(ref, quick):
    """Figures 11-13 (``benchmarks/scale.py``: natural frequencies at a new speed, their
    growth with stations and absorbers, replay with and without them), measured in a
    fresh interpreter; a baseline tree side by side: ``benchmarks/scale.py --baseline``."""
    sys.path.insert(0, HERE)
    import scale

    r = scale.run(ROOT)
    for key, name, unit in scale.ROWS:
        target, rule = scale.TARGETS.get(key, ("report", None))
        v = r[key]
        row(name, v, unit, target, True if rule is None else rule(v), ref)


def bench_node_latency(ref, quick):
    """Figure 14: latency at 200 Hz from an independent process (``node_latency.py``), the
    node and, for the floor, an echo node."""
    try:
        import rclpy  # noqa: F401
    except ImportError:
        print("    (rclpy not available: node figures skipped)")
        return
    sys.path.insert(0, HERE)
    import node_latency

    n = 2000 if quick else 10000
    for echo in (False, True):
        out = node_latency.measure(n, 200.0, echo=echo)
        who = "echo node (transport floor)" if echo else "node"
        row(f"14 {who} latency at 200 Hz, p99 of {n}", out["p99_ms"], "ms",
            "report" if echo else "<= 3 ms", echo or out["p99_ms"] <= 3.0, ref, **out)
        row(f"14 {who} latency at 200 Hz, max of {n}", out["max_ms"], "ms",
            "report" if echo else "<= 20 ms", echo or out["max_ms"] <= 20.0, ref)


# 15 --------------------------------------------------------------------------------------
_MANY_ABSORBERS = (
    "import resource, sys, time\n"
    "from rotor_pendulum_ros.blas import single_threaded\n"
    "single_threaded()\n"
    "from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper\n"
    "from rotor_pendulum_ros.core import system_for\n"
    "from rotor_pendulum_ros.core.model import BudgetError\n"
    "from rotor_pendulum_ros.core.modes import modal_analysis\n"
    "n = int(sys.argv[1])\n"
    "p = flat_parameters(paper.cases()['paper_table2_spherical'])\n"
    "base = {k.split('.')[-1]: v for k, v in p.items() if k.startswith('absorbers.pendulum.')}\n"
    "for k in [k for k in p if k.startswith('absorbers.')]:\n"
    "    del p[k]\n"
    "R = p['blade.span']\n"
    "p['absorbers.names'] = [f'p{i}' for i in range(n)]\n"
    "for i in range(n):\n"
    "    for key, v in base.items():\n"
    "        p[f'absorbers.p{i}.{key}'] = v\n"
    "    p[f'absorbers.p{i}.station'] = round(0.2 * R + 0.8 * R * (i + 0.5) / n, 4)\n"
    "    p[f'absorbers.p{i}.mass'] = base['mass'] / n\n"
    "cfg = config_from_parameters(p)\n"
    "t = time.perf_counter()\n"
    "try:\n"
    "    res = modal_analysis(system_for(cfg, cfg.rotor_speed, cfg.max_frequency),\n"
    "                         cfg.max_frequency)\n"
    "    what = f'{len(res.modes)} modes'\n"
    "except BudgetError as exc:\n"
    "    what = 'refused: ' + str(exc).split(':')[0]\n"
    "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, what)\n"
)


def bench_many_absorbers(ref, quick):
    """Peak RSS and time of the natural frequencies of the Table 2 blade with its pendulum
    split into 16, 32 and 64 spherical pendulums (64: the rules' maximum, 133 unknowns),
    each in its own process: answered within 500 MB (the march in chunks), or refused by
    the work budget, which counts the unknowns, before any of the search."""
    for n in (16, 32) if quick else (16, 32, 64):
        out = subprocess.run(
            [sys.executable, "-c", _MANY_ABSORBERS, str(n)],
            capture_output=True, text=True, cwd=ROOT, check=True,
        )
        el, rss_kb, what = out.stdout.split(maxsplit=2)
        mb = int(rss_kb) / 1024
        row(
            f"15 natural frequencies, {n} pendulums: peak RSS ({what.strip()}, "
            f"{float(el):.1f} s)",
            mb, "MB", "<= 500 MB", mb <= 500, ref, seconds=float(el),
        )


# 16 --------------------------------------------------------------------------------------
def _hostile_bags(d):
    """A zstd bomb (eight chunks of 200 MB of zeros at one log time, 54 KB), a folder whose
    metadata lists a sparse 4 GiB file of zeros beside the sample bag, and a 120 s stand
    bag rewritten with every log time equal (all chunks overlap)."""
    import shutil

    from mcap.writer import CompressionType, Writer

    from rotor_pendulum_ros.io import cdr
    from rotor_pendulum_ros.io.bag import BagReader
    from rotor_pendulum_ros.io.msgdefs import JOINT_STATE, message_definition

    t0 = 1_000_000_000
    bomb = os.path.join(d, "bomb.mcap")
    with open(bomb, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="ros2")
        sj = w.register_schema(
            name=JOINT_STATE, encoding="ros2msg", data=message_definition(JOINT_STATE).encode()
        )
        cj = w.register_channel(topic="/rotor_speed", message_encoding="cdr", schema_id=sj)
        big = cdr.encode_joint_state(t0, "", ["main_rotor"], [0.0], [30.0]) + bytes(200 << 20)
        for k in range(8):
            w.add_message(channel_id=cj, log_time=t0, publish_time=t0, data=big, sequence=k)
        w.finish()
    sparse = os.path.join(d, "sparse")
    os.makedirs(sparse)
    sample = os.path.join(ROOT, "bags", "sample_runup")
    shutil.copy(os.path.join(sample, "sample_runup_0.mcap"), sparse)
    with open(os.path.join(sparse, "zeros_1.mcap"), "wb") as fh:
        fh.truncate(4 << 30)
    meta = open(os.path.join(sample, "metadata.yaml")).read()
    with open(os.path.join(sparse, "metadata.yaml"), "w") as fh:
        fh.write(meta.replace("  - sample_runup_0.mcap\n",
                              "  - sample_runup_0.mcap\n  - zeros_1.mcap\n", 1))
    src, _ = stand_bag(os.path.join(d, "stand"), seconds=120.0)
    equal = os.path.join(d, "equal.mcap")
    with open(equal, "wb") as fh, BagReader(src) as r:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="ros2")
        ids = {}
        for m in r.messages():
            if m.topic not in ids:
                sid = w.register_schema(name=m.schema.name, encoding="ros2msg",
                                        data=m.schema.data)
                ids[m.topic] = w.register_channel(topic=m.topic, message_encoding="cdr",
                                                  schema_id=sid)
            w.add_message(channel_id=ids[m.topic], log_time=t0, publish_time=m.publish_time,
                          data=m.data, sequence=m.sequence)
        w.finish()
    return {"zstd bomb, 8 x 200 MB chunks": bomb, "sparse 4 GiB file in metadata": sparse,
            "stand bag, every log time equal": equal, "stand bag, sorted": src}


def bench_hostile_bags(ref, quick):
    """Peak RSS of replay (its own process, no plots) on hostile bags: each <= 500 MB."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        for name, bag in _hostile_bags(d).items():
            out = os.path.join(d, "out_" + os.path.basename(bag))
            t = time.perf_counter()
            p = subprocess.run(
                ["/usr/bin/time", "-f", "%M", sys.executable, "-m", "rotor_pendulum_ros",
                 "replay", bag, "--out", out, "--no-plots"],
                capture_output=True, text=True, cwd=ROOT,
            )
            el = time.perf_counter() - t
            mb = int(p.stderr.strip().splitlines()[-1]) / 1024
            row(f"16 replay, {name}: peak RSS (exit {p.returncode}, {el:.1f} s)",
                mb, "MB", "<= 500 MB", mb <= 500, ref, seconds=el)


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer repeats, 10 s stream")
    ap.add_argument(
        "--soak-seconds", type=float, default=None, help="duration of the 1 kHz stream (60)"
    )
    ap.add_argument("--json", default=os.path.join(ROOT, "out", "benchmarks.json"))
    ap.add_argument("--skip-node", action="store_true")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument(
        "--node-only", action="store_true", help="only the node figures (5, 6): for the soak"
    )
    args = ap.parse_args()
    soak = args.soak_seconds if args.soak_seconds is not None else (10.0 if args.quick else 60.0)
    ref = reference()
    print(f"reference workload (1000 batched 10x10 products): {ref * 1e3:.3f} ms")
    if not args.node_only:
        bench_transfer(ref)
        bench_core(ref, args.quick)
        bench_replay(ref, args.quick)
        bench_replay_memory(ref, args.quick)
        bench_many_absorbers(ref, args.quick)
        bench_hostile_bags(ref, args.quick)
        bench_sensing(ref)
        bench_scale(ref, args.quick)
        if not args.skip_campaign:
            bench_campaign(ref, args.quick)
    if not args.skip_node:
        bench_node(ref, args.quick, soak)
        bench_node_latency(ref, args.quick)
    os.makedirs(os.path.dirname(args.json), exist_ok=True)
    with open(args.json, "w") as fh:
        json.dump(
            {
                "reference_ms": ref * 1e3,
                "figures": ROWS,
                "machine": dict(
                    zip(("sysname", "nodename", "release", "version", "machine"), os.uname())
                ),
                "cpu_count": os.cpu_count(),
            },
            fh,
            indent=2,
        )
    print(f"written {args.json}")


if __name__ == "__main__":
    main()
