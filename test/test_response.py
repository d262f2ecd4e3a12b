"""Forced harmonic response: Table 2, closed forms, the pendulum-resonance case."""

import numpy as np
import pytest

from rotor_pendulum_ros.core import (
    Absorber,
    Blade,
    BladeSystem,
    ConfigError,
    DistributedLoad,
    LoadCase,
    PointLoad,
    system_for,
)
from rotor_pendulum_ros.config import paper
from rotor_pendulum_ros.core.modes import natural_frequencies
from rotor_pendulum_ros.core.response import forced_response, response_for

from helpers import NAMES, paper_config


def test_table2_blade_without_pendulum_within_1_percent(validation):
    """Paper Table 2, row 1 (real parts): the notes reproduce it to 0.5 %; 1 % asked."""
    r = response_for(paper_config("paper_table2_blade"))
    assert r.frequencies[0] == pytest.approx(4 * paper.OMEGA_360RPM)
    ours = r.root_vector()[0].real
    validation(
        "Table 2, blade alone: five root forces at 4/rev",
        "paper Table 2",
        1e-2,
        np.max(np.abs(ours / np.array(paper.TABLE2["paper_table2_blade"]) - 1)),
    )
    # no absorber, no Coriolis coupling: the response is in phase
    assert np.max(np.abs(r.root_vector()[0].imag)) < 1e-9 * np.max(np.abs(ours))


def test_table2_pendulums_reduce_root_forces():
    """Paper's claims: the spherical pendulum lowers all five root forces (the in-phase
    parts the table lists); the simple one cuts |m_y|, |v_z| by > 90 % and |m_x| by > 50 %."""
    bare = response_for(paper_config("paper_table2_blade")).root_vector()[0]
    sph = response_for(paper_config("paper_table2_spherical")).root_vector()[0]
    simple = response_for(paper_config("paper_table2_simple")).root_vector()[0]
    assert np.all(np.abs(sph.real) < np.abs(bare.real))
    red = 1.0 - np.abs(simple) / np.abs(bare)
    assert red[2] > 0.9 and red[4] > 0.9 and red[0] > 0.5
    # out-of-plane forces of the spherical design within 3 % of the paper's (the others
    # are differences of large numbers, see the README)
    assert sph[2].real == pytest.approx(936.0, rel=0.03)
    assert sph[4].real == pytest.approx(1762.0, rel=0.03)


def test_table2_spherical_row_against_fe_and_the_paper(validation):
    """Paper Table 2, spherical pendulum (real parts m_x, m_z, m_y, v_y, v_z =
    130, 67, 936, -298, 1762).  (1) All five complex root forces equal the independent FE
    model's (test/fe_model.py) to 1e-5 of the largest.  (2) m_y and v_z, the large ones,
    are the paper's within 3 %.  (3) m_x, m_z and v_y are differences of large numbers
    (paper notes): d m_z / d x_A is about 5,000 N m per metre here, so the paper's values,
    which the stated station 55 in does not give (82, -49, -397), must come back with the
    hinge moved by less than the inch the paper rounds it to: the station in
    [55 in, 56 in] where m_z is the paper's 67 N m gives m_x and v_y within 5 % and m_y,
    v_z within 4 % of the paper."""
    import dataclasses
    from fe_model import FEModel

    cfg = paper_config("paper_table2_spherical")
    ours = response_for(cfg).root_vector()[0]
    L = cfg.loads.point[0]
    fe = FEModel(cfg.blade, cfg.absorbers, cfg.rotor_speed, n=200).root_loads(
        cfg.excitation_frequency(), L.station, l_z=L.l_z
    )
    ref = np.array([fe[k] for k in ("m_x", "m_z", "m_y", "v_y", "v_z")])
    validation(
        "Table 2, spherical pendulum: five complex root forces",
        "independent FE model " "(test/fe_model.py)",
        1e-5,
        np.max(np.abs(ours - ref)) / np.max(np.abs(ref)),
        "relative to the largest",
    )
    paper_row = np.array(paper.TABLE2["paper_table2_spherical"])
    validation(
        "Table 2, spherical pendulum: m_y, v_z",
        "paper Table 2",
        0.03,
        max(abs(ours[k].real / paper_row[k] - 1) for k in (2, 4)),
    )
    a = cfg.absorbers[0]
    inch = 0.0254

    def row(station):
        c = dataclasses.replace(cfg, absorbers=[dataclasses.replace(a, station=station)])
        return response_for(c).root_vector()[0].real

    from scipy.optimize import brentq

    s_star = brentq(lambda s: row(s)[1] - paper_row[1], a.station, a.station + inch, xtol=1e-7)
    r = row(s_star)
    validation(
        "Table 2, spherical pendulum: m_x, v_y with the hinge < 1 in outboard " "(m_z matched)",
        "paper Table 2",
        0.05,
        max(abs(r[k] / paper_row[k] - 1) for k in (0, 3)),
    )
    for k in (2, 4):
        assert r[k] == pytest.approx(paper_row[k], rel=0.04), (k, r[k])


def uniform(L=5.0, W_twist=0.0):
    return Blade(
        span=L,
        hub_offset=0.0,
        stations=[0.0, L],
        mass=10.0,
        ei_flap=1e5,
        ei_chord=3e6,
        gj=5e4,
        mk1_sq=0.05,
        mk2_sq=0.15,
        cg_offset=0.0,
        pretwist=[0.0, W_twist],
    )


def test_static_limit_tip_force():
    """Non-rotating, omega -> 0: a tip force F gives root shear F and root moment F R
    (statics).  At omega = 1e-4 rad/s the inertia is (omega/omega_1)^2 = 5e-11 of the first
    flap mode's 14 rad/s: 1e-9, ten times the 8e-11 observed."""
    L, F = 5.0, 1000.0
    s = BladeSystem(uniform(L), [], 0.0, 100.0, extra_stations=[L])
    r = forced_response(
        s, [PointLoad(L, l_z=F), PointLoad(L, l_y=2 * F), PointLoad(L, q=0.3 * F)], [1e-4]
    )
    v = {k: r.root_loads[k][0] for k in NAMES}
    assert v["v_z"] == pytest.approx(F, rel=1e-9)
    assert v["m_y"] == pytest.approx(F * L, rel=1e-9)
    assert v["v_y"] == pytest.approx(2 * F, rel=1e-9)
    assert abs(v["m_z"]) == pytest.approx(2 * F * L, rel=1e-9)
    assert abs(v["m_x"]) == pytest.approx(0.3 * F, rel=1e-9)


def test_zero_mass_absorber_changes_nothing_and_superposition():
    cfg = paper_config("paper_table2_blade")
    W, w = cfg.rotor_speed, 150.0
    loads_a = LoadCase([PointLoad(6.604, l_z=2224.0)])
    loads_b = LoadCase([PointLoad(3.0, l_y=500.0 - 200.0j, q=80.0)])
    both = LoadCase(loads_a.point + loads_b.point)
    # the same cuts with and without the massless absorber (its station is a cut)
    base = BladeSystem(cfg.blade, [], W, 450.0, extra_stations=[2.0, 3.0, 6.604])
    ra = forced_response(base, loads_a, [w]).root_vector()
    rb = forced_response(base, loads_b, [w]).root_vector()
    rab = forced_response(base, both, [w]).root_vector()
    np.testing.assert_allclose(rab, ra + rb, rtol=1e-10, atol=1e-9 * np.abs(rab).max())
    zero = BladeSystem(
        cfg.blade,
        [Absorber("m", "mass", 2.0, 0.0, eta=0.1, zeta=0.2)],
        W,
        450.0,
        extra_stations=[3.0, 6.604],
    )
    np.testing.assert_allclose(forced_response(zero, both, [w]).root_vector(), rab, rtol=1e-9)


def test_response_grows_without_bound_at_a_natural_frequency():
    cfg = paper_config("paper_table2_blade")
    s = system_for(cfg)
    wn = natural_frequencies(s)[2].real
    mags = [
        np.abs(forced_response(s, cfg.loads, [wn * (1 + d)]).root_vector()).max()
        for d in (1e-2, 1e-3, 1e-4, 1e-5)
    ]
    # undamped: |F| ~ 1/|omega - omega_n|
    for a, b in zip(mags, mags[1:]):
        assert b / a == pytest.approx(10.0, rel=0.1)


def regular_response(system, loads, w):
    """Independent path: the paper's eq. (20) product with [P] (dividing by a1, a2) and
    eq. (28) for z_f(0)."""
    om = np.array([w])
    # forward segment propagators: the inverses of the march's backward ones
    props = np.linalg.inv(system.segments.propagators(om**2, balanced=False)[0])
    T = np.eye(10, dtype=complex)
    c = np.zeros(10, dtype=complex)
    ev = {}
    for j, a in enumerate(system.absorbers):
        ev.setdefault(system.edge_of(a.station), []).append(a.point_matrix(om)[0])
    ld = {system.edge_of(p.station): p.vector() for p in loads.point}
    for s in range(system.segments.count):
        T, c = props[s] @ T, props[s] @ c
        for P in ev.get(s + 1, ()):
            T, c = P @ T, P @ c
        if s + 1 in ld:
            c = c + ld[s + 1]
    zf0 = np.linalg.solve(T[5:, 5:], -c[5:])
    return np.array([zf0[0], zf0[1], zf0[2], -zf0[3], -zf0[4]])


@pytest.mark.parametrize("which", [0, 1])
def test_excitation_at_pendulum_frequency_is_the_limit(which):
    """Table 2 spherical case excited at omega_p1 and at omega_p2 exactly.

    * the constrained case is flagged and the result is finite;
    * it is the limit of the regular solution (paper's [P] with 1/a1, 1/a2, computed
      independently) at omega_p -+ eps, eps = 1e-6 omega_p: the symmetric mean and the
      one-sided Richardson extrapolations 2F(eps) - F(2 eps) match to 1e-5 relative
      (computed with the augmented solution off omega_p, which equals the regular one);
    * no jump: the one-sided differences are equal and opposite (1 %).
    The one-sided values themselves differ by ~2e-4: a pendulum mode sits 0.6 rad/s
    away, so the response changes at d ln F / d ln omega ~ 200 there (physics, not error).
    """
    cfg = paper_config("paper_table2_spherical")
    s = system_for(cfg)
    wp = s.absorbers[0].pendulum_frequencies[which]
    eps = 1e-6 * wp
    r = forced_response(s, cfg.loads, [wp])
    assert r.constrained.tolist() == [True]
    at = r.root_vector()[0]
    assert np.all(np.isfinite(at))
    # the augmented system is the regular method's physics: equal where [P] is well
    # conditioned; the regular 1/a terms lose about log10(1/|d|) digits of the ~1e-12 the
    # two agree to elsewhere (measured 3e-12 to 4e-10 at 60-200 rad/s), so 1e-8 at 1e-3
    # from omega_p, 1e-7 at 1e-4, and still 1e-5 at eps (reading notes)
    for d in (-1e-3, -1e-4, 1e-4, 1e-3):
        w = wp * (1 + d)
        ours = forced_response(s, cfg.loads, [w]).root_vector()[0]
        reg_w = regular_response(s, cfg.loads, w)
        assert np.linalg.norm(ours - reg_w) < (1e-8 if abs(d) >= 1e-3 else 1e-7) * np.linalg.norm(
            reg_w
        )
    reg = {d: regular_response(s, cfg.loads, wp + d * eps) for d in (-2, -1, 1, 2)}
    ours = forced_response(s, cfg.loads, [wp + d * eps for d in (-2, -1, 1, 2)]).root_vector()
    for i, d in enumerate((-2, -1, 1, 2)):
        assert np.linalg.norm(ours[i] - reg[d]) < 1e-5 * np.linalg.norm(reg[d])
    reg = {d: ours[i] for i, d in enumerate((-2, -1, 1, 2))}
    n = np.linalg.norm(at)
    assert np.linalg.norm(0.5 * (reg[-1] + reg[1]) - at) / n < 1e-5
    assert np.linalg.norm(2 * reg[1] - reg[2] - at) / n < 1e-5
    assert np.linalg.norm(2 * reg[-1] - reg[-2] - at) / n < 1e-5
    up, down = reg[1] - at, reg[-1] - at
    assert np.linalg.norm(up + down) < 0.01 * np.linalg.norm(up)
    assert not np.any(forced_response(s, cfg.loads, [wp * (1 + 1e-3)]).constrained)


def test_distributed_load_against_lumped_and_uniform_closed_form():
    """Eq. (24) by quadrature.  (a) omega -> 0, non-rotating, uniform l_z = p over the
    span: root shear p L and root moment p L^2/2.  (b) a narrow uniform patch equals the
    concentrated load of the same resultant at its centre (to the patch width squared)."""
    L, p = 5.0, 120.0
    blade = uniform(L)
    d = DistributedLoad(stations=[0.0, L], q=[0, 0], l_y=[0, 0], l_z=[p, p], span=L)
    s = BladeSystem(blade, [], 0.0, 100.0, extra_stations=[0.0, L])
    r = forced_response(s, LoadCase([], [d]), [1e-4])
    # (omega -> 0 as above: 1e-9, ten times the 5e-11 observed)
    assert r.root_loads["v_z"][0] == pytest.approx(p * L, rel=1e-9)
    assert r.root_loads["m_y"][0] == pytest.approx(p * L * L / 2, rel=1e-9)
    cfg = paper_config("paper_table2_spherical")
    a, b, F = 4.0, 4.002, 1000.0
    patch = DistributedLoad(
        stations=[a, b], q=[0, 0], l_y=[F / (b - a)] * 2, l_z=[-0.5 * F / (b - a)] * 2, span=6.604
    )
    sd = system_for(cfg)
    sd = BladeSystem(
        cfg.blade, cfg.absorbers, cfg.rotor_speed, 450.0, extra_stations=[a, b, 4.001]
    )
    rd = forced_response(sd, LoadCase([], [patch]), [150.0]).root_vector()[0]
    rp = forced_response(
        sd, LoadCase([PointLoad(4.001, l_y=F, l_z=-0.5 * F)]), [150.0]
    ).root_vector()[0]
    np.testing.assert_allclose(rd, rp, rtol=1e-5, atol=1e-5 * np.abs(rp).max())


def test_loads_inboard_and_outboard_of_the_absorber():
    """Superposition holds across the absorber station and the response differs."""
    cfg = paper_config("paper_table2_spherical")
    s = BladeSystem(cfg.blade, cfg.absorbers, cfg.rotor_speed, 450.0, extra_stations=[0.8, 5.0])
    r_in = forced_response(s, [PointLoad(0.8, l_z=100.0)], [150.0]).root_vector()
    r_out = forced_response(s, [PointLoad(5.0, l_z=100.0)], [150.0]).root_vector()
    r_both = forced_response(
        s, [PointLoad(0.8, l_z=100.0), PointLoad(5.0, l_z=100.0)], [150.0]
    ).root_vector()
    np.testing.assert_allclose(r_both, r_in + r_out, rtol=1e-9, atol=1e-9 * np.abs(r_both).max())


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_frequency_is_a_config_error(bad):
    cfg = paper_config("paper_table2_blade")
    with pytest.raises(ConfigError, match="frequency"):
        response_for(cfg, [bad])
