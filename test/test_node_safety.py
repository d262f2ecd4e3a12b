"""The node against what an attacker or an integrator does to it, in one process (private
Context, launch-free): stamps ahead of the clock, parameter values that would disable
it, rapid re-tunes, floods, rejected parameters, names and ranges, sim time, a hold."""

import os

import numpy as np
import pytest

from ros_harness import Peer, rclpy  # noqa: F401  (skips without rclpy)

from rotor_pendulum_ros.config import load_config, paper
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.ros.node import EstimatorNode

from helpers import CONFIG_DIR
from ros_harness import set_parameter, wait_retuned

pytestmark = pytest.mark.network  # every test here talks over DDS

TIP = 500.0 * paper.LBF
W0 = paper.OMEGA_360RPM


@pytest.fixture
def rig(tmp_path):
    made = []

    def make(config="paper_table2_spherical.yaml", params=None, files=(), **kw):
        peer = Peer(tmp_path / f"bag{len(made)}")
        args = ["--ros-args", "--params-file", os.path.join(CONFIG_DIR, config)]
        for f in files:
            args += ["--params-file", str(f)]
        for k, v in (params or {}).items():
            args += ["-p", f"{k}:={v}"]
        node = EstimatorNode(context=peer.ctx, cli_args=args, **kw)
        peer.add_node(node)
        made.append((peer, node))
        return peer, node

    yield make
    for peer, node in made:
        node.destroy_node()
        peer.close()


def test_a_far_future_stamp_is_a_fault_and_freezes_nothing(rig):
    peer, node = rig()
    peer.speed(30.0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    from rotor_pendulum_ros.ros.messages import time_msg
    from sensor_msgs.msg import JointState

    m = JointState(name=["main_rotor"], velocity=[20.0])
    m.header.stamp = time_msg((2**31 - 1) * 10**9)
    before = node.session.counts["rejected"]
    peer.pub_speed.publish(m)
    assert peer.spin_until(lambda: node.session.counts["rejected"] > before)
    assert "ahead of the clock" in node.session.last_rejection
    peer.speed(35.0)  # the next ordinary stamp is taken
    out = peer.output_for_newest()
    ref = Estimator(load_config(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml"))).estimate(
        35.0, (0, 0, TIP)
    )
    assert out["v_z"] == ref.root_loads["v_z"]


def test_stamps_are_checked_against_sim_time(rig):
    """With use_sim_time the node's clock is /clock: a stamp 10 s ahead of it is a fault,
    one at it is taken."""
    from rosgraph_msgs.msg import Clock
    from builtin_interfaces.msg import Time

    peer, node = rig(params={"use_sim_time": "true"})
    clock = peer.node.create_publisher(Clock, "/clock", 10)
    assert peer.spin_until(
        lambda: (
            clock.publish(Clock(clock=Time(sec=100)))
            or node.get_clock().now().nanoseconds == 100 * 10**9
        ),
        timeout=10.0,
    )
    peer._stamp = 100 * 10**9 - 10**7
    peer.speed(30.0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    before = node.session.counts["rejected"]
    peer._stamp = 110 * 10**9
    peer.speed(31.0)
    assert peer.spin_until(lambda: node.session.counts["rejected"] > before)
    assert "ahead of the clock" in node.session.last_rejection


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,value,rule",
    [
        ("excitation.frequency", 1e12, "Max: 100000"),  # the advertised range (rclpy refuses)
        ("excitation.harmonic", 1000, "Max: 64"),
        ("max_frequency", 5e4, "work budget"),  # in range, but beyond the budget (ours)
    ],
)
def test_parameter_values_that_would_disable_it_are_refused(rig, name, value, rule):
    peer, node = rig()
    peer.speed(W0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    r = set_parameter(peer, name, value)
    assert not r.successful and rule in r.reason and name in r.reason
    peer.speed(W0)
    assert peer.output_for_newest()  # still answering, the old model
    if rule == "work budget":
        # a refused parameter is not an input rejection: the inputs status stays OK
        assert peer.spin_until(
            lambda: peer.statuses(": node")
            and int(peer.statuses(": node")[-1][2]["parameters_rejected"]) >= 1,
            timeout=5.0,
        )
        assert peer.statuses(": inputs")[-1][0] == 0


@pytest.mark.slow
def test_a_long_modal_computation_is_superseded(rig):
    """max_frequency 5,000 rad/s makes a computation of seconds; set back to 450 while it
    runs, the long one is abandoned (counted) and the natural frequencies of 450 arrive."""
    peer, node = rig()
    peer.speed(W0)
    assert peer.spin_until(lambda: peer.received["natural_frequencies"], timeout=30.0)
    g = node.session.generation
    assert set_parameter(peer, "max_frequency", 5000.0).successful
    wait_retuned(peer, node, g)
    peer.speed(W0 + 1.0)
    assert peer.spin_until(lambda: node.session.modal_due is None)  # the long one runs
    g = node.session.generation
    assert set_parameter(peer, "max_frequency", 450.0).successful
    wait_retuned(peer, node, g)
    n = len(peer.received["natural_frequencies"])
    peer.speed(W0 + 2.0)
    assert peer.spin_until(
        lambda: len(peer.received["natural_frequencies"]) > n
        and max(peer.received["natural_frequencies"][-1].velocity) <= 450.0,
        timeout=60.0,
    )
    assert node.session.counts["modal_abandoned"] >= 1


@pytest.mark.slow
def test_rapid_retunes_do_not_starve_the_outputs(rig):
    """100 station sets sent at once, then rotor speeds one at a time: each speed is
    answered, some while re-tuned models are being built (the old model publishes until
    the new one is ready; a newer set supersedes a build), and in the end the last
    station is in service.  Counted by events, not by time."""
    peer, node = rig()
    peer.speed(W0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = peer.node.create_client(SetParameters, "/rotor_vibration_estimator/set_parameters")
    assert cli.wait_for_service(timeout_sec=30.0)
    while_building = []
    peer.node.create_subscription(
        type(peer.received["root_loads/real"][0]),
        "root_loads/real",
        lambda m: while_building.append(node.live.building),
        100,
    )
    futures = [
        cli.call_async(
            SetParameters.Request(
                parameters=[
                    Parameter("absorbers.pendulum.station", value=1.2 + 0.005 * k)
                    .to_parameter_msg()
                ]
            )
        )
        for k in range(100)
    ]
    assert peer.spin_until(lambda: node.session.counts["retunes"] >= 1, timeout=60)
    answered = 0
    while node.live.building or answered < 5:
        peer.speed(W0 + 0.001 * answered)
        peer.output_for_newest(timeout=60)  # every speed is answered
        answered += 1
    assert peer.spin_until(lambda: all(f.done() for f in futures), timeout=60)
    assert all(f.result().results[0].successful for f in futures)
    # the outputs went on while models were built (the first set starts a build that the
    # speeds above overlap: one estimate takes milliseconds, one build tens of them)
    assert any(while_building), (answered, len(while_building))
    wait_retuned(peer, node, 0)
    assert node.estimator.config.absorbers[0].station == pytest.approx(1.2 + 0.005 * 99)


def test_a_flood_is_reported(rig):
    """10,000 rotor speeds sent without letting the node take them: most overflow the
    queue; /diagnostics says so (WARN, lost inputs counted from the sequence numbers)."""
    peer, node = rig()
    peer.speed(W0)
    peer.spin(0.5)
    for i in range(10_000):
        peer.speed(W0)
    assert peer.spin_until(
        lambda: any(s[0] == 1 and "cannot keep up" in s[1] for s in peer.statuses(": inputs")),
        timeout=10.0,
    )
    st = [s for s in peer.statuses(": inputs") if "cannot keep up" in s[1]][-1]
    assert int(st[2]["lost"]) > 5000
    assert "rotor_speed_rate_hz" in st[2]


def test_names_hardware_id_ranges_and_sim_time(rig):
    peer, node = rig(node_name="est_a", namespace="/rotor1")
    peer.spin(1.2)
    names = {n for arr in peer.received["/diagnostics"] for n in (s.name for s in arr.status)}
    assert {"/rotor1/est_a: inputs", "/rotor1/est_a: estimate", "/rotor1/est_a: node"} <= names
    hw = {s.hardware_id for arr in peer.received["/diagnostics"] for s in arr.status}
    assert hw == {"rotor1"}
    # ranges from the schema's structured rule (the span resolved)
    from rcl_interfaces.srv import DescribeParameters

    cli = peer.node.create_client(DescribeParameters, "/rotor1/est_a/describe_parameters")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(
        DescribeParameters.Request(
            names=[
                "absorbers.pendulum.station",
                "resonance_margin",
                "frequency_tolerance",
                "excitation.harmonic",
            ]
        )
    )
    assert peer.spin_until(fut.done, timeout=5.0)
    d = {x.name: x for x in fut.result().descriptors}
    span = load_config(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml")).blade.span
    r = d["absorbers.pendulum.station"].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, pytest.approx(span))
    assert d["resonance_margin"].floating_point_range[0].to_value == 1.0
    assert d["frequency_tolerance"].floating_point_range[0].to_value == 100.0
    assert d["excitation.harmonic"].integer_range[0].to_value == 64
    # use_sim_time is rclpy's and settable
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    sp = peer.node.create_client(SetParameters, "/rotor1/est_a/set_parameters")
    assert sp.wait_for_service(timeout_sec=5.0)
    fut = sp.call_async(
        SetParameters.Request(
            parameters=[Parameter("use_sim_time", value=True).to_parameter_msg()]
        )
    )
    assert peer.spin_until(fut.done, timeout=5.0)
    assert fut.result().results[0].successful
    assert node.get_parameter("use_sim_time").value is True


def test_an_unknown_key_refuses_the_start(tmp_path):
    peer = Peer(tmp_path / "b")
    try:
        from rotor_pendulum_ros.core.errors import ConfigError

        with pytest.raises(ConfigError, match="blade.hub_ofset"):
            EstimatorNode(
                context=peer.ctx,
                cli_args=[
                    "--ros-args",
                    "--params-file",
                    os.path.join(CONFIG_DIR, "paper_table2_blade.yaml"),
                    "-p",
                    "blade.hub_ofset:=0.1",
                ],
            )
    finally:
        peer.close()


@pytest.mark.slow
def test_natural_frequencies_follow_a_hold(rig):
    """A run-up 30 -> 37.4 rad/s leaves the last recomputation at some W_l within the
    0.5 rad/s tolerance below 37.4; the rotor then holds at W_l + 0.3 (inside the
    tolerance, so no recomputation is due by distance).  Once the speed has held for
    modes_hold (0.5 s), the frequencies are those of the held speed, as replay computes
    them from the same stamps."""
    peer, node = rig()
    for W in np.arange(30.0, 37.45, 0.1):
        peer.speed(W)
        peer.spin(0.01)

    def last_speed():
        m = peer.received["natural_frequencies"]
        return m[-1].velocity[0] / m[-1].position[0] if m else 0.0

    assert peer.spin_until(lambda: last_speed() > 37.4 - 0.5 - 1e-9, timeout=30)
    peer.spin(1.0)  # nothing further is due
    W_l = last_speed()
    assert 36.9 - 1e-9 < W_l <= 37.4 + 1e-9
    held = W_l + 0.3
    for _ in range(30):  # 1.5 s of stamps at the held speed: past modes_hold (by stamps)
        peer._stamp += 50_000_000
        peer.speed(held)
        peer.spin(0.01)
    assert peer.spin_until(lambda: last_speed() == pytest.approx(held, rel=1e-9), timeout=60)


def test_the_duplicate_status_clears_when_the_duplicate_has_gone(rig, monkeypatch):
    """Another node of this name on the graph after the start turns the ``node`` status
    ERROR; once it has left, the status is OK again (it stayed ERROR for good)."""
    from rotor_pendulum_ros.ros import node as node_module

    monkeypatch.setattr(node_module, "DUPLICATE_WINDOW", 0.0)  # past the start's refusal
    peer, node = rig(params={"diagnostics_period": 0.1})
    twin = rclpy.create_node("rotor_vibration_estimator", context=peer.ctx)

    def level_now(want):
        return lambda: peer.statuses(": node") and peer.statuses(": node")[-1][0] == want

    assert peer.spin_until(level_now(2), timeout=30)
    assert "another node named" in peer.statuses(": node")[-1][1]
    twin.destroy_node()
    assert peer.spin_until(level_now(0), timeout=30)
    assert not node.refused


def _describe(peer, fqn, names=None):
    """{name: descriptor} of ``fqn``'s parameters as ``ros2 param describe`` gets them
    (every listed one when ``names`` is None)."""
    from rcl_interfaces.srv import DescribeParameters, ListParameters

    if names is None:
        cli = peer.node.create_client(ListParameters, f"{fqn}/list_parameters")
        assert cli.wait_for_service(timeout_sec=5.0)
        fut = cli.call_async(ListParameters.Request())
        assert peer.spin_until(fut.done, timeout=5.0)
        names = list(fut.result().result.names)
    cli = peer.node.create_client(DescribeParameters, f"{fqn}/describe_parameters")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(DescribeParameters.Request(names=names))
    assert peer.spin_until(fut.done, timeout=5.0)
    return {d.name: d for d in fut.result().descriptors}


def test_every_parameter_is_listed_with_its_type_and_range(rig):
    """harmonic_orders (default []) is listed with its type (it was not declared when empty,
    so neither listed nor settable) and every parameter can be got at once, as ``ros2 param
    dump`` does (a statically typed unset parameter makes rclpy answer such a request with no
    values at all); loss factor and load amplitudes advertise the ranges of their rules
    (docs/configuration.md: loss_factor in [0, 1], l_z in [0, 1e9]); and every numeric key
    whose rule has a lower bound advertises a range."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters

    from rotor_pendulum_ros.config.schema import schema_entry

    peer, node = rig()
    fqn = "/rotor_vibration_estimator"
    d = _describe(peer, fqn)
    assert "int[]" in d["harmonic_orders"].additional_constraints
    cli = peer.node.create_client(GetParameters, f"{fqn}/get_parameters")
    assert cli.wait_for_service(timeout_sec=5.0)
    fut = cli.call_async(GetParameters.Request(names=sorted(d)))
    assert peer.spin_until(fut.done, timeout=5.0)
    got = dict(zip(sorted(d), fut.result().values))
    assert len(got) == len(d) and got["harmonic_orders"].type == ParameterType.PARAMETER_NOT_SET
    r = d["blade.loss_factor"].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 1.0)
    r = d["loads.tip.l_z"].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 1e9)
    scalar = {ParameterType.PARAMETER_DOUBLE: "floating_point_range",
              ParameterType.PARAMETER_INTEGER: "integer_range"}
    unranged = [
        name
        for name, x in d.items()
        if x.type in scalar
        and (e := schema_entry(name)) is not None
        and e.lo is not None
        and "NaN" not in e.extra
        and not getattr(x, scalar[x.type])
    ]
    assert unranged == []
    assert node.session.estimator.orders == (4,)  # unset harmonic_orders: none besides 4/rev


def test_a_value_outside_an_advertised_range_is_refused_with_the_rule(tmp_path):
    """rclpy enforces an advertised range itself; the rule speaks first (the key, the value
    and the range; not rclpy's exception text)."""
    from rotor_pendulum_ros.core.errors import ConfigError

    peer = Peer(tmp_path / "b")
    try:
        with pytest.raises(ConfigError) as e:
            EstimatorNode(
                context=peer.ctx,
                cli_args=[
                    "--ros-args",
                    "--params-file",
                    os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml"),
                    "-p",
                    "blade.loss_factor:=2.0",
                ],
            )
        assert e.value.field == "blade.loss_factor" and "0 <= x <= 1" in str(e.value)
        assert "Exception" not in str(e.value)
    finally:
        peer.close()


def test_qos_overrides_apply_and_the_ones_not_taken_are_reported(rig, tmp_path):
    """A params file's ``qos_overrides`` (rclpy's QoSOverridingOptions: history, depth,
    reliability per resolved topic) change the node's own subscriptions and publishers, the
    recording stores the publishers as made, and overrides no entity takes (another topic,
    a policy the node does not override) are named, never silently dropped (they were all
    ignored without a word)."""
    import yaml
    from rclpy.qos import ReliabilityPolicy

    over = tmp_path / "qos.yaml"
    over.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"qos_overrides": {
        "/rotor_speed": {"subscription": {"depth": 7, "reliability": "reliable"}},
        "/root_loads/real": {"publisher": {"depth": 3}},
        "/no_such_topic": {"publisher": {"depth": 3}},
        "/natural_frequencies": {"publisher": {"durability": "volatile"}},
    }}}}))
    bag = tmp_path / "rec"
    peer, node = rig(files=[over], params={"record_path": str(bag)})
    (speed,) = [s for s in node._subs if s.topic_name == "/rotor_speed"]
    assert speed.qos_profile.depth == 7
    assert speed.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert node.pubs["root_loads/real"].qos_profile.depth == 3
    assert node.pubs["root_loads/imag"].qos_profile.depth == 10  # the contract's
    assert node._unused_qos_overrides() == [
        "qos_overrides./natural_frequencies.publisher.durability",
        "qos_overrides./no_such_topic.publisher.depth",
    ]
    # the peer's best-effort speeds no longer reach a reliable subscription: a reliable
    # publisher does, once matched
    from rclpy.event_handler import PublisherEventCallbacks
    from sensor_msgs.msg import JointState

    matched = []
    peer.pub_speed = peer.node.create_publisher(
        JointState, "rotor_speed", 10,
        event_callbacks=PublisherEventCallbacks(matched=lambda e: matched.append(e)),
    )
    assert peer.spin_until(lambda: any(e.current_count for e in matched)), "never matched"
    peer.speed(W0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    node.destroy_node()
    import yaml as y

    meta = y.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["topics_with_message_count"]
    }
    assert [p["depth"] for p in qos["/root_loads/real"]] == [3]
    assert [p["depth"] for p in qos["/root_loads/imag"]] == [10]


def test_a_qos_override_rclpy_cannot_apply_is_a_config_error(tmp_path):
    """A bad value (rclpy's own error is a KeyError naming no key) refuses the start with
    the key, the value and the rule."""
    import yaml

    from rotor_pendulum_ros.core.errors import ConfigError

    for policy, value, rule in (("reliability", "sometimes", "reliable, best_effort"),
                                ("depth", 0, "[1, 100000]")):
        over = tmp_path / f"{policy}.yaml"
        over.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"qos_overrides": {
            "/rotor_speed": {"subscription": {policy: value}}}}}}))
        peer = Peer(tmp_path / policy)
        try:
            with pytest.raises(ConfigError) as e:
                EstimatorNode(
                    context=peer.ctx, cli_args=["--ros-args", "--params-file", str(over)]
                )
            assert e.value.field == f"qos_overrides./rotor_speed.subscription.{policy}"
            assert rule in str(e.value)
        finally:
            peer.close()


def test_the_managed_node_says_cleanup_and_configure_not_restart(tmp_path):
    """A configured managed node refuses blade data with the way to change it that works
    without a restart: cleanup, set, configure."""
    from rclpy.parameter import Parameter

    from rotor_pendulum_ros.ros.lifecycle import ManagedEstimatorNode

    peer = Peer(tmp_path / "b")
    node = ManagedEstimatorNode(context=peer.ctx, cli_args=["--ros-args"])
    try:
        node.trigger_configure()
        gj = list(node.get_parameter("blade.gj").value)
        (r,) = node.set_parameters([Parameter("blade.gj", value=[2 * g for g in gj])])
        assert not r.successful
        assert "cleanup" in r.reason and "configure" in r.reason and "restart" not in r.reason
        node.trigger_cleanup()
        (r,) = node.set_parameters([Parameter("blade.gj", value=[2 * g for g in gj])])
        assert r.successful, r.reason
        # harmonic_orders is declared unset (dynamically typed, for rclpy's sake): the node
        # checks the type of what is set itself
        from rotor_pendulum_ros.ros.params import type_rule

        assert "int[]" in type_rule("harmonic_orders", ["five"])
        assert type_rule("harmonic_orders", [3, 5]) is None
    finally:
        node.destroy_node()
        peer.close()


def test_the_bag_holds_every_input_taken_and_every_output_sent(rig, tmp_path):
    """With record_path set, 300 rotor speeds at 200 Hz in real time: the bag holds every
    speed the node took (all 300 on an unloaded machine) and, topic by topic, every message
    the node published (its own outputs are recorded as it sends them, not subscribed
    back)."""
    import time as _time

    from rotor_pendulum_ros.io.bag import BagReader

    bag = tmp_path / "rec"
    peer, node = rig(params={"record_path": str(bag)})
    published = {}
    for topic, pub in node.pubs.items():

        def counting(msg, _pub=pub, _topic=topic, _orig=pub.publish):
            published[_topic] = published.get(_topic, 0) + 1
            return _orig(msg)
        pub.publish = counting
    counts = node.session.counts
    start = _time.monotonic()
    for i in range(300):
        peer.speed(W0 + 0.001 * i)
        due = start + (i + 1) * 0.005
        peer.spin_until(lambda: _time.monotonic() >= due, timeout=1.0)
    # every speed taken or counted lost (best effort: a loaded machine may drop some; the
    # last one's loss would not show in the sequence numbers)
    assert peer.spin_until(
        lambda: counts["rotor_speed_in"] + counts["lost"] >= 299, timeout=30.0
    ), counts
    peer.spin(0.5)
    taken = counts["rotor_speed_in"]
    sent = {node.resolve_topic_name(t): n for t, n in published.items()}
    node.destroy_node()
    with BagReader(str(bag)) as r:
        inbag = {}
        for m in r.messages():
            inbag[m.topic] = inbag.get(m.topic, 0) + 1
    # the recorder takes the inputs on a subscription of its own: on a loaded machine it
    # may keep speeds the estimate's subscription lost (seen: 300 recorded, 203 taken),
    # never fewer than it took
    assert 0 < taken <= inbag.get("/rotor_speed", 0) <= 300
    assert sent.get("/root_loads/real", 0) > 0
    for topic, n in sent.items():
        assert inbag.get(topic, 0) == n, (topic, n, inbag)


def test_throttled_lines_are_dropped_before_rclpys_logger(rig, monkeypatch):
    """A storm of rejected inputs or parameter sets logs one line a LOG_THROTTLE, the next
    saying how many were left out; the others never reach rclpy's logger, which finds its
    caller's source line (about 3 ms) before its own throttle drops a line."""
    import rotor_pendulum_ros.ros.node as N

    peer, node = rig()
    calls = []

    class Logger:
        def __getattr__(self, level):
            return lambda text, **kw: calls.append((level, text, kw))

    monkeypatch.setattr(node, "get_logger", lambda: Logger())
    monkeypatch.setattr(N, "LOG_THROTTLE", 30.0)
    for k in range(100):
        node.log("warn", f"rejected: input {k}", throttle=True)
    node.log("info", "re-tune accepted (x=1)", throttle=True)  # another kind: its own line
    node.log("warn", "not throttled")
    assert calls == [
        ("warn", "rejected: input 0", {}),
        ("info", "re-tune accepted (x=1)", {}),
        ("warn", "not throttled", {}),
    ]
    monkeypatch.setattr(N, "LOG_THROTTLE", 0.0)
    node.log("warn", "rejected: input 100", throttle=True)
    assert calls[-1][1].startswith("rejected: input 100 (99 more like it in the last ")


def test_fifty_publishers_losses_are_counted(rig):
    """50 publishers on rotor_speed each send one message the node takes, then 99 more
    while the node is not spun: its keep-last queue of 100 keeps the last two of each, and
    the sequence-number gaps count the other 4,850 as lost (the publishers tell themselves
    apart by their numbers only: the inputs status names them and says "at least").  A
    tracker of 8 streams, first fit, counts 776 of them."""
    from ros_harness import SENSOR
    from sensor_msgs.msg import JointState
    from rotor_pendulum_ros.ros.messages import time_msg

    peer, node = rig()
    pubs = [peer.node.create_publisher(JointState, "rotor_speed", SENSOR) for _ in range(50)]
    assert peer.spin_until(
        lambda: node.count_publishers("rotor_speed") >= 51
        and all(p.get_subscription_count() >= 1 for p in pubs),
        timeout=30.0,
    )

    def round_():
        for p in pubs:
            m = JointState(name=["main_rotor"], velocity=[W0])
            m.header.stamp = time_msg(peer.next_stamp())
            p.publish(m)

    round_()
    assert peer.spin_until(lambda: node.session.counts["rotor_speed_in"] >= 50, timeout=30.0)
    for _ in range(99):
        round_()
    assert peer.spin_until(lambda: node.session.counts["rotor_speed_in"] >= 150, timeout=30.0)
    peer.spin(0.2)
    taken = node.session.counts["rotor_speed_in"]
    assert taken == 150
    n = len(peer.statuses(": inputs"))
    assert peer.spin_until(lambda: len(peer.statuses(": inputs")) > n, timeout=30.0)
    st = peer.statuses(": inputs")[-1]  # made after the last was taken
    assert int(st[2]["lost"]) == 4850
    assert int(st[2]["publishers[rotor_speed]"]) >= 50
    warned = [s[1] for s in peer.statuses(": inputs") if "cannot keep up" in s[1]]
    assert warned and all(
        "at least" in w and "publishers on rotor_speed" in w for w in warned
    ), warned


def test_the_recording_is_written_off_the_executor(rig, tmp_path):
    """The bag's writer (MCAP packing, chunk compression, flushes) runs on the recorder's
    own thread: the executor's callbacks and the estimate's publisher only queue what they
    received or sent (writing in those threads holds up the inputs: under load it takes
    the node's p99 latency to several times the echo node's).  Closing writes everything queued."""
    import threading

    bag = tmp_path / "rec"
    peer, node = rig(params={"record_path": str(bag)})
    writer = node.recorder.writer
    threads = []
    orig = writer.write

    def write(*a, **kw):
        threads.append(threading.current_thread().name)
        return orig(*a, **kw)

    writer.write = write
    for i in range(50):
        peer.speed(W0 + 0.001 * i)
        peer.spin(0.005)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    node.destroy_node()
    assert threads and set(threads) == {"bag-write"}
    assert sum(writer.counts.values()) == len(threads)


def test_a_recording_that_falls_behind_says_so(rig, tmp_path, monkeypatch):
    """A writer that cannot keep up (a stalled disk; here a queue limit of 0) drops what
    does not fit, counts it and turns the node status ERROR "recording incomplete"; the
    estimates go on."""
    import rotor_pendulum_ros.ros.recorder as R

    monkeypatch.setattr(R, "QUEUE_LIMIT", 0)
    peer, node = rig(params={"record_path": str(tmp_path / "rec")})
    peer.speed(W0)
    peer.load(l_z=TIP)
    peer.output_for_newest()
    assert node.recorder.dropped > 0
    assert peer.spin_until(
        lambda: any(s[0] == 2 and "recording incomplete" in s[1] and "dropped" in s[1]
                    for s in peer.statuses(": node")),
        timeout=30.0,
    )
