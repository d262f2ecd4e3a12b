"""Several harmonic orders at once and the hub loads of N_b blades.

Sources: superposition (each order's response is that of a config with only its loads);
statics for what a blade applies to the hub (a force F at radius r gives r x F); the hub
loads as a time-domain sum over the blades written here (rotating-frame signals at each
blade's azimuth, rotated into the hub frame, summed, then the n/rev Fourier coefficient),
which the core's closed-form selection rule (core/hub.py) must equal; Johnson's frames.
"""

import json
import math

import numpy as np
import pytest

from rotor_pendulum_ros.core import BladeSystem
from rotor_pendulum_ros.config import config_from_parameters, flat_parameters, paper
from rotor_pendulum_ros.core.errors import ConfigError
from rotor_pendulum_ros.core.hub import blade_loads_on_hub, hub_harmonics
from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
from rotor_pendulum_ros.core.response import forced_response, response_by_order

from helpers import NAMES, run, time_domain_hub


def _params(orders, blades=4, hub_offset=0.0):
    """The paper's Table 2 spherical case with one tip load per order (different
    components and phases, so that every root load is excited)."""
    p = flat_parameters(paper.cases()["paper_table2_spherical"])
    for k in [k for k in p if k.startswith("loads.")]:
        del p[k]
    R = p["blade.span"]
    names = [f"h{k}" for k in orders]
    p["loads.names"] = names
    for i, (name, k) in enumerate(zip(names, orders)):
        p[f"loads.{name}.station"] = R * (1.0 - 0.1 * i)
        p[f"loads.{name}.harmonic"] = k
        p[f"loads.{name}.l_z"] = 2000.0 / (i + 1)
        p[f"loads.{name}.l_y"] = 300.0 * (i + 1)
        p[f"loads.{name}.l_y_phase_deg"] = 30.0 * i
        p[f"loads.{name}.q"] = 50.0
    p["rotor.blades"] = blades
    p["blade.hub_offset"] = hub_offset
    return p


def test_each_order_equals_its_single_order_run():
    """Loads at 3, 4 and 5/rev together: the result for each order equals a config that
    has only that load, excited at that harmonic (1e-12: the same computation)."""
    p = _params([3, 4, 5])
    runs = response_by_order(config_from_parameters(p))
    assert [o for o, _ in runs] == [3, 4, 5]
    W = p["rotor_speed"]
    for order, res in runs:
        assert res.frequencies[0] == pytest.approx(order * W, rel=1e-15)
        q = {k: v for k, v in p.items() if not k.startswith("loads.")}
        name = f"h{order}"
        q["loads.names"] = [name]
        q.update({k: v for k, v in p.items() if k.startswith(f"loads.{name}.")})
        del q[f"loads.{name}.harmonic"]
        q["excitation.harmonic"] = order
        (_, alone), = response_by_order(config_from_parameters(q))
        for k in NAMES:
            np.testing.assert_allclose(res.root_loads[k], alone.root_loads[k], rtol=1e-12)


def test_a_load_order_with_a_fixed_frequency_is_refused():
    p = _params([3])
    p["excitation.frequency"] = 100.0
    with pytest.raises(ConfigError, match="loads.h3.harmonic"):
        config_from_parameters(p)


def test_what_a_blade_applies_to_the_hub_is_statics():
    """A quasi-static tip force (omega = 1e-3 rad/s, Omega = 0) on the paper blade: the
    hub receives the force and (e + R) e_r x F about its centre (1e-6: the inertia left)."""
    cfg = paper.cases()["paper_table2_blade"]
    cfg = config_from_parameters(flat_parameters(cfg))
    R, e = cfg.blade.span, 0.35
    s = BladeSystem(cfg.blade, (), 0.0, 450.0, extra_stations=[R])
    er, et, ez = np.eye(3)
    for kw, F in (({"l_z": 1.0}, ez), ({"l_y": 1.0}, et)):
        r = forced_response(s, LoadCase([PointLoad(R, span=R, **kw)]), [1e-3])
        f, m = blade_loads_on_hub({k: complex(v[0]) for k, v in r.root_loads.items()}, e)
        np.testing.assert_allclose(f, F, atol=1e-6)
        np.testing.assert_allclose(m, np.cross((e + R) * er, F), atol=1e-6 * R)
    r = forced_response(s, LoadCase([PointLoad(R, span=R, q=1.0)]), [1e-3])
    f, m = blade_loads_on_hub({k: complex(v[0]) for k, v in r.root_loads.items()}, e)
    np.testing.assert_allclose(m, er, atol=1e-6)  # a twisting moment about e_r


@pytest.mark.parametrize(
    "blades,orders", [(4, [3, 4, 5]), (3, [2, 3, 4, 6]), (1, [2, 4]), (3, [1]), (4, [1, 3])]
)
def test_hub_equals_the_time_domain_sum_over_the_blades(blades, orders, validation):
    """Root loads of several orders (the model's, hub offset 0.3 m): the hub's n/rev force
    and moment equal the time-domain sum's for every n from 0 (steady) up to 12 -- nothing
    at orders the rule does not list (below 1e-12 of the largest load).  A 1/rev load gives
    a steady hub load whatever N_b (it was dropped: 3 blades, 1/rev only gave none)."""
    p = _params(orders, blades=blades, hub_offset=0.3)
    cfg = config_from_parameters(p)
    roots = {
        o: {k: complex(v[0]) for k, v in res.root_loads.items()}
        for o, res in response_by_order(cfg)
    }
    ours = {h.order: h for h in hub_harmonics(roots, blades, 0.3, cfg.rotor_speed)}
    td = time_domain_hub(roots, blades, 0.3, range(0, 13))
    scale = max(abs(v) for r in roots.values() for v in r.values())
    worst = 0.0
    for n, (f, m) in td.items():
        if n in ours:
            worst = max(worst, np.abs(ours[n].force - f).max(), np.abs(ours[n].moment - m).max())
        else:
            worst = max(worst, np.abs(f).max(), np.abs(m).max())
    assert set(ours) == {n for n in range(0, 14) if n % blades == 0
                         and any(abs(n - k) <= 1 for k in orders)}
    if 1 in orders:
        assert 0 in ours and np.abs(ours[0].force[:2]).max() > 1e-3 * scale
        assert np.all(ours[0].force.imag == 0) and np.all(ours[0].moment.imag == 0)
    validation(
        f"hub loads of {blades} blades from orders {orders}: the closed-form rule",
        "time-domain sum over the blades (written in the test)",
        1e-12,
        worst / scale,
        "relative to the largest root load",
    )


def test_vertical_force_and_torque_are_n_times_the_root_at_zero_offset():
    """k = N_b = 4 alone, no hub offset: F_z = 4 v_z and M_z = 4 m_z; nothing in-plane."""
    p = _params([4], blades=4)
    cfg = config_from_parameters(p)
    (_, res), = response_by_order(cfg)
    root = {k: complex(v[0]) for k, v in res.root_loads.items()}
    (h,) = hub_harmonics({4: root}, 4, 0.0, cfg.rotor_speed)
    assert h.order == 4 and h.frequency == pytest.approx(4 * cfg.rotor_speed)
    assert h.force[2] == pytest.approx(4 * root["v_z"], rel=1e-14)
    assert h.moment[2] == pytest.approx(4 * root["m_z"], rel=1e-14)
    assert np.all(h.force[:2] == 0) and np.all(h.moment[:2] == 0)


def test_orders_that_do_not_reach_the_hub_give_nothing():
    """Four blades, a 2/rev load: 2 is not within one of a multiple of 4."""
    assert hub_harmonics({2: {k: 1.0 + 0j for k in NAMES}}, 4, 0.0, 30.0) == []


@pytest.mark.process
def test_hub_command_json(tmp_path):
    """`rotor-pendulum hub CONFIG --json`: the orders, frequencies and components."""
    import yaml

    p = _params([3, 4, 5], blades=4)
    nested = {}
    for key, v in p.items():
        *head, last = key.split(".")
        d = nested
        for h in head:
            d = d.setdefault(h, {})
        d[last] = v
    path = tmp_path / "three.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": nested}}))
    r = run("hub", str(path), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["blades"] == 4 and out["blade_orders"] == [3, 4, 5]
    (h,) = out["harmonics"]
    assert h["order"] == 4
    assert h["frequency_rad_s"] == pytest.approx(4 * p["rotor_speed"])
    assert set(h["force"]) == set(h["moment"]) == {"x", "y", "z"}
    assert all(math.isfinite(v) for c in h["force"].values() for v in c)
    # a 1/rev load alone on three blades: the steady hub load (it printed "harmonics": [])
    nested["loads"] = {"names": ["h1"], "h1": dict(nested["loads"]["h3"], harmonic=1)}
    nested["rotor"]["blades"] = 3
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": nested}}))
    r = run("hub", str(path), "--json")
    assert r.returncode == 0, r.stderr
    (h,) = json.loads(r.stdout)["harmonics"]
    assert h["order"] == 0 and h["frequency_rad_s"] == 0.0
    assert max(abs(h["force"][c][0]) for c in "xy") > 0
    assert all(h[part][c][1] == 0.0 for part in ("force", "moment") for c in "xyz")


def test_tune_can_minimise_the_hub_loads(tmp_path):
    """`tune --objective hub`: J of the hub loads (4 blades, the 4/rev tip load: vertical
    force and torque) falls below the config's design, and equals J recomputed here from
    the tuned design's hub loads (`hub` on a config with the tuned station) relative to the
    blades without the absorber (1e-9)."""
    import dataclasses

    from rotor_pendulum_ros.core.tuning import tune_absorber

    cfg = config_from_parameters(flat_parameters(paper.cases()["paper_table2_spherical"]))
    res = tune_absorber(cfg, "pendulum", station=(1.0, 3.0), objective="hub")
    assert res.objective_kind == "hub" and res.hub["orders"] == [4]
    assert res.objective < res.initial_objective

    def hub_vec(config):
        roots = {
            o: {k: complex(v[0]) for k, v in r.root_loads.items()}
            for o, r in response_by_order(config)
        }
        (h,) = hub_harmonics(roots, config.blades, config.blade.hub_offset, config.rotor_speed)
        return np.concatenate([h.force, h.moment])

    bare = hub_vec(dataclasses.replace(cfg, absorbers=[]))
    tuned = hub_vec(dataclasses.replace(cfg, absorbers=[res.absorber]))
    used = np.abs(bare) > 1e-12 * np.abs(bare).max()
    J = np.sqrt(np.mean(np.abs(tuned[used] / bare[used]) ** 2))
    assert res.objective == pytest.approx(J, rel=1e-9)


def test_tune_hub_objective_needs_an_order_that_reaches_the_hub():
    p = _params([4], blades=7)  # 3, 4, 5: none a multiple of 7
    cfg = config_from_parameters(p)
    from rotor_pendulum_ros.core.tuning import tune_absorber

    with pytest.raises(ConfigError, match="rotor.blades"):
        tune_absorber(cfg, "pendulum", station=(1.0, 3.0), objective="hub")


def test_the_plain_hub_topics_carry_the_lowest_vibratory_order():
    """A steady (0/rev) hub load goes to hub_loads/order_0 beside a vibratory order, which
    keeps the plain hub_loads topics (N_b/rev users see no change); alone it takes them."""
    from rotor_pendulum_ros.contract import hub_topic_orders

    assert hub_topic_orders([0, 4, 8]) == {0: 0, 4: None, 8: 8}
    assert hub_topic_orders([0]) == {0: None}
    assert hub_topic_orders([]) == {}
