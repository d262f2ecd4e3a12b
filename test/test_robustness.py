"""Robustness: property-based core tests, config fuzzing, topic fuzzing against the node,
signals while recording, unwritable output."""

import math
import os
import random
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from rotor_pendulum_ros.core import Absorber, Blade, BladeSystem, ConfigError, modal_analysis
from rotor_pendulum_ros.config import config_from_parameters, paper, flat_parameters
from rotor_pendulum_ros.config.schema import schema_entry

from helpers import CONFIG_DIR
from helpers import run

pos = st.floats(min_value=0.1, max_value=10.0)


@st.composite
def blades(draw):
    span = draw(st.floats(min_value=2.0, max_value=8.0))
    n = draw(st.integers(min_value=2, max_value=4))
    inner = sorted(
        draw(
            st.lists(
                st.floats(min_value=0.05, max_value=0.95),
                min_size=n - 2,
                max_size=n - 2,
                unique=True,
            )
        )
    )
    stations = [0.0] + [span * f for f in inner] + [span]

    def table(lo, hi):
        return [draw(st.floats(min_value=lo, max_value=hi)) for _ in stations]

    return Blade(
        span=span,
        hub_offset=draw(st.floats(min_value=0.0, max_value=1.0)),
        stations=stations,
        mass=table(3.0, 20.0),
        ei_flap=table(3e4, 3e5),
        ei_chord=table(3e5, 5e6),
        gj=table(2e4, 2e5),
        mk1_sq=table(0.0, 0.02),
        mk2_sq=table(0.05, 0.4),
        cg_offset=table(-0.03, 0.03),
        pretwist=table(-0.25, 0.05),
        collective=math.radians(draw(st.floats(min_value=0, max_value=12))),
    )


@st.composite
def absorbers(draw, span):
    out = []
    for i in range(draw(st.integers(min_value=0, max_value=2))):
        kind = draw(st.sampled_from(["spherical", "simple", "mass"]))
        out.append(
            Absorber(
                f"a{i}",
                kind,
                draw(st.floats(min_value=0.1 * span, max_value=span)),
                draw(st.floats(min_value=0.0, max_value=8.0)),
                draw(st.floats(min_value=0.05, max_value=0.3)) if kind != "mass" else 0.0,
                eta=draw(st.floats(min_value=-0.1, max_value=0.1)),
                zeta=draw(st.floats(min_value=-0.25, max_value=0.25)),
            )
        )
    return out


def _first_flap_band(blade, W):
    """A band sure to hold the first flap mode: twice the Southwell estimate
    omega^2 = omega_0^2 + K Omega^2 with omega_0 = 3.516 sqrt(EI/m)/R^2 from the stiffest
    EI and the lightest m of the tables and K = 3 (at least the uniform cantilever's 1.17
    plus the hub offset's share for e/R <= 0.5)."""
    w0 = (
        3.516 * math.sqrt(float(np.max(blade.ei_flap)) / float(np.min(blade.mass))) / blade.span**2
    )
    return 2.0 * math.sqrt(w0**2 + 3.0 * W**2) + 10.0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_valid_blades_give_finite_sorted_frequencies(data):
    """Valid blades and absorbers: no exception at all, finite sorted frequencies, F/C/T
    labels, and a flap mode in a band sure to hold the first one.  Two frequencies are
    equal only where a root is repeated (a blade of equal flap and chord stiffness at
    rest, no twist: its flap and lag modes coincide), each with its own shape."""
    blade = data.draw(blades())
    abs_ = data.draw(absorbers(blade.span))
    W = data.draw(st.floats(min_value=0.0, max_value=50.0))
    top = _first_flap_band(blade, W)
    res = modal_analysis(BladeSystem(blade, abs_, W, top), top)
    f = res.frequencies
    assert np.all(np.isfinite(f)) and np.all(np.diff(f) >= 0)
    assert all(m.label in "FCT" for m in res.modes)
    assert any(m.label == "F" for m in res.modes), (
        top,
        [(m.frequency, m.label) for m in res.modes],
    )


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blade=blades(),
    W=st.floats(min_value=0.0, max_value=30.0),
    dW=st.floats(min_value=2.0, max_value=20.0),
)
def test_flap_frequency_rises_with_rotor_speed(blade, W, dW):
    """Centrifugal stiffening: the first flap mode of a blade without absorbers rises (and
    is found at both speeds, in a band sure to hold it)."""
    f = []
    top = _first_flap_band(blade, W + dW)
    for speed in (W, W + dW):
        res = modal_analysis(BladeSystem(blade, [], speed, top), top)
        flap = [m.frequency for m in res.modes if m.label == "F"]
        assert flap, (speed, top, [(m.frequency, m.label) for m in res.modes])
        f.append(flap[0])
    assert f[1] > f[0]


BAD_VALUES = {
    "mass": -1.0,
    "ei_flap": 0.0,
    "ei_chord": float("nan"),
    "gj": float("inf"),
    "mk1_sq": -0.1,
}


@settings(max_examples=40, deadline=None)
@given(field=st.sampled_from(sorted(BAD_VALUES)), where=st.integers(min_value=0, max_value=1))
def test_random_invalid_blades_raise_the_typed_error_naming_the_field(field, where):
    kw = dict(
        span=5.0,
        hub_offset=0.0,
        stations=[0.0, 5.0],
        mass=[10.0, 10.0],
        ei_flap=[1e5, 1e5],
        ei_chord=[1e6, 1e6],
        gj=[5e4, 5e4],
        mk1_sq=[0.01, 0.01],
        mk2_sq=[0.1, 0.1],
        cg_offset=[0.0, 0.0],
        pretwist=[0.0, 0.0],
    )
    vals = list(kw[field])
    vals[where] = BAD_VALUES[field]
    kw[field] = vals
    with pytest.raises(ConfigError) as e:
        Blade(**kw)
    assert f"blade.{field}" in str(e.value)


@settings(max_examples=30, deadline=None)
@given(
    station=st.one_of(st.floats(max_value=0.0), st.floats(min_value=5.0001, max_value=1e6)),
    length=st.floats(max_value=0.0),
)
def test_random_invalid_absorbers_raise_the_typed_error(station, length):
    b = Blade(
        span=5.0,
        hub_offset=0.0,
        stations=[0.0, 5.0],
        mass=10.0,
        ei_flap=1e5,
        ei_chord=1e6,
        gj=5e4,
        mk1_sq=0.01,
        mk2_sq=0.1,
        cg_offset=0.0,
        pretwist=[0.0, 0.0],
    )
    with pytest.raises(ConfigError, match="absorbers.p.length"):
        Absorber("p", "simple", 1.0, 1.0, length)
    with pytest.raises(ConfigError, match="absorbers.p.station"):
        BladeSystem(b, [Absorber("p", "simple", station, 1.0, 0.1)], 30.0, 100.0)


# -- config fuzzing ---------------------------------------------------------------------------
def _base():
    return flat_parameters(paper.cases()["paper_table2_spherical"])


def mutations(key, value):
    """(label, new value or DELETE, must_fail) for one key."""
    from rotor_pendulum_ros.core.rules import REQUIRED

    entry = schema_entry(key)
    required = entry is not None and entry.default is REQUIRED
    out = [("missing", "DELETE", required), ("nan", float("nan"), True)]
    if isinstance(value, list):
        out += [("wrong_type", "abc", True), ("empty", [], True), ("scalar", 5.0, True)]
        if all(isinstance(v, (int, float)) for v in value):
            neg = entry is not None and entry.rule.startswith((">", "from 0"))
            out.append(("negative", [-1.0] * len(value), bool(neg)))
            if key == "blade.stations":
                out.append(("unsorted", list(reversed(value)), True))
    elif isinstance(value, str):
        out += [("wrong_type", 3.5, True), ("unknown_kind", "bifilar", key.endswith(".type"))]
    elif isinstance(value, (int, float)):
        out += [("wrong_type", "abc", True), ("list", [1.0, 2.0], True)]
        neg = entry is not None and (entry.rule.startswith((">", "0 <", "0 <=")))
        out.append(("negative", -1.0, bool(neg)))
    return out


def test_config_fuzzing_every_key():
    """Each key of the paper config replaced by a wrong type, a missing value, NaN, a
    negative, an empty table, an unsorted table: a one-line ConfigError naming that key
    whenever the value breaks the key's rule (SCHEMA), and no other exception ever."""
    base = _base()
    must, refused = [], []
    for key, value in base.items():
        for label, new, must_fail in mutations(key, value):
            p = dict(base)
            if new == "DELETE":
                p.pop(key)
            else:
                p[key] = new
            try:
                config_from_parameters(p)
            except ConfigError as exc:
                msg = str(exc)
                assert "\n" not in msg
                names = (key, f"{key.rsplit('.', 1)[0]}.names") if label == "missing" else (key,)
                assert any(n in msg for n in names), (key, label, msg)
                refused.append((key, label))
                continue
            assert not must_fail, f"{key} {label}: accepted silently"
        must += [(key, label) for label, _, mf in mutations(key, value) if mf]
    assert set(must) <= set(refused) and len(must) > 100


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize(
    "key,value",
    [
        ("blade.gj", "abc"),
        ("blade.stations", [6.604, 0.0]),
        ("absorbers.pendulum.mass", float("nan")),
        ("rotor_speed", None),
        ("loads.tip.l_z", -1.0),
        ("blade.mass", []),
    ],
)
def test_config_fuzzing_through_the_cli(tmp_path, key, value):
    params = yaml.safe_load(open(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml")))
    body = params["/**"]["ros__parameters"]
    d = body
    parts = key.split(".")
    for k in parts[:-1]:
        d = d[k]
    d[parts[-1]] = value
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(params))
    p = run("modes", str(path), "--json")
    assert p.returncode == 2 and key in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def _blade_table(b, n):
    span = b["span"]
    for k in list(b):
        if isinstance(b[k], list):
            b[k] = (
                [round(i * span / (n - 1), 6) for i in range(n)]
                if k == "stations"
                else [b[k][0]] * n
            )


def _pendulums(p, n):
    """The config's pendulum split into ``n`` equal ones over the outer 80 % of the span."""
    ab = p["absorbers"]
    base = ab[ab["names"][0]]
    R = p["blade"]["span"]
    names = [f"p{i}" for i in range(n)]
    p["absorbers"] = {"names": names}
    for i, name in enumerate(names):
        p["absorbers"][name] = dict(
            base, station=round(0.2 * R + 0.8 * R * (i + 0.5) / n, 4), mass=base["mass"] / n
        )


HOSTILE = {  # the configs that hung, took gigabytes or gave tracebacks
    "mass_1e12": (
        lambda p: p["blade"].update(mass=[1.0e12] * len(p["blade"]["mass"])),
        "blade.mass",
    ),
    "max_frequency_1e6": (lambda p: p.update(max_frequency=1.0e6), "max_frequency"),
    # within the rule's range but beyond the work budget: the node refused them in 5 s,
    # the command line searched for 20 minutes and more (one budget for both now)
    "max_frequency_1e5": (lambda p: p.update(max_frequency=1.0e5), "max_frequency"),
    "max_frequency_6e4": (lambda p: p.update(max_frequency=6.0e4), "max_frequency"),
    # 64 pendulums (the rules' maximum): 9 GB and no answer in minutes; 32: 3.9 GB, 54 s.
    # The work budget counts the unknowns (133 and 69) and refuses both before any search
    "64_pendulums": (lambda p: _pendulums(p, 64), "absorbers.names"),
    "32_pendulums": (lambda p: _pendulums(p, 32), "absorbers.names"),
    "rotor_speed_1e6": (lambda p: p.update(rotor_speed=1.0e6), "rotor_speed"),
    "span_1e300": (lambda p: p["blade"].update(span=1.0e300), "blade.span"),
    # both within their rules; the wavenumber (m omega^2 / EI)^(1/4) overflows (it was an
    # OverflowError traceback in the segment count)
    "ei_1e-300_under_mass_1e5": (
        lambda p: p["blade"].update(
            mass=[1.0e5] * len(p["blade"]["mass"]), ei_flap=[1.0e-300] * len(p["blade"]["mass"])
        ),
        "blade.ei_flap",
    ),
    # one more than MAX_STATIONS (10,000): the rule, not the size, is what refuses it
    "10001_stations": (lambda p: _blade_table(p["blade"], 10001), "blade.stations"),
    "harmonic_1000": (lambda p: p["excitation"].update(harmonic=1000), "excitation.harmonic"),
    # undamped, 3000 rad/s is within the budget; a loss factor of 1 makes the contour half
    # the band tall, whose vertical edges the budget counts (minutes of search otherwise)
    "loss_factor_1_to_3000": (
        lambda p: (p.update(max_frequency=3000.0), p["blade"].update(loss_factor=1.0)),
        "max_frequency",
    ),
}


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(HOSTILE))
@pytest.mark.parametrize("command", ["modes", "response"])
def test_hostile_configs_are_one_line(tmp_path, case, command):
    """Exit 2 with one line naming the key: a plausibility rule or the work budget
    refuses them before any model is built (built, they would take > 60 s or > 10 GB; a
    hang would end in run's time-out)."""
    params = yaml.safe_load(open(os.path.join(CONFIG_DIR, "paper_table2_spherical.yaml")))
    mutate, key = HOSTILE[case]
    mutate(params["/**"]["ros__parameters"])
    path = tmp_path / "hostile.yaml"
    path.write_text(yaml.safe_dump(params, width=10**9, default_flow_style=True))
    p = run(command, str(path))
    assert p.returncode == 2, p.stderr
    assert (
        len(p.stderr.strip().splitlines()) == 1 and key in p.stderr and "Traceback" not in p.stderr
    )


@pytest.mark.process
def test_response_at_a_natural_frequency_warns():
    """Excited at the third natural frequency of the paper blade with its pendulum (from the
    independent FE model; the two agree to < 1e-5): the result names that mode as nearest,
    with a margin below that agreement, and the CLI warns on stderr; midway in a gap of
    more than 40 % between two modes (> 5 % from both) it does not."""
    from helpers import paper_config
    from fe_model import FEModel
    import json

    cfg = paper_config("paper_table2_spherical")
    fe = FEModel(cfg.blade, cfg.absorbers, cfg.rotor_speed, n=200).frequencies(450.0)
    p = run(
        "response",
        "paper_table2_spherical",
        "--frequency",
        repr(float(fe[2])),
        "--json",
        check_rc=0,
    )
    n = json.loads(p.stdout)["results"][0]["nearest_mode"]
    assert (
        n["mode"] == 3
        and n["frequency_rad_s"] == pytest.approx(fe[2], rel=1e-5)
        and n["margin"] < 1e-5
    )
    assert n["near"] and "warning" in p.stderr and "natural frequency" in p.stderr
    gaps = [
        (fe[i + 1] + fe[i]) / 2 for i in range(len(fe) - 1) if (fe[i + 1] - fe[i]) / fe[i] > 0.4
    ]
    quiet = gaps[0]
    p = run(
        "response",
        "paper_table2_spherical",
        "--frequency",
        repr(float(quiet)),
        "--json",
        check_rc=0,
    )
    assert (
        not json.loads(p.stdout)["results"][0]["nearest_mode"]["near"]
        and "warning" not in p.stderr
    )


# -- topic fuzzing ----------------------------------------------------------------------------
class _InputRules:
    """The node's input rules as the README states them, written out independently: a
    JointState needs as many velocities as names and the joint main_rotor, whose velocity
    must be finite, >= 0 and <= max_rotor_speed; a wrench needs six finite components,
    |torque.x|, |force.y|, |force.z| <= 1e9, and an accepted rotor speed before it; a
    stamp older than the newest accepted one of its topic is stale (the stamps here are
    far behind the node's clock, so the clock rules do not come in)."""

    def __init__(self, max_speed):
        self.max_speed = max_speed
        self.newest = {}
        self.have_speed = False
        self.rejected = 0

    def _stamp_ok(self, topic, stamp):
        if topic in self.newest and stamp < self.newest[topic]:
            return False
        self.newest[topic] = stamp
        return True

    def speed(self, names, velocities, stamp):
        ok = len(names) == len(velocities) and "main_rotor" in names
        if ok:
            W = velocities[list(names).index("main_rotor")]
            ok = math.isfinite(W) and 0.0 <= W <= self.max_speed
        ok = ok and self._stamp_ok("speed", stamp)
        self.have_speed |= ok
        self.rejected += not ok

    def load(self, vals, stamp, quadrature):
        fx, fy, fz, tx, ty, tz = vals
        ok = (
            all(math.isfinite(v) for v in vals)
            and max(abs(tx), abs(fy), abs(fz)) <= 1e9
            and self.have_speed
        )
        ok = ok and self._stamp_ok("quad" if quadrature else "load", stamp)
        self.rejected += not ok


@pytest.mark.network
@pytest.mark.slow
def test_topic_fuzzing_against_the_running_node(tmp_path):
    """4,000 random rotor-speed and load messages (NaN, inf, negative, huge, empty and
    mismatched arrays, out-of-order stamps): the node stays up, never publishes NaN or inf,
    and /diagnostics counts the rejections."""
    pytest.importorskip("rclpy")
    from ros_harness import Peer
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from rotor_pendulum_ros.ros.messages import time_msg
    from rotor_pendulum_ros.ros.node import EstimatorNode

    peer = Peer(tmp_path / "bag")
    node = EstimatorNode(context=peer.ctx)
    peer.add_node(node)
    rng = random.Random(7)
    specials = [
        float("nan"),
        float("inf"),
        -float("inf"),
        -1.0,
        1e300,
        -1e-9,
        0.0,
        37.7,
        12.0,
        1e6,
    ]
    stamp = top = 10**12
    sent = 0
    oracle = _InputRules(node.estimator.settings.max_rotor_speed)
    # a valid speed first: which of two topics the executor takes first is its choice, so
    # "a wrench before any rotor speed" is left to test_node, and the count here is exact
    first = JointState(name=["main_rotor"], velocity=[30.0])
    first.header.stamp = time_msg(stamp)
    oracle.speed(first.name, first.velocity, stamp)
    peer.pub_speed.publish(first)
    sent += 1
    assert peer.spin_until(lambda: node.session.counts["rotor_speed_in"] == 1, timeout=5.0)
    try:
        for i in range(4_000):
            stamp += rng.choice([1_000_000, 1_000_000, 1_000_000, -2_000_000])  # some out of order
            top = max(top, stamp)
            if rng.random() < 0.6:
                m = JointState()
                m.header.stamp = time_msg(max(stamp, 1))
                k = rng.choice([0, 1, 1, 1, 2, 3])
                m.name = rng.sample(["main_rotor", "tail_rotor", "x", ""], k)
                nv = k if rng.random() < 0.8 else rng.choice([0, k + 1, max(k - 1, 0)])
                m.velocity = [
                    rng.choice(specials) if rng.random() < 0.5 else rng.uniform(0, 45)
                    for _ in range(nv)
                ]
                oracle.speed(m.name, m.velocity, max(stamp, 1))
                peer.pub_speed.publish(m)
            else:
                m = WrenchStamped()
                m.header.stamp = time_msg(max(stamp, 1))
                vals = [
                    rng.choice(specials) if rng.random() < 0.3 else rng.uniform(-3000, 3000)
                    for _ in range(6)
                ]
                (
                    m.wrench.force.x,
                    m.wrench.force.y,
                    m.wrench.force.z,
                    m.wrench.torque.x,
                    m.wrench.torque.y,
                    m.wrench.torque.z,
                ) = vals
                quad = rng.random() < 0.2
                oracle.load(vals, max(stamp, 1), quad)
                (peer.pub_quad if quad else peer.pub_load).publish(m)
            sent += 1
            if i % 20 == 19:  # let the node take each burst (best effort drops beyond depth 100)
                peer.spin_until(
                    lambda: node.session.counts["rotor_speed_in"]
                    + node.session.counts["harmonic_load_in"]
                    + node.session.counts["quadrature_in"]
                    >= sent,
                    timeout=5.0,
                )
        peer.spin_until(
            lambda: node.session.counts["rotor_speed_in"]
            + node.session.counts["harmonic_load_in"]
            + node.session.counts["quadrature_in"]
            >= sent,
            timeout=20.0,
        )
        peer.spin(1.5)
        assert node.live.alive()
        received = (
            node.session.counts["rotor_speed_in"]
            + node.session.counts["harmonic_load_in"]
            + node.session.counts["quadrature_in"]
        )
        assert received == sent
        # exactly the rejections the README's input rules predict (an independent reading)
        assert node.session.counts["rejected"] == oracle.rejected
        for m in peer.received["root_loads/real"] + peer.received["root_loads/imag"]:
            w = m.wrench
            assert all(
                math.isfinite(v)
                for v in (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
            )
        for m in peer.received["pendulum_deflection/real"]:
            assert all(math.isfinite(v) for v in m.position)
        assert peer.spin_until(
            lambda: int(peer.statuses("inputs")[-1][2]["rejected"])
            == node.session.counts["rejected"],
            timeout=5.0,
        )
        # and it still answers a good message (stamped after everything sent: the input
        # rules reject a stamp older than the newest accepted one of its topic)
        n = peer.outputs()
        peer._stamp = top + 10**9
        peer.speed(37.7)
        peer.load(l_z=1000.0)
        peer.load(quadrature=True)
        assert peer.spin_until(lambda: peer.outputs() > n, timeout=10.0)
    finally:
        node.destroy_node()
        peer.close()


# -- recording under signals ------------------------------------------------------------------
@pytest.mark.network
@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_recording_leaves_a_complete_bag(tmp_path, sig):
    pytest.importorskip("rclpy")
    from ros_harness import Peer, domain_id, read_bag

    offset = 40 + int(sig)
    peer = Peer(tmp_path / "peer_bag", discovery="LOCALHOST", offset=offset)
    bag = tmp_path / "node_bag"
    env = dict(
        os.environ, ROS_DOMAIN_ID=str(domain_id(offset)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rotor_pendulum_ros.ros.entry",
            "--ros-args",
            "-p",
            f"record_path:={bag}",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        assert peer.spin_until(lambda: peer.node.count_subscribers("rotor_speed") >= 2, 60)
        # a stream in bursts of ten until the node has answered 300 of them: the signal
        # then comes while it records (outputs and inputs flowing)
        k = 0
        while len(peer.received["root_loads/real"]) < 300:
            assert proc.poll() is None
            peer.speed(30.0 + (k % 100) * 0.01)
            k += 1
            if k % 10 == 0:
                peer.spin(0.004)
    finally:
        os.killpg(proc.pid, sig)
        out, err = proc.communicate(timeout=30)
        peer.close()
    err = err.decode()
    assert proc.returncode == 0, err
    m = re.search(r"recording closed: (\S+): (.*)", err)
    assert m, err
    counts = {a: int(b) for a, b in (x.rsplit(" ", 1) for x in m.group(2).split(", "))}
    msgs = read_bag(bag)  # rosbags reads it whole
    for topic, n in counts.items():
        assert len(msgs.get(topic, [])) == n, topic
    # the recording was under way: inputs and outputs in it
    assert counts["/root_loads/real"] > 0 and counts["/rotor_speed"] > 0


@pytest.mark.network
@pytest.mark.process
def test_unwritable_record_path_is_a_clear_error_at_start(tmp_path):
    pytest.importorskip("rclpy")
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "x").write_text("occupied")  # not empty: the writer refuses it
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_pendulum_ros.ros.entry",
            "--ros-args",
            "-p",
            f"record_path:={ro}",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF"),
    )
    assert p.returncode == 2
    line = [ln for ln in p.stderr.splitlines() if "FATAL" in ln]
    assert len(line) == 1 and "record_path" in line[0] and str(ro) in line[0]
    assert "Traceback" not in p.stderr
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotor_pendulum_ros.ros.entry",
            "--ros-args",
            "-p",
            "record_path:=/proc/no_such_dir/bag",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF"),
    )
    assert p.returncode == 2 and "record_path" in p.stderr and "Traceback" not in p.stderr


def test_no_inf_on_natural_frequencies_next_to_rest():
    """A rotor speed of 5e-324 rad/s (the smallest double, a legal input): the frequency per
    rev would overflow; it is published as 0, as at rest (no NaN or Inf on any topic)."""
    from types import SimpleNamespace

    from rotor_pendulum_ros.outputs import mode_fields

    mode = SimpleNamespace(frequency=10.0, label="F", pendulum_mode=False, damping_ratio=0.0)
    names, pos, vel, eff = mode_fields(SimpleNamespace(rotor_speed=5e-324, modes=[mode]))
    assert all(math.isfinite(v) for v in pos + vel + eff) and pos == [0.0]


@pytest.mark.process
@pytest.mark.parametrize("case", ["paper_table2_spherical", "damped_example.yaml"])
def test_a_response_on_a_natural_frequency_says_what_it_is(case):
    """Excited exactly on a natural frequency (the root ``modes`` reports): undamped, the
    JSON flags the result ``unbounded`` (its numbers are round-off); with the model's
    damping the response is a valid answer, not flagged, and the warning says the damping
    sets it."""
    import json

    cfg = case if case.startswith("paper") else os.path.join(CONFIG_DIR, case)
    modes = json.loads(run("modes", cfg, "--json", check_rc=0).stdout)["modes"]
    f = modes[2]["frequency_rad_s"]
    p = run("response", cfg, "--frequency", repr(f), "--json", check_rc=0)
    (res,) = json.loads(p.stdout)["results"]
    damped = not case.startswith("paper")
    assert res["unbounded"] is (not damped)
    assert ("set by the model's damping" in p.stderr) is damped
    assert ("unbounded" in p.stderr) is (not damped)
