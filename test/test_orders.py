"""Several blade orders at once in the node and in replay, and the hub loads they publish.

Sources: superposition (each order's root loads equal a single-order estimator excited
at that order, ``Estimator`` of a config with ``excitation.harmonic`` = k: the code path
the node had before several orders); the hub loads as the time-domain sum over the
blades written in ``test_hub`` (rotating-frame signals at each blade's azimuth, rotated
into the hub frame, summed), not the core's selection rule.
"""

import csv
import dataclasses
import json
import os

import numpy as np
import pytest

from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper
from rotor_pendulum_ros.core.errors import ConfigError, InputError
from rotor_pendulum_ros.config import estimator_from_parameters
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.session.inputs import InputState
from rotor_pendulum_ros.io import cdr
from rotor_pendulum_ros.io.bag import BagReader, BagWriter

from helpers import NAMES, paper_config, run
from helpers import time_domain_hub

BEST_EFFORT = {
    "history": "keep_last",
    "depth": 100,
    "reliability": "best_effort",
    "durability": "volatile",
}
#: the loads of the orders 4 (principal), 3 and 5 (q, l_y, l_z), complex amplitudes
LOADS = {4: (10.0, 200.0, 2000.0), 3: (0.0, 300.0 + 150j, 0.0), 5: (20j, 0.0, 800.0)}


def _params(**extra):
    p = flat_parameters(paper.cases()["paper_table2_spherical"])
    p["blade.hub_offset"] = 0.3
    p.update(extra)
    return p


def _single_order(params, k):
    """The estimator of a config excited at order k alone (no harmonic_orders)."""
    cfg = config_from_parameters(params)
    return Estimator(dataclasses.replace(cfg, harmonic=k))


def _rel(a, b):
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def test_each_order_equals_its_single_order_estimator_and_the_hub_the_blade_sum():
    p = _params(harmonic_orders=[3, 5])
    est = estimator_from_parameters(p)
    assert est.orders == (4, 3, 5) and est.hub_orders() == [4]
    W = 35.0
    got = est.estimate_orders(W, LOADS)
    roots = {}
    for k, load in LOADS.items():
        ref = _single_order(p, k).estimate(W, load)
        roots[k] = ref.root_loads
        assert got.by_order[k].frequency == k * W
        for nm in NAMES:  # the same computation: to the bit
            assert got.by_order[k].root_loads[nm] == ref.root_loads[nm]
    (h,) = got.hub
    ((f, m),) = time_domain_hub(roots, 4, 0.3, [4]).values()
    scale = max(abs(v) for r in roots.values() for v in r.values())
    # the time-domain sum of 256 samples is exact for these trigonometric polynomials:
    # round-off of a 256-term sum relative to the largest load
    assert np.abs(h.force - f).max() / scale < 1e-12
    assert np.abs(h.moment - m).max() / scale < 1e-12
    # in-plane hub loads come from orders 3 and 5 only: dropping them leaves F_z and M_z
    only4 = est.estimate_orders(W, {4: LOADS[4]}).hub[0]
    assert abs(only4.force[0]) == 0.0 and abs(only4.force[1]) == 0.0
    assert only4.force[2] == h.force[2] and only4.moment[2] == h.moment[2]


@pytest.mark.parametrize(
    "value,rule",
    [
        ([3, 3], "must not repeat"),
        ([4], "must not hold excitation.harmonic"),
        ([0], "must be 1 <= x <= 64"),
        ([2.5], "must be integers"),
    ],
)
def test_bad_harmonic_orders_are_refused_naming_the_key(value, rule):
    with pytest.raises(ConfigError, match=rule) as err:
        estimator_from_parameters(_params(harmonic_orders=value))
    assert "harmonic_orders" in str(err.value)


def test_harmonic_orders_need_a_harmonic_excitation():
    with pytest.raises(ConfigError, match="harmonic_orders.*excitation.frequency"):
        estimator_from_parameters(_params(harmonic_orders=[3], **{"excitation.frequency": 90.0}))


def test_an_order_load_follows_the_input_rules():
    est = estimator_from_parameters(_params(harmonic_orders=[3]))
    st = InputState()
    with pytest.raises(InputError, match="harmonic_load/order_3.*before any rotor speed"):
        st.on_load((0, 1, 0), (0, 0, 0), 5, order=3)
    st.on_rotor_speed(["main_rotor"], [30.0], 10, est)
    with pytest.raises(InputError, match="harmonic_load/order_3/quadrature.*finite"):
        st.on_load((0, float("nan"), 0), (0, 0, 0), 11, quadrature=True, order=3)
    st.on_load((0, 1, 2), (3, 0, 0), 12, order=3)
    st.on_load((0, 4, 5), (6, 0, 0), 13, quadrature=True, order=3)
    W, loads, ns = st.current_orders(est)
    # the principal order has the config's tip load (its point load) until a wrench
    assert loads[3] == (3 + 6j, 1 + 4j, 2 + 5j) and ns == 13 and W == 30.0
    assert loads[4][:2] == (0.0, 0.0) and loads[4][2] == pytest.approx(500 * paper.LBF)


# -- replay ----------------------------------------------------------------------------------
def _orders_bag(path, n=60):
    """Rotor speeds 30..41.8 rad/s with loads of orders 4, 3 and 5 (each topic every
    third speed, amplitudes varying)."""
    wrench = "geometry_msgs/msg/WrenchStamped"
    topics = {4: "/harmonic_load", 3: "/harmonic_load/order_3", 5: "/harmonic_load/order_5"}
    with BagWriter(path, name="orders") as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", BEST_EFFORT)
        for t in topics.values():
            w.add_topic(t, wrench, BEST_EFFORT)
            w.add_topic(t + "/quadrature", wrench, BEST_EFFORT)
        t = 1_000_000_000
        for i in range(n):
            t += 10_000_000
            W = 30.0 + 0.2 * i
            w.write("/rotor_speed", cdr.encode_joint_state(t, "", ["main_rotor"], [0.0], [W]), t)
            k = (4, 3, 5)[i % 3]
            q, ly, lz = (complex(v) * (1.0 + 0.01 * i) for v in LOADS[k])
            for quad, part in (("", np.real), ("/quadrature", np.imag)):
                t += 1
                w.write(
                    topics[k] + quad,
                    cdr.encode_wrench_stamped(
                        t, "", (0.0, float(part(ly)), float(part(lz))), (float(part(q)), 0, 0)
                    ),
                    t,
                )
    return path


def _expected_rows(bag):
    """Per input message: Omega and the newest load of every order (None: none yet), as
    the input rules take them -- written here from the bag, not by the replay code."""
    state = {4: None, 3: None, 5: None}
    re_im = {k: [None, None] for k in state}
    W = None
    rows = []
    with BagReader(bag) as reader:
        for m in reader.messages():
            if m.topic == "/rotor_speed":
                W = cdr.decode_joint_state(m.data)["velocity"][0]
            else:
                d = cdr.decode_wrench_stamped(m.data)
                k = (
                    4
                    if m.topic.startswith("/harmonic_load/q") or m.topic == "/harmonic_load"
                    else int(m.topic.split("order_")[1].split("/")[0])
                )
                vals = (d["torque"][0], d["force"][1], d["force"][2])
                re_im[k][1 if m.topic.endswith("quadrature") else 0] = vals
                a, b = re_im[k][0] or (0, 0, 0), re_im[k][1] or (0, 0, 0)
                state[k] = tuple(complex(x, y) for x, y in zip(a, b))
            rows.append((W, dict(state)))
    return rows


@pytest.mark.process
@pytest.mark.slow
def test_replay_of_several_orders_writes_each_order_and_the_hub(tmp_path):
    cfg_path = tmp_path / "orders.yaml"
    p = _params()
    p.pop("blade.hub_offset")
    cfg_path.write_text(_yaml(p, hub_offset=0.3, orders=[3, 5]))
    bag = _orders_bag(tmp_path / "in")
    out = tmp_path / "out"
    r = run("replay", str(bag), "--config", str(cfg_path), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert set(summary["topics"]) >= {"harmonic_load/order_3", "quadrature/order_5"}
    with open(out / "replay.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    want = _expected_rows(bag)
    assert len(rows) == len(want)
    ests = {k: _single_order(_params(), k) for k in (4, 3, 5)}
    worst_order = worst_hub = 0.0
    for row, (W, loads) in zip(rows, want):
        assert float(row["rotor_speed_rad_s"]) == W
        roots = {}
        for k, e in ests.items():
            load = (
                loads[k]
                if loads[k] is not None
                else ((0.0, 0.0, 500 * paper.LBF) if k == 4 else (0j, 0j, 0j))
            )
            roots[k] = e.estimate(W, load).root_loads
        for k in (3, 5):
            for nm in NAMES:
                unit = "N_m" if nm.startswith("m") else "N"
                got = float(row[f"order{k}_{nm}_abs_{unit}"])
                worst_order = max(worst_order, abs(got - abs(roots[k][nm])) / 1e3)
        ((f, m),) = time_domain_hub(roots, 4, 0.3, [4]).values()
        for c, v in zip(("F_x", "F_y", "F_z", "M_x", "M_y", "M_z"), np.concatenate([f, m])):
            unit = "N" if c[0] == "F" else "N_m"
            got = float(row[f"hub4_{c}_abs_{unit}"])
            scale = max(abs(x) for r in roots.values() for x in r.values())
            worst_hub = max(worst_hub, abs(got - abs(v)) / scale)
    # the CSV's 12 significant digits, relative to a load of order 1e3 N
    assert worst_order < 1e-8
    assert worst_hub < 1e-10
    # the bag carries every order's outputs and the hub loads in frame "hub"
    with BagReader(out / "bag") as reader:
        topics = set(reader.channels())
        hub = [
            cdr.decode_wrench_stamped(m.data)
            for m in reader.messages()
            if m.topic == "/hub_loads/real"
        ]
    assert {
        "/root_loads/order_3/real",
        "/root_loads/order_5/imag",
        "/pendulum_deflection/order_3/real",
        "/hub_loads/real",
        "/hub_loads/imag",
    } <= topics
    assert len(hub) == len(rows) and hub[0]["frame_id"] == "hub"
    assert summary["peak_hub_loads"]["4"]["F_x"]["abs"] > 0.0
    assert set(summary["peak_root_loads_by_order"]) == {"3", "5"}
    assert os.path.exists(out / "hub_loads.png")


@pytest.mark.process
def test_replay_without_further_orders_is_unchanged_and_adds_the_hub(tmp_path):
    """Replay without --harmonic-orders: the principal order's outputs equal those of a
    replay that takes orders 3 and 5 as well (to the CSV's digit), and the hub's in-plane
    4/rev is nothing (only orders 3 and 5 make it)."""
    bag = _orders_bag(tmp_path / "in", n=9)
    a = run("replay", str(bag), "--out", str(tmp_path / "a"), "--json", "--no-plots")
    b = run(
        "replay",
        str(bag),
        "--out",
        str(tmp_path / "b"),
        "--json",
        "--no-plots",
        "--harmonic-orders",
        "3,5",
    )
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ra = list(csv.DictReader(open(tmp_path / "a" / "replay.csv")))
    rb = {r["time_s"]: r for r in csv.DictReader(open(tmp_path / "b" / "replay.csv"))}
    assert len(rb) > len(ra) > 0  # b also takes the order 3 and 5 messages
    for x in ra:  # the same input message (log times are distinct): the same principal
        y = rb[x["time_s"]]
        for nm in NAMES:
            unit = "N_m" if nm.startswith("m") else "N"
            assert x[f"{nm}_abs_{unit}"] == y[f"{nm}_abs_{unit}"]
        assert float(x["hub4_F_x_abs_N"]) == 0.0
    assert max(float(y["hub4_F_x_abs_N"]) for y in rb.values()) > 1.0


@pytest.mark.process
def test_replay_harmonic_orders_argument_is_checked(tmp_path):
    bag = _orders_bag(tmp_path / "in", n=3)
    r = run("replay", str(bag), "--out", str(tmp_path / "o"), "--harmonic-orders", "3,x")
    assert r.returncode == 2 and "--harmonic-orders" in r.stderr
    r = run("replay", str(bag), "--out", str(tmp_path / "o"), "--harmonic-orders", "4")
    assert r.returncode == 2 and "harmonic_orders" in r.stderr


def _yaml(p, hub_offset, orders):
    """A node parameters file of flat parameters ``p`` plus the hub offset and orders."""
    import yaml

    nested = {}
    for k, v in {**p, "blade.hub_offset": hub_offset, "harmonic_orders": orders}.items():
        d = nested
        *head, last = k.split(".")
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v.tolist() if isinstance(v, np.ndarray) else v
    return yaml.safe_dump({"rotor_vibration_estimator": {"ros__parameters": nested}})


@pytest.mark.process
def test_replay_identifies_the_load_from_recorded_measurements(tmp_path):
    """A recording with measured_root_loads at 200 Hz (the forward model of a tip load at
    4/rev, noise-free) and the rotor speed with its position: replay runs the node's
    identification once a revolution; sensing.csv's estimates are the load to 1e-6 and the
    output bag carries estimated_load."""
    import math

    from rotor_pendulum_ros.core import BladeSystem
    from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
    from rotor_pendulum_ros.core.response import forced_response

    cfg = config_from_parameters(flat_parameters(paper.cases()["paper_table2_spherical"]))
    W, R = cfg.rotor_speed, cfg.blade.span
    load = {"q": 40.0 + 10j, "l_y": 250.0 - 80j, "l_z": 2000.0 + 300j}
    s = BladeSystem(cfg.blade, cfg.absorbers, W, cfg.max_frequency, extra_stations=[R])
    r = forced_response(s, LoadCase([PointLoad(R, span=R, **load)]), [4 * W])
    ph = {k: complex(v[0]) for k, v in r.root_loads.items()}
    bag = tmp_path / "in"
    with BagWriter(bag, name="sensing") as w:
        w.add_topic("/rotor_speed", "sensor_msgs/msg/JointState", BEST_EFFORT)
        w.add_topic("/measured_root_loads", "geometry_msgs/msg/WrenchStamped", BEST_EFFORT)
        t0 = 1_000_000_000
        for i in range(400):  # 2 s: 12 revolutions
            ns = t0 + i * 5_000_000
            psi = W * (ns - t0) * 1e-9
            if i % 2 == 0:
                w.write("/rotor_speed", cdr.encode_joint_state(
                    ns, "", ["main_rotor"], [math.fmod(psi, 2 * math.pi)], [W]), ns)
            v = {k: (c * np.exp(4j * psi)).real for k, c in ph.items()}
            w.write("/measured_root_loads", cdr.encode_wrench_stamped(
                ns + 1, "", (0.0, v["v_y"], v["v_z"]), (v["m_x"], v["m_y"], v["m_z"])), ns + 1)
    out = tmp_path / "out"
    res = run("replay", str(bag), "--out", str(out), "--json", "--no-plots")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["topics"]["measured_root_loads"] == "/measured_root_loads"
    assert summary["sensing"]["identifications"] >= 6
    with open(out / "sensing.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-1]
    for u, unit in (("q", "N_m"), ("l_y", "N"), ("l_z", "N")):
        got = complex(float(last[f"{u}_re_{unit}"]), float(last[f"{u}_im_{unit}"]))
        assert abs(got - load[u]) < 1e-6 * abs(load["l_z"]), (u, got)
    with BagReader(out / "bag") as reader:
        assert "/estimated_load/real" in reader.channels()


def test_after_the_clock_goes_back_outputs_carry_the_current_clocks_stamps():
    """A sim clock 7000 -> 6000 s (a bag played again): a speed-only input after it gives an
    output stamped with that speed's stamp, not with the load's from before (it was 1007 s
    ahead of the clock)."""
    from rotor_pendulum_ros.core.estimator import Estimator

    est = Estimator(paper_config("paper_table2_spherical"))
    st = InputState(max_lead_ns=500_000_000)
    s = 1_000_000_000
    st.on_rotor_speed(["main_rotor"], [37.7], 7000 * s, est, now_ns=7000 * s)
    st.on_load((0, 0, 100.0), (0, 0, 0), 7007 * s // 1, now_ns=7007 * s)
    assert st.current(est)[2] == 7007 * s
    st.on_rotor_speed(["main_rotor"], [37.7], 6000 * s, est, now_ns=6000 * s)  # it went back
    assert st.clock_resets == 1
    assert st.current(est)[2] == 6000 * s  # the newest input on the current clock
