"""Structural (hysteretic) damping and hinge dampers, against closed forms, first-order
perturbation and the energy balance.

Sources: a uniform loss factor g on a structure whose whole stiffness is elastic moves
every root to omega^2 = omega_0^2 (1 + i g) exactly (the notes), so zeta = sin(atan(g)/2);
with rotation only the elastic share of the stiffness is damped (Rayleigh quotient, first
order in g); a viscous damper on a hinge dissipates (1/2) omega^2 c |theta|^2 on average,
which is then all the harmonic load puts in (Coriolis forces do no work on average, the
centrifugal stiffness is conservative, and without hinge offsets nothing else is lost).
"""

import dataclasses
import math

import numpy as np
import pytest

from rotor_pendulum_ros.core import BladeSystem, modal_analysis
from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
from rotor_pendulum_ros.core.modes import natural_frequencies
from rotor_pendulum_ros.core.response import forced_response

from helpers import paper_config
from helpers import BL, uniform_blade


def test_uniform_loss_factor_at_rest_is_the_closed_form(validation):
    """Omega = 0, uniform blade, g = 0.04: each flap, chord and torsion root squared is the
    Euler-Bernoulli / shaft closed form times (1 + i g) (the field exact: the root solver's
    tolerance bounds it, 1e-10; observed 9e-12 to 1.6e-11), and zeta = sin(atan(g)/2) for
    every mode (the same bound)."""
    L, m, ei1, ei2, gj, ip, g = 5.0, 10.0, 1e5, 3e6, 5e4, 0.2, 0.04
    b = dataclasses.replace(uniform_blade(L, m, ei1, ei2, gj, 0.05, 0.15), loss_factor=g)
    res = modal_analysis(BladeSystem(b, (), 0.0, 450.0), 450.0)
    w0 = sorted(
        [x * x * math.sqrt(ei1 / (m * L**4)) for x in BL]
        + [x * x * math.sqrt(ei2 / (m * L**4)) for x in BL]
        + [(2 * n - 1) * math.pi / (2 * L) * math.sqrt(gj / ip) for n in (1, 2, 3)]
    )
    w0 = np.array([w for w in w0 if w < 450.0])
    roots = np.array([complex(mo.frequency, mo.frequency_imag) for mo in res.modes])
    assert roots.size == w0.size, (roots, w0)
    err = np.max(np.abs(roots**2 / (w0**2 * (1 + 1j * g)) - 1))
    validation(
        "uniform blade at rest, loss factor 0.04: omega^2 = omega_0^2 (1 + i g)",
        "closed form (Euler-Bernoulli, uniform shaft, complex modulus)",
        1e-10,
        err,
    )
    zeta = np.array([mo.damping_ratio for mo in res.modes])
    np.testing.assert_allclose(zeta, math.sin(0.5 * math.atan(g)), rtol=1e-10)


def _flap_roots(blade, W, top):
    return natural_frequencies(BladeSystem(blade, (), W, top), top)


def test_rotation_damps_by_the_elastic_share_of_the_stiffness(validation):
    """Rotating uniform beam (Hodges & Rutkowski's speed 12), g = 0.01: Im(omega^2) /
    Re(omega^2) = g s with s the elastic share of the mode's stiffness, s = d ln omega^2 /
    d ln EI of the undamped model (central differences, 1e-4 steps); first order in g, so
    to 2 % (the O(g) correction and the differences).  Rotation damps less: s < 1."""
    L, m, ei = 5.0, 10.0, 1e5
    unit = math.sqrt(ei / (m * L**4))
    W, top, g = 12.0 * unit, 85.0 * unit, 0.01
    b = uniform_blade(L, m, ei, 1e9, 1e9, 0.0, 0.0)
    flap0 = _flap_roots(b, W, top).real

    def scaled(f):
        return dataclasses.replace(b, ei_flap=b.ei_flap * f, ei_chord=b.ei_chord * f, gj=b.gj * f)

    up = _flap_roots(scaled(1 + 1e-4), W, top).real
    down = _flap_roots(scaled(1 - 1e-4), W, top).real
    share = (np.log(up**2) - np.log(down**2)) / (np.log(1 + 1e-4) - np.log(1 - 1e-4))
    damped = _flap_roots(dataclasses.replace(b, loss_factor=g), W, top)
    assert damped.size == flap0.size == 3
    ratio = (damped**2).imag / (damped**2).real
    assert np.all(share < 1.0) and np.all(share > 0.0)
    validation(
        "rotating uniform beam, g = 0.01: Im/Re of omega^2 = g x elastic share",
        "first-order perturbation (Rayleigh quotient) with the share from the undamped model",
        2e-2,
        float(np.max(np.abs(ratio / (g * share) - 1))),
    )


def _pendulum_blade(c, hinge_offsets=False):
    """The paper's Table 2 blade and spherical pendulum (offsets removed unless asked),
    the hinge damper ``c`` [N m s/rad]."""
    cfg = paper_config("paper_table2_spherical")
    (a,) = cfg.absorbers
    if not hinge_offsets:
        a = dataclasses.replace(a, eta=0.0, zeta=0.0)
    return cfg, dataclasses.replace(a, hinge_damping=c)


def test_hinge_damper_makes_the_pendulum_modes_decay():
    """A damper on the hinge: every mode decays (zeta > 0), the pendulum modes most, and
    their damping grows with c; an undamped hinge gives zeta 0 without offsets."""
    cfg, a0 = _pendulum_blade(0.0)
    W = cfg.rotor_speed
    zeta = {}
    for c in (0.0, 0.5, 2.0):
        a = dataclasses.replace(a0, hinge_damping=c)
        res = modal_analysis(BladeSystem(cfg.blade, [a], W, 450.0), 450.0)
        zeta[c] = {mo.frequency: (mo.damping_ratio, mo.pendulum_mode) for mo in res.modes}
    assert max(abs(z) for z, _ in zeta[0.0].values()) < 1e-9
    pm = {c: max(z for z, p in zeta[c].values() if p) for c in (0.5, 2.0)}
    assert all(z > 0.0 for c in (0.5, 2.0) for z, _ in zeta[c].values())
    assert 0.0 < pm[0.5] < pm[2.0]


def test_excitation_at_the_pendulum_frequency_is_regular_with_a_damper():
    """Undamped, omega = omega_p1 is the constrained case; with a hinge damper it is an
    ordinary solution, continuous in omega (the response at omega_p1 lies between those
    1e-6 either side to 1e-5)."""
    cfg, a0 = _pendulum_blade(0.0)
    W = cfg.rotor_speed
    ld = cfg.loads.point[0]
    loads = LoadCase([PointLoad(ld.station, q=ld.q, l_y=ld.l_y, l_z=ld.l_z, span=cfg.blade.span)])
    s0 = BladeSystem(cfg.blade, [a0], W, 450.0, extra_stations=[ld.station])
    wp = s0.absorbers[0].pendulum_frequencies[0]
    assert forced_response(s0, loads, [wp]).constrained[0]
    a = dataclasses.replace(a0, hinge_damping=1.0)
    s = BladeSystem(cfg.blade, [a], W, 450.0, extra_stations=[ld.station])
    r = forced_response(s, loads, [wp * (1 - 1e-6), wp, wp * (1 + 1e-6)])
    assert not r.constrained.any()
    v = r.root_vector()
    assert np.all(np.isfinite(v))
    np.testing.assert_allclose(v[1], 0.5 * (v[0] + v[2]), rtol=1e-5, atol=1e-5 * np.abs(v).max())


def test_power_in_equals_power_dissipated_by_the_hinge_damper(validation):
    """A tip load at 4/rev on the paper blade with a damped spherical pendulum (no hinge
    offsets, no structural damping): (1/2) Re(conj(f) . i omega u) at the load equals
    (1/2) omega^2 c sum |theta_rel|^2, theta_rel the rod's rotation relative to the
    blade section at the hinge (1e-8: the solution's round-off)."""
    cfg, a = _pendulum_blade(0.8)
    W = cfg.rotor_speed
    R = cfg.blade.span
    st = R
    f = np.array([120.0 + 30j, -40.0 + 10j, 2224.0 - 500j])  # q [N m], l_y, l_z [N]
    loads = LoadCase([PointLoad(st, q=f[0], l_y=f[1], l_z=f[2], span=R)])
    s = BladeSystem(cfg.blade, [a], W, 450.0, extra_stations=[st])
    worst = 0.0
    for om in (3.0 * W, 4.0 * W, 5.3 * W):
        r = forced_response(s, loads, [om], along_span=True)
        k = int(np.argmin(np.abs(r.x - st)))
        z = r.states[0, k]
        u = np.array([z[4], z[1], z[0]])  # phi, v, w: the load's work-conjugate motions
        p_in = 0.5 * np.real(np.vdot(f, 1j * om * u))
        # the damper works on the rod's rotation relative to the section (rotation
        # vector (phi, -psi, nu)): theta1 about -z, theta2 about -(s1, c1, 0)
        pa = s.absorbers[0]
        ka = int(np.argmin(np.abs(r.x - pa.station)))
        psi, nu, phi = r.states[0, ka, 2:5]
        th = {k: v[0] for k, v in r.pendulum_angles[a.name].items()}
        rel = [th["theta1"] + nu, th["theta2"] + pa.s1 * phi - pa.c1 * psi]
        p_out = 0.5 * om**2 * a.hinge_damping * sum(abs(v) ** 2 for v in rel)
        assert p_out > 0.0
        worst = max(worst, abs(p_in / p_out - 1))
    validation(
        "hinge damper, paper blade at 3, 4, 5.3/rev: power in = power dissipated",
        "energy balance (time-averaged work of the load and of the damper)",
        1e-8,
        worst,
    )


def test_peak_through_a_resonance_scales_like_one_over_g():
    """Fixed rotor speed, a frequency sweep through the second flap mode of the paper blade
    (2.8/rev): the peak |m_y| and |v_z| with g = 0.02 are twice those with g = 0.04 (to 1 %:
    a single mode's resonant response is 1/(g share) times its static one; the other modes'
    background adds a little)."""
    cfg = paper_config("paper_table2_blade")
    W = cfg.rotor_speed
    ld = cfg.loads.point[0]
    loads = LoadCase([PointLoad(ld.station, l_z=1000.0, span=cfg.blade.span)])
    peaks = {}
    for g in (0.02, 0.04):
        b = dataclasses.replace(cfg.blade, loss_factor=g)
        s = BladeSystem(b, (), W, 450.0, extra_stations=[ld.station])
        flap = [m.frequency for m in modal_analysis(s, 450.0).modes if m.label == "F"]
        om = np.linspace(0.97 * flap[1], 1.03 * flap[1], 2001)
        r = forced_response(s, loads, om)
        peaks[g] = np.array([np.abs(r.root_loads[k]).max() for k in ("m_y", "v_z")])
    np.testing.assert_allclose(peaks[0.02] / peaks[0.04], 2.0, rtol=1e-2)


def test_zero_damping_is_the_undamped_model_exactly():
    """loss_factor 0 and hinge_damping 0 given explicitly: the same numbers bit for bit."""
    cfg, a = _pendulum_blade(0.0, hinge_offsets=True)
    b = dataclasses.replace(cfg.blade, loss_factor=0.0)
    r0 = natural_frequencies(BladeSystem(cfg.blade, cfg.absorbers, 30.0, 450.0), 450.0)
    r1 = natural_frequencies(BladeSystem(b, [a], 30.0, 450.0), 450.0)
    assert np.array_equal(r0, r1)


@pytest.mark.slow
def test_damped_replay_peaks_do_not_depend_on_the_sampling(tmp_path):
    """The sample run-up replayed with ``config/damped_example.yaml``: finite peaks, and
    with every other rotor-speed message dropped (50 Hz instead of 100 Hz) each peak root
    load moves by less than 5 % (undamped, the peak is set by how close a sample falls to
    the resonance: 594,812 N m for m_z at 100 Hz)."""
    import os

    from rotor_pendulum_ros.config import load_config
    from rotor_pendulum_ros.core.estimator import Estimator
    from rotor_pendulum_ros.io.bag import BagReader, BagWriter
    from rotor_pendulum_ros.replay import replay
    from rotor_pendulum_ros.contract import offered

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sample = os.path.join(root, "bags", "sample_runup")
    cfg = load_config(os.path.join(root, "config", "damped_example.yaml"))
    half = tmp_path / "half"
    with BagWriter(half, name="half") as w:
        types = {
            "/rotor_speed": "sensor_msgs/msg/JointState",
            "/harmonic_load": "geometry_msgs/msg/WrenchStamped",
        }
        for topic, kind in types.items():
            w.add_topic(topic, kind, offered(topic.strip("/")))
        k = 0
        for m in BagReader(sample).messages():
            if m.topic == "/rotor_speed":
                k += 1
                if k > 10 and k % 2:  # (the first ones kept: the same first pairing)
                    continue
            w.write(m.topic, m.data, m.log_time)
    peaks = {}
    for name, bag in (("full", sample), ("half", half)):
        s = replay(bag, Estimator(cfg), tmp_path / f"out_{name}", plots=False)
        assert s.error is None and s.computed > 1000
        peaks[name] = {k: v["abs"] for k, v in s.peak_root_loads.items()}
    for k, v in peaks["full"].items():
        assert np.isfinite(v) and 0.0 < v < 1e5, (k, v)
        assert abs(peaks["half"][k] / v - 1) < 0.05, (k, v, peaks["half"][k])


def test_power_in_equals_power_dissipated_by_g_and_the_hinge_damper(validation):
    """The paper's pretwisted blade with g = 0.03 and the damped spherical pendulum: the
    load's power equals what the structure dissipates, (1/2) omega g / (1 + g^2) times the
    integral of |M_1|^2/EI_1 + |M_2|^2/EI_2 + |m_x|^2/GJ (the moments in the section's
    principal axes, rotated by beta = collective + pretwist; M = EI (1 + i g) kappa), plus
    the damper's (1/2) omega^2 c |theta_rel|^2.  The integral is Simpson's on the recorded
    edges (about 2,400, split at the absorber, where the damper's moment makes M jump;
    its outboard value there extrapolated from the six edges beyond): 1e-8."""
    from scipy.integrate import simpson

    cfg, a = _pendulum_blade(0.8)
    g = 0.03
    b = dataclasses.replace(cfg.blade, loss_factor=g)
    W, R, xa = cfg.rotor_speed, b.span, a.station
    grid = np.unique(np.concatenate([np.linspace(0, xa, 401), np.linspace(xa, R, 801)]))
    s = BladeSystem(b, [a], W, 450.0, extra_stations=list(grid))
    f = np.array([120.0 + 30j, -40.0 + 10j, 2224.0 - 500j])  # q [N m], l_y, l_z [N] at the tip
    loads = LoadCase([PointLoad(R, q=f[0], l_y=f[1], l_z=f[2], span=R)])
    ei1, ei2, gj = b.ei_flap[0], b.ei_chord[0], b.gj[0]
    worst = 0.0
    for om in (3.0 * W, 4.0 * W, 5.3 * W):
        r = forced_response(s, loads, [om], along_span=True)
        x, z = r.x, r.states[0]
        u = np.array([z[-1, 4], z[-1, 1], z[-1, 0]])  # phi, v, w at the tip
        p_in = 0.5 * np.real(np.vdot(f, 1j * om * u))
        beta = b.collective + np.interp(x, b.stations, b.pretwist)
        mx, mz, my = z[:, 5], z[:, 6], z[:, 7]
        m1 = np.cos(beta) * my - np.sin(beta) * mz
        m2 = np.sin(beta) * my + np.cos(beta) * mz
        dens = abs(m1) ** 2 / ei1 + abs(m2) ** 2 / ei2 + abs(mx) ** 2 / gj
        ka = int(np.argmin(np.abs(x - xa)))
        assert abs(x[ka] - xa) < 1e-12
        inner = simpson(dens[:ka + 1], x=x[:ka + 1])  # the recorded state at xa: inboard
        coef = np.polyfit(x[ka + 1:ka + 7] - xa, dens[ka + 1:ka + 7], 5)
        outer = simpson(np.r_[np.polyval(coef, 0.0), dens[ka + 1:]], x=x[ka:])
        p_g = 0.5 * om * g / (1 + g * g) * (inner + outer)
        pa = s.absorbers[0]
        psi, nu, phi = z[ka, 2:5]
        th = {k: v[0] for k, v in r.pendulum_angles[a.name].items()}
        rel = [th["theta1"] + nu, th["theta2"] + pa.s1 * phi - pa.c1 * psi]
        p_h = 0.5 * om**2 * a.hinge_damping * sum(abs(v) ** 2 for v in rel)
        assert p_g > 0.0 and p_h > 0.0
        worst = max(worst, abs(p_in / (p_g + p_h) - 1))
    validation(
        "g = 0.03 and a hinge damper, pretwisted paper blade at 3, 4, 5.3/rev: power in = "
        "power dissipated",
        "energy balance (load's work; hysteretic and viscous dissipation integrated here)",
        1e-8,
        worst,
    )


def test_a_stiff_hinge_damper_locks_the_pendulum_to_its_section():
    """As c grows the rod's rotation relative to the section falls like 1/c and the root
    loads converge (each tenfold c moves them a tenth as much as the one before, to 20 %):
    the pendulum locked to its hinge, a rigid rod on the blade."""
    cfg, a0 = _pendulum_blade(0.0)
    W = cfg.rotor_speed
    R = cfg.blade.span
    loads = LoadCase([PointLoad(R, l_z=2224.0, l_y=300.0, span=R)])
    rel, roots = {}, {}
    for c in (1e3, 1e4, 1e5, 1e6):
        a = dataclasses.replace(a0, hinge_damping=c)
        s = BladeSystem(cfg.blade, [a], W, 450.0, extra_stations=[R])
        r = forced_response(s, loads, [4.0 * W], along_span=True)
        pa = s.absorbers[0]
        ka = int(np.argmin(np.abs(r.x - a.station)))
        psi, nu, phi = r.states[0, ka, 2:5]
        th = {k: v[0] for k, v in r.pendulum_angles[a.name].items()}
        rel[c] = np.hypot(abs(th["theta1"] + nu), abs(th["theta2"] + pa.s1 * phi - pa.c1 * psi))
        roots[c] = r.root_vector()[0]
    cs = sorted(rel)
    for lo, hi in zip(cs[:-1], cs[1:]):
        assert rel[hi] / rel[lo] == pytest.approx(0.1, rel=0.2)
    steps = [np.abs(roots[hi] - roots[lo]).max() for lo, hi in zip(cs[:-1], cs[1:])]
    for s0, s1 in zip(steps[:-1], steps[1:]):
        assert s1 / s0 == pytest.approx(0.1, rel=0.2)
