"""Closed forms and published benchmarks for the blade field and the absorbers."""

import math

import numpy as np
import pytest

from rotor_pendulum_ros.core import Absorber, Blade, BladeSystem, modal_analysis

from helpers import BL, uniform_blade


def freqs(blade, absorbers=(), W=0.0, top=450.0):
    res = modal_analysis(BladeSystem(blade, absorbers, W, top), top)
    return res


def test_non_rotating_cantilever_flap_chord_torsion(validation):
    """Euler-Bernoulli cantilever (bL)^2 sqrt(EI/m L^4) and uniform shaft (2n-1) pi/2L
    sqrt(GJ/I).  A uniform field is integrated exactly (constant A: the Magnus step is the
    exponential), so what is left is the root solver's tolerance (1e-11 relative) and
    round-off: 1e-10 (observed 3.6e-12 to 1.2e-11 on different CPUs)."""
    L, m, ei1, ei2, gj, ip = 5.0, 10.0, 1e5, 3e6, 5e4, 0.2
    b = uniform_blade(L, m, ei1, ei2, gj, 0.05, 0.15)
    res = freqs(b)
    flap = [x * x * math.sqrt(ei1 / (m * L**4)) for x in BL]
    chord = [x * x * math.sqrt(ei2 / (m * L**4)) for x in BL]
    tors = [(2 * n - 1) * math.pi / (2 * L) * math.sqrt(gj / ip) for n in (1, 2, 3)]
    expected = sorted(
        [(f, "F") for f in flap] + [(f, "C") for f in chord] + [(f, "T") for f in tors]
    )
    expected = [e for e in expected if e[0] < 450.0]
    assert len(res.modes) == len(expected)
    validation(
        "non-rotating uniform cantilever: flap, chord, torsion frequencies",
        "closed form (Euler-Bernoulli, uniform shaft)",
        1e-10,
        max(abs(mode.frequency / f - 1) for mode, (f, _) in zip(res.modes, expected)),
    )
    for mode, (f, lab) in zip(res.modes, expected):
        assert mode.label == lab


def test_rotating_uniform_beam_benchmark(validation):
    """Hodges & Rutkowski (AIAA J. 19, 1981), rotating uniform cantilever, dimensionless
    speed Omega sqrt(m L^4/EI) = 12: flap frequencies 13.1702, 37.6031, 79.6145 in units of
    sqrt(EI/m L^4) (published to 6 digits, so 1e-5)."""
    L, m, ei = 5.0, 10.0, 1e5
    unit = math.sqrt(ei / (m * L**4))
    W = 12.0 * unit
    b = uniform_blade(L, m, ei, 1e9, 1e9, 0.0, 0.0)
    res = freqs(b, W=W, top=85.0 * unit)
    flap = [mo.frequency / unit for mo in res.modes if mo.label == "F"]
    assert len(flap) == 3
    validation(
        "rotating uniform cantilever, speed 12: first three flap frequencies",
        "Hodges & Rutkowski 1981 (6 digits)",
        1e-5,
        np.max(np.abs(np.array(flap) / [13.1702, 37.6031, 79.6145] - 1)),
    )


def test_lag_equals_flap_minus_omega_squared(validation):
    """Uniform untwisted blade without offsets: the lag equation is the flap equation
    with omega^2 + Omega^2 in place of omega^2, so w_lag^2 = w_flap(EI_chord)^2 - Omega^2."""
    W = 30.0
    a = freqs(uniform_blade(ei1=1e5, ei2=4e5), W=W)
    b = freqs(uniform_blade(ei1=4e5, ei2=1e9), W=W, top=500.0)
    lag = [mo.frequency for mo in a.modes if mo.label == "C"]
    flap = [mo.frequency for mo in b.modes if mo.label == "F"]
    assert len(lag) >= 2
    validation(
        "rotating uniform blade: lag = flap frequency with omega^2 - Omega^2",
        "closed-form identity of the equations",
        1e-6,
        max(abs(f / math.sqrt(flap[k] ** 2 - W**2) - 1) for k, f in enumerate(lag)),
    )


def test_rotating_torsion_propeller_moment(validation):
    """Uniform untwisted shaft: GJ phi'' + (omega^2 I - Omega^2 (mk2 - mk1)) phi = 0, so
    w^2 = w0^2 + Omega^2 (mk2 - mk1)/I (A65 with cos 2 beta = 1).  Exact field: the root
    solver's tolerance bounds the error, 1e-10 (observed 6e-16 to 9e-16)."""
    L, gj, mk1, mk2, W = 5.0, 5e4, 0.05, 0.15, 40.0
    b = uniform_blade(L, 10.0, 1e9, 1e10, gj, mk1, mk2)
    res = freqs(b, W=W, top=500.0)
    tors = [mo.frequency for mo in res.modes if mo.label == "T"]
    ip = mk1 + mk2
    assert len(tors) == 2  # the third, at 786 rad/s, is above the band
    worst = 0.0
    for n, f in zip((1, 2, 3), tors):
        w0 = (2 * n - 1) * math.pi / (2 * L) * math.sqrt(gj / ip)
        worst = max(worst, abs(f / math.sqrt(w0**2 + W**2 * (mk2 - mk1) / ip) - 1))
    validation(
        "rotating uniform shaft: torsion with the propeller moment",
        "closed form (A65)",
        1e-10,
        worst,
    )


def test_pendulum_frequencies_eq8_with_offsets():
    """eq. (8) with the hinge offset: omega_p1 = Omega sqrt(r/l), omega_p2 =
    Omega sqrt((r + l)/l), r = |(x_A, y_A)| since the rod points away from the axis
    (eq. 7); and the angle equations are singular exactly there."""
    b = uniform_blade(collective=math.radians(12.0), twist=math.radians(-10.0))
    W = 37.7
    ab = Absorber("p", "spherical", 1.4, 6.8, 0.127, eta=0.05, zeta=0.2)
    sysm = BladeSystem(b, [ab], W, 300.0)
    a = sysm.absorbers[0]
    beta = math.radians(12.0) - math.radians(10.0) * 1.4 / 5.0
    yA = 0.05 * math.cos(beta) - 0.2 * math.sin(beta)
    r = math.hypot(1.4, yA)
    assert a.y == pytest.approx(yA, rel=1e-12)
    assert math.tan(a.theta01) == pytest.approx(-yA / 1.4, rel=1e-12)
    p1, p2 = a.pendulum_frequencies
    assert p1 == pytest.approx(W * math.sqrt(r / 0.127), rel=1e-12)
    assert p2 == pytest.approx(W * math.sqrt((r + 0.127) / 0.127), rel=1e-12)
    _, _, _, Et = a.blocks(np.array([p1, p2]))
    assert abs(np.linalg.det(Et[0])) < 1e-9 and abs(np.linalg.det(Et[1])) < 1e-9


@pytest.mark.parametrize("kind", ["spherical", "simple", "mass"])
def test_vanishing_absorber_mass(kind, validation):
    """M = 0: the blade's frequencies are unchanged and the only new roots are the
    uncoupled pendulum frequencies (a decoupled pendulum); 1e-7 relative."""
    b = uniform_blade(ei1=1e5, ei2=5e5, e=-0.02, collective=0.1, twist=-0.17)
    W = 30.0
    bare = freqs(b, W=W, top=300.0)
    ab = Absorber("p", kind, 1.6, 0.0, 0.15 if kind != "mass" else 0.0)
    res = freqs(b, [ab], W=W, top=300.0)
    p1, p2 = BladeSystem(b, [ab], W, 300.0).absorbers[0].pendulum_frequencies
    extra = [p for p in (p1, p2) if p is not None]
    expected = sorted(list(bare.frequencies) + extra)
    assert len(res.frequencies) == len(expected)
    validation(
        f"{kind} absorber of zero mass: blade modes unchanged plus omega_p",
        "limit (decoupled pendulum, eq. 8)",
        1e-7,
        np.max(np.abs(res.frequencies / np.array(expected) - 1)),
    )
    pm = [m.frequency for m in res.modes if m.pendulum_mode]
    np.testing.assert_allclose(pm, sorted(extra), rtol=1e-7)


def test_stepped_shaft_torsion_closed_form(validation):
    """A step in the tables (a station listed twice): a clamped-free shaft of two uniform
    parts has tan(k1 L1) tan(k2 L2) = GJ1 k1 / (GJ2 k2), k_i = omega sqrt(I_i / GJ_i).
    Each part's field is exact; the roots of both by their solvers' tolerances: 1e-10
    (observed 4e-16 to 7e-16)."""
    from scipy.optimize import brentq

    L1, L2, gj1, gj2, i1, i2 = 2.0, 3.0, 8e4, 3e4, 0.3, 0.1
    b = Blade(
        span=L1 + L2,
        hub_offset=0.0,
        stations=[0.0, L1, L1, L1 + L2],
        mass=[10.0] * 4,
        ei_flap=[1e9] * 4,
        ei_chord=[1e10] * 4,
        gj=[gj1, gj1, gj2, gj2],
        mk1_sq=[0.0, 0.0, 0.0, 0.0],
        mk2_sq=[i1, i1, i2, i2],
        cg_offset=[0.0] * 4,
        pretwist=[0.0] * 4,
    )
    res = freqs(b, top=700.0)
    tors = [m.frequency for m in res.modes if m.label == "T"]

    def g(w):
        k1, k2 = w * math.sqrt(i1 / gj1), w * math.sqrt(i2 / gj2)
        return math.sin(k1 * L1) * math.sin(k2 * L2) * gj2 * k2 - gj1 * k1 * math.cos(
            k1 * L1
        ) * math.cos(k2 * L2)

    grid = np.linspace(1.0, 700.0, 20000)
    vals = [g(w) for w in grid]
    exact = [
        brentq(g, a, c) for a, c, fa, fc in zip(grid, grid[1:], vals, vals[1:]) if fa * fc < 0
    ]
    assert len(tors) == len(exact) >= 2
    validation(
        "stepped shaft (a station listed twice): torsion frequencies",
        "closed form (transcendental equation)",
        1e-10,
        np.max(np.abs(np.array(tors) / np.array(exact) - 1)),
    )


def test_the_assignment_is_scipys():
    """core.assignment (the mode pairing's linear assignment, without importing
    scipy.optimize) against scipy.optimize.linear_sum_assignment, an independent
    implementation: 600 matrices of 1-11 rows and columns, both orientations.  Real-valued
    costs have one optimum: the same pairs; integer costs with ties: the same total (to
    1e-12) with each row and column used once."""
    from scipy.optimize import linear_sum_assignment as scipys

    from rotor_pendulum_ros.core.assignment import linear_sum_assignment

    rng = np.random.default_rng(7)
    for k in range(600):
        n, m = rng.integers(1, 12, size=2)
        c = rng.normal(size=(n, m)) if k % 2 else rng.integers(0, 4, size=(n, m)) * 1.0
        r1, c1 = scipys(c)
        r2, c2 = linear_sum_assignment(c)
        assert len(r2) == min(n, m) and len(set(c2)) == len(c2) and len(set(r2)) == len(r2)
        assert abs(c[r1, c1].sum() - c[r2, c2].sum()) <= 1e-12 * (1 + abs(c).sum())
        if k % 2:
            assert np.array_equal(r1, r2) and np.array_equal(c1, c2)
    empty = linear_sum_assignment(np.zeros((0, 3)))
    assert empty[0].size == 0 and empty[1].size == 0


def test_the_balancing_is_lapacks():
    """core.field.balance_scale (the exponent's balancing, without importing scipy.linalg)
    against scipy.linalg.matrix_balance (LAPACK's dgebal, job 'S'): the same powers of two
    to the bit on 400 nonnegative matrices of 2-13 rows spanning 16 decades, some entries
    zero -- so every propagator, and every output, is the same as with LAPACK's."""
    import scipy.linalg

    from rotor_pendulum_ros.core.field import balance_scale

    rng = np.random.default_rng(3)
    for _ in range(400):
        n = rng.integers(2, 14)
        m = np.abs(rng.normal(size=(n, n))) * 10.0 ** rng.uniform(-8, 8, size=(n, n))
        m[rng.random((n, n)) < 0.3] = 0.0
        with np.errstate(invalid="ignore"):  # scipy's own cast of its permutation output
            _, (expected, _) = scipy.linalg.matrix_balance(m, permute=False, separate=True)
        assert np.array_equal(balance_scale(m), expected)
