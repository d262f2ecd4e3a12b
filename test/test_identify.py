"""Virtual sensing: the harmonic load identified from measured root loads.

Sources: the forward model itself, run independently (one load case with all three
components at once, not the unit responses the identification superposes) for
noise-free and noisy synthetic measurements; Gaussian sampling theory for the coverage of
95 % intervals and the false-alarm rate of the chi-square test; a model with a pendulum
10 % longer than configured for the detection of a detuned absorber.
"""

import dataclasses
import math
import json

import numpy as np
import pytest

from rotor_pendulum_ros.core import BladeSystem
from rotor_pendulum_ros.core.errors import ConfigError
from rotor_pendulum_ros.core.identify import identify, unit_responses
from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
from rotor_pendulum_ros.core.response import ROOT_LOADS, forced_response

from helpers import paper_config
from helpers import run

TRUTH = {"q": 50.0 + 20j, "l_y": 300.0 - 100j, "l_z": 2000.0 + 500j}


def _setup(length_factor=1.0):
    cfg = paper_config("paper_table2_spherical")
    (a,) = cfg.absorbers
    a = dataclasses.replace(a, length=a.length * length_factor)
    R = cfg.blade.span
    s = BladeSystem(cfg.blade, [a], cfg.rotor_speed, 450.0, extra_stations=[R])
    return cfg, s, 4.0 * cfg.rotor_speed


def _forward(system, omega, load=TRUTH):
    R = system.blade.span
    r = forced_response(system, LoadCase([PointLoad(R, span=R, **load)]), [omega])
    return {k: complex(v[0]) for k, v in r.root_loads.items()}, r


def test_noise_free_measurements_give_the_load_back(validation):
    """The forward model's root loads, noise-free, give the load back to the least-squares
    solve's round-off: 1e-12 (observed 2e-14)."""
    cfg, s, om = _setup()
    meas, r = _forward(s, om)
    sigma = {k: 0.01 * abs(v) for k, v in meas.items()}
    res = identify(s, om, meas, sigma)
    worst = max(abs(res.estimate[u] - TRUTH[u]) / abs(TRUTH["l_z"]) for u in TRUTH)
    validation(
        "identified tip load (q, l_y, l_z) from the five noise-free root loads",
        "the forward model (one load case with all components)",
        1e-12,
        worst,
        "relative to the magnitude of l_z",
    )
    assert res.dof == 4 and res.chi2 < 1e-12 and res.consistent
    for k in ROOT_LOADS:
        assert res.predicted["root_loads"][k] == pytest.approx(meas[k], rel=1e-9, abs=1e-6)
    for n, v in r.pendulum_angles["pendulum"].items():
        assert res.predicted["pendulum_angles"]["pendulum"][n] == pytest.approx(v[0], rel=1e-9)
    # a subset: l_z alone from three measured loads (the other components absent)
    only = {"q": 0j, "l_y": 0j, "l_z": TRUTH["l_z"]}
    meas2, _ = _forward(s, om, only)
    sub = {k: meas2[k] for k in ("m_y", "v_z", "m_z")}
    res2 = identify(s, om, sub, {k: 1.0 for k in sub}, unknowns=("l_z",))
    assert abs(res2.estimate["l_z"] - TRUTH["l_z"]) < 1e-9 * abs(TRUTH["l_z"])


def _monte_carlo(system_true, system_model, om, trials, rng, rel_noise=0.01):
    meas, _ = _forward(system_true, om)
    sigma = {k: rel_noise * abs(v) + 1e-3 for k, v in meas.items()}
    unit = unit_responses(system_model, om, system_model.blade.span)
    out = []
    for _ in range(trials):
        noisy = {
            k: v + sigma[k] * complex(rng.standard_normal(), rng.standard_normal())
            for k, v in meas.items()
        }
        out.append(identify(system_model, om, noisy, sigma, unit=unit))
    return out


def test_monte_carlo_intervals_cover_and_false_alarms_at_the_nominal_rate():
    """1,000 noisy trials (1 % Gaussian noise on each part): the 95 % intervals (+-1.96
    std) of the six real parameters cover the truth 93-97 % of the time (binomial sd over
    6,000 cases 0.3 %), and the chi-square test (p < 0.01) fires at its nominal 1 % (sd
    0.3 % over 1,000: 0.2-2.5 % accepted)."""
    _, s, om = _setup()
    rng = np.random.default_rng(20261217)
    res = _monte_carlo(s, s, om, 1000, rng)
    hits = n = 0
    for r in res:
        for u, t in TRUTH.items():
            for part, sd in zip((t.real - r.estimate[u].real, t.imag - r.estimate[u].imag),
                                r.std[u]):
                hits += abs(part) <= 1.96 * sd
                n += 1
    coverage = hits / n
    alarms = sum(not r.consistent for r in res) / len(res)
    assert 0.93 <= coverage <= 0.97, coverage
    assert 0.002 <= alarms <= 0.025, alarms


def test_a_pendulum_ten_percent_longer_is_flagged():
    """Measurements from the blade with its pendulum 10 % longer, identified with the
    configured one: the chi-square test flags them (the rate measured here: 1,000 of 1,000
    trials at 1 % noise, asserted >= 95 %)."""
    _, s_true, om = _setup(1.1)
    _, s_model, _ = _setup()
    rng = np.random.default_rng(7)
    res = _monte_carlo(s_true, s_model, om, 1000, rng)
    rate = sum(not r.consistent for r in res) / len(res)
    assert rate >= 0.95, rate


@pytest.mark.parametrize(
    "measured,sigma,unknowns,rule",
    [
        ({"m_y": 1.0}, {"m_y": 1.0}, ("q", "l_y", "l_z"), "cannot determine 3"),
        ({"m_y": 1.0, "v_z": 2.0}, {"m_y": 0.0, "v_z": 1.0}, ("l_z",), "sigma.m_y"),
        ({"m_y": 1.0}, {"m_y": 1.0}, ("l_x",), "unknowns"),
        ({"m_q": 1.0}, {"m_q": 1.0}, ("l_z",), "are not root loads"),
        ({"m_y": float("nan")}, {"m_y": 1.0}, ("l_z",), "root_loads.m_y"),
    ],
)
def test_bad_measurements_are_refused_with_the_rule(measured, sigma, unknowns, rule):
    _, s, om = _setup()
    with pytest.raises(ConfigError, match=rule):
        identify(s, om, measured, sigma, unknowns=unknowns)


@pytest.mark.process
def test_identify_command(tmp_path):
    cfg, s, om = _setup()
    meas, _ = _forward(s, om)
    f = tmp_path / "m.json"
    f.write_text(json.dumps({
        "rotor_speed_rad_s": cfg.rotor_speed,
        "harmonic": 4,
        "root_loads": {k: [v.real, v.imag] for k, v in meas.items()},
        "sigma": {k: 0.01 * abs(v) for k, v in meas.items()},
    }))
    r = run("identify", "paper_table2_spherical", "--measured", str(f), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for u, t in TRUTH.items():
        assert complex(*out["estimate"][u]) == pytest.approx(t, rel=1e-8)
    assert out["dof"] == 4 and out["consistent"] is True
    assert {"std", "covariance", "chi2", "p_value", "predicted"} <= set(out)
    assert out["predicted"]["hub"]["harmonics"][0]["order"] == 4
    f.write_text(json.dumps({"rotor_speed_rad_s": -1.0, "harmonic": 4, "root_loads": {}}))
    r = run("identify", "paper_table2_spherical", "--measured", str(f), "--json")
    assert r.returncode == 2 and "rotor_speed_rad_s" in r.stderr


def test_virtual_sensor_identifies_the_load_from_instantaneous_samples():
    """The node's sensing chain without ROS: 1 kHz samples of the five root loads (the
    forward model's phasors at 4/rev plus a 1/rev and a constant the airload would add,
    the azimuth from the rotor joint's position) -> demodulation over 4 revolutions ->
    identification: the load back to 1e-7 (the running sums' round-off).  The phasors are
    the node's own estimate of the load (``Estimator.estimate``, whose rung model agrees
    with a directly built BladeSystem to about 2e-7)."""
    import math

    from rotor_pendulum_ros.core.sensing import VirtualSensor

    from rotor_pendulum_ros.core.estimator import Estimator

    cfg, s, om = _setup()
    W = cfg.rotor_speed
    est = Estimator(cfg)
    meas = est.estimate(W, (TRUTH["q"], TRUTH["l_y"], TRUTH["l_z"])).root_loads
    sensor = VirtualSensor(est, revolutions=4.0)
    rng = np.random.default_rng(3)
    extra = {k: complex(*rng.normal(0, 500, 2)) for k in meas}
    due = []
    for i in range(1500):
        ns = 1_000_000_000 + i * 1_000_000
        t = ns * 1e-9
        if i % 10 == 0:  # rotor speed at 100 Hz, its position wrapped to [0, 2 pi)
            sensor.on_rotor_speed(W, math.fmod(W * t, 2 * math.pi), ns)
        psi = W * t
        root = {k: 3000.0 + (v * np.exp(4j * psi)).real + (extra[k] * np.exp(1j * psi)).real
                for k, v in meas.items()}
        if sensor.on_measurement(ns, root):
            due.append(ns)
    # once a revolution after the window filled (4 revolutions: 0.667 s)
    assert due and (due[0] - 1e9) * 1e-9 == pytest.approx(4 * 2 * math.pi / W, abs=2e-3)
    assert np.allclose(np.diff(due) * 1e-9, 2 * math.pi / W, atol=2e-3)
    res = sensor.identify(due[-1]).identification
    for u, t in TRUTH.items():
        assert abs(res.estimate[u] - t) < 1e-7 * abs(TRUTH["l_z"]), (u, res.estimate[u], t)


def _sensed(rate, length_factor, noise, seconds=8.0, seed=11):
    """p-values of every identification of the node's sensing chain (VirtualSensor)
    over ``seconds`` of samples at ``rate`` Hz from the forward model of a blade whose
    pendulum is ``length_factor`` x the configured one, with ``noise`` x each root load's
    amplitude of Gaussian noise; the rotor speed and position at half the rate."""
    import math

    from rotor_pendulum_ros.core.estimator import Estimator
    from rotor_pendulum_ros.core.sensing import VirtualSensor

    cfg, _, _ = _setup()
    _, s, om = _setup(length_factor)
    R = cfg.blade.span
    r = forced_response(s, LoadCase([PointLoad(R, span=R, **TRUTH)]), [om])
    ph = {k: complex(v[0]) for k, v in r.root_loads.items()}
    W = cfg.rotor_speed
    sensor = VirtualSensor(Estimator(cfg))
    rng = np.random.default_rng(seed)
    t0, dt = 1_700_000_000_000_000_000, int(round(1e9 / rate))
    p = []
    for i in range(int(rate * seconds)):
        ns = t0 + i * dt
        psi = W * (ns - t0) * 1e-9
        if i % 2 == 0:
            sensor.on_rotor_speed(W, math.fmod(psi, 2 * math.pi), ns)
        root = {k: (v * np.exp(4j * psi)).real + noise * abs(v) * rng.standard_normal()
                for k, v in ph.items()}
        if sensor.on_measurement(ns, root):
            p.append(sensor.identify(ns).identification.p_value)
    return np.array(p)


@pytest.mark.parametrize("rate", [100.0, 200.0, 1000.0])
def test_exact_samples_pass_the_chi_square_in_every_window(rate):
    """Noise-free samples of the configured blade: every identification is consistent
    (p >= 0.01).  The demodulation's scatter of exact samples is round-off, and without the
    model-accuracy floor (core.sensing.MODEL_ACCURACY) the test weighed the interpolant's
    few 1e-9 against it: 29 of 44 windows at 100 Hz failed, p down to 0."""
    p = _sensed(rate, 1.0, 0.0)
    assert p.size >= 40 and np.all(p >= 0.01), (np.sum(p < 0.01), p.min())


def test_a_pendulum_two_percent_longer_is_flagged_through_the_sensor():
    """The floor leaves the test its power: a pendulum 2 % longer than configured, 0.5 %
    noise, 200 Hz -- every window inconsistent (p < 0.01); the same samples of the
    configured blade in none (0.5 % noise is far above the floor)."""
    assert np.all(_sensed(200.0, 1.02, 0.005) < 0.01)
    assert np.all(_sensed(200.0, 1.0, 0.005) >= 0.01)


def test_the_chi_square_tail_is_scipys():
    """core.identify.chi2_sf (finite sums of the incomplete gamma function, no scipy.stats
    at run time) against scipy.stats.chi2.sf for 1-30 degrees of freedom from 1e-8 to 700:
    relative 1e-12 (4e-14 measured; the sums' round-off)."""
    from scipy.stats import chi2

    from rotor_pendulum_ros.core.identify import chi2_sf

    xs = np.concatenate([np.geomspace(1e-8, 1.0, 40), np.linspace(1.0, 80.0, 200), [200.0, 700.0]])
    worst = max(
        abs(chi2_sf(x, d) - chi2.sf(x, d)) / chi2.sf(x, d) for d in range(1, 31) for x in xs
    )
    assert worst < 1e-12, worst
    assert chi2_sf(0.0, 4) == 1.0 and chi2_sf(math.inf, 4) == 0.0


@pytest.mark.process
def test_an_identification_imports_no_scipy_stats():
    """The node's sensing thread identifies at its first full window; scipy.stats took it
    half a second (longer on a loaded machine) holding the interpreter, while the samples
    queued in the middleware (and beyond its queue, dropped)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from rotor_pendulum_ros.config import default_config\n"
        "from rotor_pendulum_ros.core.estimator import Estimator\n"
        "from rotor_pendulum_ros.core.identify import identify\n"
        "cfg = default_config()\n"
        "est = Estimator(cfg)\n"
        "W = cfg.rotor_speed\n"
        "r = est.estimate(W, (10.0, 100.0, 1000.0)).root_loads\n"
        "res = identify(est.system(W), 4 * W, r, {k: 1.0 for k in r}, unit=est.unit_response(W))\n"
        "assert res.consistent\n"
        "print('scipy.stats' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
