"""The main job: the node on the embedded default, the sample bag played into it over DDS,
its outputs recorded, then the replay analysis of the same bag for comparison.

``rotor-pendulum demo [--bag BAG] [--rate X] [--out DIR]``

1. start ``rotor_vibration_estimator`` as its own process (isolated ROS_DOMAIN_ID,
   localhost discovery) on the embedded default config (the paper's Table 2 blade with its
   spherical pendulum);
2. play the bag's ``rotor_speed`` and ``harmonic_load`` messages (their recorded bytes)
   at ``rate`` times real time;
3. record the inputs as played and the node's outputs as received to ``DIR/live_bag``
   (rosbag2, MCAP);
4. stop the node with SIGINT (it exits 0), then replay the bag offline into ``DIR/replay``
   (outputs bag, CSV, plots) and print where everything is.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from .. import contract
from ..io.bag import BagReader

#: the input topics the demo plays from the bag
PLAYED = ("rotor_speed", "harmonic_load")
#: what the demo records: the two inputs it plays and the node's principal outputs
TOPICS = {
    **{t: mt for t, mt in contract.input_topics().items() if t in PLAYED},
    **contract.output_topics(),
}


def run_demo(bag, out, rate=4.0, config=None, stream=sys.stdout, force=False):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from . import qos as Q
    from .recorder import TopicRecorder

    os.makedirs(out, exist_ok=True)
    live = os.path.join(out, "live_bag")
    _clear_own_bag(live, force)
    env = dict(os.environ)
    # the user's domain if set, else one of this process's own (printed below)
    domain = os.environ.get("ROS_DOMAIN_ID") or str(1 + os.getpid() % 100)
    env.update({"ROS_DOMAIN_ID": domain, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    os.environ.update({"ROS_DOMAIN_ID": domain, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    cmd = [sys.executable, "-m", "rotor_pendulum_ros.ros.entry"]
    if config:
        cmd += ["--ros-args", "--params-file", config]
    with BagReader(bag, set(PLAYED)) as reader:  # before the node: a bad bag starts nothing
        msgs = [(m.log_time, m.topic.lstrip("/"), m.msgtype, m.data) for m in reader.messages()]
    ctx = Context()
    rclpy.init(context=ctx)
    peer = rclpy.create_node("rotor_pendulum_player", context=ctx)
    pubs = {
        "rotor_speed": peer.create_publisher(
            JointState, "rotor_speed", Q.profile("rotor_speed")
        ),
        "harmonic_load": peer.create_publisher(
            WrenchStamped, "harmonic_load", Q.profile("harmonic_load")
        ),
    }
    rec = TopicRecorder(peer, live, TOPICS, sent=PLAYED)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(peer)
    node = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True,
        preexec_fn=_stop_with_parent,
    )
    try:
        # inside the try: a closed stdout (demo | head) must still stop the node
        stream.write(
            f"node started (pid {node.pid}, ROS_DOMAIN_ID {domain}); playing {len(msgs)} "
            f"messages from {bag} at {rate:g}x\n"
        )

        # wait until the node has joined the graph both ways: its subscriptions see our
        # publishers and our recorder sees its publishers (best effort and volatile
        # outputs sent before that are lost); the inputs we play are recorded as sent
        def ready():
            return (
                peer.count_subscribers("rotor_speed") >= 1
                and peer.count_subscribers("harmonic_load") >= 1
                and peer.count_publishers("root_loads/real") >= 1
                and peer.count_publishers("natural_frequencies") >= 1
            )

        t_end = time.monotonic() + 30.0
        while time.monotonic() < t_end and not ready():
            ex.spin_once(timeout_sec=0.05)
        if not ready():
            raise RuntimeError("the node did not come up: " + _drain(node))
        t_settle = time.monotonic() + 1.0
        while time.monotonic() < t_settle:
            ex.spin_once(timeout_sec=0.05)
        t0_bag = msgs[0][0] if msgs else 0
        t0 = time.monotonic()
        for i, (t, topic, _, data) in enumerate(msgs):
            due = t0 + (t - t0_bag) * 1e-9 / rate
            while True:
                now = time.monotonic()
                if now >= due:
                    break
                ex.spin_once(timeout_sec=min(0.005, due - now))
            pubs[topic].publish(data)  # the recorded CDR bytes, as they were
            rec.record_sent(topic, data)
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.02)
    finally:
        node.send_signal(signal.SIGINT)
        try:
            rc = node.wait(timeout=20)
        except subprocess.TimeoutExpired:
            node.kill()
            rc = node.wait()
        rec.close()
        ex.shutdown()
        peer.destroy_node()
        rclpy.try_shutdown(context=ctx)
    counts = rec.counts
    stream.write(
        f"node stopped with exit status {rc}; recorded to {live}: "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
        + "\n"
    )
    return live, rc, counts


def _stop_with_parent():
    """In the node's child before its exec (Linux): SIGINT it when this process dies, by
    any signal, SIGKILL included -- the node is in a session of its own (no terminal's
    Ctrl-C reaches it) and would otherwise be left running."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGINT))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the demo's finally still stops it on every exit it survives


def _clear_own_bag(path, force):
    """Make room for the live recording: refuse an existing folder unless ``force``, and
    then remove only a recording this command made (metadata.yaml + live_bag_0.mcap)."""
    from ..replay import ReplayError

    if not os.path.lexists(path):
        return
    if not force:
        raise ReplayError(
            f"{path} exists: the demo never overwrites; use --force to replace the demo's own "
            "earlier recording, or another --out"
        )
    own = {"metadata.yaml", "live_bag_0.mcap"}
    present = set(os.listdir(path)) if os.path.isdir(path) else {"?"}
    if present - own:
        raise ReplayError(
            f"{path} holds files the demo did not write ({', '.join(sorted(present - own)[:5])}): "
            "not replaced even with --force"
        )
    for f in present:
        os.remove(os.path.join(path, f))
    os.rmdir(path)


def _drain(proc):
    try:
        proc.kill()
        out, _ = proc.communicate(timeout=5)
        return out.decode(errors="replace")[-2000:]
    except Exception:
        return ""
