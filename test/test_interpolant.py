"""The rotor-speed interpolant behind the node's and replay's estimates.

Expected values come from closed forms (the generic interpolant) and from the transfer
solution itself (``forced_response`` on the same model, and on a model with twice the
segments, whose difference is the discretisation error the interpolant must stay below).
"""

import numpy as np
import pytest

from rotor_pendulum_ros.core import BladeSystem, LoadCase, PointLoad
from rotor_pendulum_ros.config import flat_parameters, config_from_parameters, paper
from rotor_pendulum_ros.core.estimator import Estimator
from rotor_pendulum_ros.core.interpolant import PiecewiseChebyshev
from rotor_pendulum_ros.core.response import forced_response

from helpers import NAMES


def test_interpolant_of_entire_functions_is_at_round_off():
    """exp, cos and a polynomial with a removable 0/0 at x = 0 (sin x / x): closed forms;
    1e-12 relative to each entry's size (the acceptance tolerance)."""

    def f(x):
        with np.errstate(invalid="ignore", divide="ignore"):
            sinc = np.where(x == 0.0, 1.0, np.sin(x) / np.where(x == 0.0, 1.0, x))
        return np.stack(
            [np.exp(2j * x), np.cos(3 * x) + 1j * x**3, sinc + 0j, 1e-6 * x**2 + 0j], axis=1
        ).reshape(-1, 2, 2)

    P = PiecewiseChebyshev.build(f, 0.0, 5.0, (2, 2), degree=16, octaves=4)
    assert P.covered
    x = np.concatenate([[0.0, 1e-3, 5.0], np.random.default_rng(0).uniform(0, 5, 200)])
    ref = f(x)
    got = P(x)
    scale = np.abs(ref).max(axis=0)
    assert np.max(np.abs(got - ref) / scale) < 1e-12


def test_a_trimmed_interpolant_drops_only_round_off_terms():
    """A cubic and exp(x/4) on [0, 8] in one piece of 14 points (27 terms after the
    refit): with ``trim`` the cubic's entry needs its four terms and exp's 13 or 14 (on
    the piece exp(1 + t), whose terms are 2 e I_j(1) / e^2 ~ 1 / (2^j j!): 2e-14 at j =
    13), so the piece keeps about 14 of the 27; the values stay within the trim (1e-13,
    relative to each entry's magnitude) of the closed forms at 200 points, plus the
    1e-15 round-off of the sums."""

    def f(x):
        return np.stack([1.0 + 2.0 * x - 0.5 * x**3, np.exp(0.25 * x)], axis=1)

    full = PiecewiseChebyshev.build(f, 0.0, 8.0, (2,), degree=14, octaves=0, max_depth=0)
    cut = PiecewiseChebyshev.build(f, 0.0, 8.0, (2,), degree=14, octaves=0, max_depth=0,
                                   trim=1e-13)
    kept = cut.pieces[0].coeffs.shape[0]
    assert full.pieces[0].coeffs.shape[0] == 27 and 12 <= kept <= 16
    x = np.random.default_rng(1).uniform(0.0, 8.0, 200)
    ref = f(x)
    scale = np.abs(ref).max(axis=0)
    assert np.max(np.abs(cut(x) - ref) / scale) < 1e-13 + 1e-14


def test_interpolant_leaves_a_kink_to_the_function():
    """|x - 1| is not analytic: the pieces next to the kink cannot meet the tolerance
    and are left to the function, which ``__call__`` then evaluates (exactly)."""

    def f(x):
        return np.abs(x - 1.0 / 3.0)[:, None, None] + 0j
    P = PiecewiseChebyshev.build(f, 0.0, 1.0, (1, 1), degree=8, octaves=0, max_depth=3)
    assert not P.covered
    x = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(P(x, direct=f)[:, 0, 0].real, np.abs(x - 1.0 / 3.0), atol=1e-12)
    with pytest.raises(ValueError):
        P(np.array([1.0 / 3.0]))


def _config(name, **changes):
    p = flat_parameters(paper.cases()[name])
    p.update(changes)
    return config_from_parameters(p, source=name)


CASES = {
    "spherical": _config("paper_table2_spherical"),
    "simple": _config("paper_table2_simple"),
    # offsets, a cg offset, a mass absorber and 3/rev: not the paper's geometry
    "offsets": _config(
        "paper_table2_spherical",
        **{
            "absorbers.pendulum.eta": 0.05,
            "absorbers.pendulum.zeta": 0.15,
            "blade.cg_offset": [0.02, -0.01],
            "blade.hub_offset": 0.3,
            "excitation.harmonic": 3,
            "absorbers.names": ["pendulum", "tipmass"],
            "absorbers.tipmass.type": "mass",
            "absorbers.tipmass.mass": 2.0,
            "absorbers.tipmass.station": 5.5,
            "absorbers.tipmass.length": 0.0,
        },
    ),
    "fixed_frequency": _config("paper_table2_simple", **{"excitation.frequency": 120.0}),
}


def _direct(est, system, W, load):
    st, span = est.settings.harmonic_load_station, est.config.blade.span
    r = forced_response(
        system, LoadCase([PointLoad(st, q=load[0], l_y=load[1], l_z=load[2], span=span)]), W
    )
    return np.stack([r.root_loads[k] for k in NAMES], axis=1)


@pytest.mark.parametrize("name", sorted(CASES))
def test_estimates_equal_the_transfer_solution(name):
    """Root loads from the interpolant against ``forced_response`` on the same model at
    200 rotor speeds of rung 0 (from 1e-3 rad/s up to its design speed).

    Tolerance: 1e-7 of the largest root load of the same input (mixed units: moments and
    shears of one load case).  The interpolant is accepted at 1e-10 on its entries (the
    march's outputs carry ~1e-11 of round-off); the model with twice the
    segments differs from this one by up to 1e-5 to 2e-4 (median 2e-9 to 1e-6) at the
    same points, so the interpolant adds far less than the discretisation already has
    (asserted on the medians).
    """
    cfg = CASES[name]
    est = Estimator(cfg)
    system = est.system(cfg.rotor_speed)
    hi = system.rotor_speed
    W = np.concatenate(
        [np.geomspace(1e-3, hi, 100), np.random.default_rng(1).uniform(0.0, hi, 100)]
    )
    if cfg.frequency > 0.0:
        W = np.concatenate([[0.0], W])  # a fixed frequency is excited at rest too
    load = (30.0 + 5j, -200.0, 2224.0)
    got = est.estimate_many(W, np.tile(load, (W.size, 1)))
    got = np.stack([got.root_loads[k] for k in NAMES], axis=1)
    ref = _direct(est, system, W, load)
    scale = np.abs(ref).max(axis=1, keepdims=True)
    err = np.abs(got - ref) / scale
    assert est.sweep(0).covered  # the fast path served every point
    assert err.max() < 1e-7, f"{name}: interpolant vs transfer {err.max():.2e}"
    fine = BladeSystem(
        cfg.blade,
        cfg.absorbers,
        hi,
        1.0,
        extra_stations=[est.settings.harmonic_load_station],
        excitation=est.excitation_line(),
        refinement=2.0,
    )
    disc = np.abs(_direct(est, fine, W, load) - ref) / scale
    assert np.median(err) < 0.1 * np.median(disc)
    # one estimate at a time is the same computation
    one = est.estimate(float(W[7]), load)
    np.testing.assert_allclose(
        [one.root_loads[k] for k in NAMES], got[7], rtol=1e-12, atol=1e-12 * scale[7, 0]
    )


def test_estimate_at_the_pendulum_frequency_is_the_constrained_solution():
    """Excitation at omega_p1 of the spherical pendulum (Omega where 4 Omega = omega_p1):
    flagged constrained, finite, and equal to the transfer solution (1e-7)."""
    cfg = CASES["spherical"]
    est = Estimator(cfg)
    system = est.system(cfg.rotor_speed)
    ab = system.absorbers[0]
    # a1 = w^2 l - W^2 base with w = 4 W has no zero for W > 0 unless base = 16 l: use
    # the frequency-line form of omega_p1 directly instead
    wp1 = ab.pendulum_frequencies_at(cfg.rotor_speed)[0]
    fixed = Estimator(_config("paper_table2_spherical", **{"excitation.frequency": float(wp1)}))
    e = fixed.estimate(cfg.rotor_speed, (0.0, 0.0, 2224.0))
    assert e.constrained
    ref = _direct(
        fixed, fixed.system(cfg.rotor_speed), np.array([cfg.rotor_speed]), (0.0, 0.0, 2224.0)
    )[0]
    got = np.array([e.root_loads[k] for k in NAMES])
    assert np.all(np.isfinite(got))
    assert np.max(np.abs(got - ref)) < 1e-7 * np.max(np.abs(ref))


def _refinement_spread(cfg, W):
    """Largest difference of the root loads between models with 2 and 4 x the segments
    (fixed rotor speed W, excitation 4 W), relative to the largest root load."""
    lc = LoadCase([PointLoad(cfg.blade.span, l_z=2224.0, span=cfg.blade.span)])
    out = [
        forced_response(
            BladeSystem(
                cfg.blade, cfg.absorbers, W, 4 * W, extra_stations=[cfg.blade.span], refinement=r
            ),
            lc,
            [4 * W],
        ).root_vector()[0]
        for r in (2.0, 4.0)
    ]
    return np.max(np.abs(out[0] - out[1])) / np.max(np.abs(out[1]))
