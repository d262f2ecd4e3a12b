"""Accuracy of the Magnus field integration."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rotor_pendulum_ros.core import BladeSystem, system_for
from rotor_pendulum_ros.core.field import section_matrices
from rotor_pendulum_ros.core.modes import natural_frequencies

from helpers import paper_config


@pytest.mark.parametrize(
    "name", ["paper_table1_spherical", "paper_table2_spherical", "paper_table1_blade"]
)
def test_doubling_segments_changes_no_frequency_by_1e6(name, validation):
    cfg = paper_config(name)
    base = natural_frequencies(system_for(cfg, max_frequency=450.0))
    fine = natural_frequencies(
        BladeSystem(cfg.blade, cfg.absorbers, cfg.rotor_speed, 450.0, refinement=2.0)
    )
    assert base.size == fine.size
    validation(
        f"{name}: frequencies at the design speed, segments doubled",
        "own refinement (discretisation error)",
        1e-6,
        np.max(np.abs(fine.real / base.real - 1)),
    )


def magnus_T(blade, rotor_speed, w, refinement):
    """Root-to-tip product of the Magnus steps of ``blade`` at ``w`` [rad/s] (and the
    model): each step's exponent is the negated backward one the march uses (the method
    is time-symmetric)."""
    import scipy.linalg

    sysm = BladeSystem(blade, [], rotor_speed, 450.0, refinement=refinement)
    T = np.eye(10)
    for X in sysm.segments.exponents(np.array([w * w]))[0]:
        T = scipy.linalg.expm(-X) @ T
    return T, sysm


def test_transfer_matrix_matches_dop853_with_sixth_order(validation):
    """T(R) of the twisted blade at 300 rad/s against an independent integration of
    T' = A T with scipy's DOP853 at rtol 1e-12 (different method, same A(x)).  The
    default segmentation is tuned for frequencies (1e-6); its transfer matrix is good to
    1e-5 here, and halving the step divides the error by 2^6 = 64 (sixth order: accept
    30..130)."""
    cfg = paper_config("paper_table2_blade")
    w = 300.0
    blade = cfg.blade

    T1, sysm = magnus_T(blade, cfg.rotor_speed, w, 1.0)
    T2, _ = magnus_T(blade, cfg.rotor_speed, w, 2.0)

    def rhs(x, y):
        Ac, AW, Aw = section_matrices(
            blade,
            np.array([x]),
            blade.interval_index(np.array([x])),
            sysm.tension_per_omega2(np.array([x])),
        )
        A = Ac[0] + sysm.rotor_speed**2 * AW[0] + w * w * Aw[0]
        return (A @ y.reshape(10, 10)).ravel()

    sol = solve_ivp(
        rhs, (0.0, blade.span), np.eye(10).ravel(), method="DOP853", rtol=1e-12, atol=1e-14
    )
    ref = sol.y[:, -1].reshape(10, 10)
    # compare column by column relative to each column's size (columns mix units)
    e1 = np.max(np.linalg.norm(T1 - ref, axis=0) / np.linalg.norm(ref, axis=0))
    e2 = np.max(np.linalg.norm(T2 - ref, axis=0) / np.linalg.norm(ref, axis=0))
    validation(
        "transfer matrix of the twisted blade at 300 rad/s (Magnus-6, default steps)",
        "independent integration (scipy DOP853, rtol 1e-12)",
        1e-5,
        e1,
        "relative, per column",
    )
    assert e2 < 2e-7
    assert 30.0 < e1 / e2 < 130.0


def _tabulated_blade(cfg, n):
    """The paper blade with smoothly varying properties (a taper with a wave, a parabolic
    pretwist) tabulated at ``n`` stations: linear between them, so with a kink at each."""
    import dataclasses

    b = cfg.blade
    x = np.linspace(0.0, b.span, n)
    t = x / b.span
    f = 1.0 - 0.6 * t + 0.3 * np.sin(7.0 * t)
    return dataclasses.replace(
        b,
        stations=x,
        **{
            k: getattr(b, k)[0] * f
            for k in ("mass", "ei_flap", "ei_chord", "gj", "mk1_sq", "mk2_sq")
        },
        cg_offset=np.full(n, b.cg_offset[0]),
        loss_factor=np.full(n, b.loss_factor[0]),
        pretwist=b.pretwist[-1] * t**2,
    )


def test_table_breakpoints_lie_inside_segments_without_loss(validation):
    """A blade tabulated at 100 stations is cut where the wavenumber asks, not at its 99
    intervals (``field._gauss_values`` integrates the step's moments across the kinks):
    its segments are as few as the paper blade's (31, against 200 when every breakpoint
    was a cut), and its frequencies at 100 rad/s agree with the former segmentation
    (every breakpoint a cut, via extra_stations) with twice its segments to 1e-7, the
    discretisation target of ``model.STEP_PER_WAVENUMBER`` (measured 4e-8, the paper
    blade's own 2.6e-8 at these settings)."""
    cfg = paper_config("paper_table2_spherical")
    blade = _tabulated_blade(cfg, 100)
    W = 100.0
    s = BladeSystem(blade, cfg.absorbers, W, 450.0)
    paper = BladeSystem(cfg.blade, cfg.absorbers, W, 450.0)
    assert s.segments.count <= paper.segments.count + 2 < 99
    ref = BladeSystem(
        blade, cfg.absorbers, W, 450.0, extra_stations=blade.stations, refinement=2.0
    )
    assert ref.segments.count >= 2 * 2 * 99
    f, fr = natural_frequencies(s), natural_frequencies(ref)
    assert f.size == fr.size
    validation(
        "100-station tabulated blade at 100 rad/s: breakpoints inside segments",
        "every breakpoint a cut, segments doubled (former segmentation)",
        1e-7,
        np.max(np.abs(f.real / fr.real - 1.0)),
    )


def test_transfer_across_breakpoints_matches_dop853():
    """T(R) of the 100-station blade at 300 rad/s, its Magnus steps spanning table
    breakpoints, against DOP853 (rtol 1e-12) integrating A(x) interval by interval
    (restarted at every breakpoint, so the kinks cost it nothing): within the 1e-5 of the
    smooth blade's default steps (test above), and sixth order kept (halving the steps
    divides the error by 30..130)."""
    cfg = paper_config("paper_table2_blade")
    blade = _tabulated_blade(cfg, 100)
    w = 300.0
    T1, sysm = magnus_T(blade, cfg.rotor_speed, w, 1.0)
    T2, _ = magnus_T(blade, cfg.rotor_speed, w, 2.0)
    assert sysm.segments.count < 99
    y = np.eye(10).ravel()
    st = blade.stations
    for k in range(st.size - 1):

        def rhs(x, y, k=k):
            Ac, AW, Aw = section_matrices(
                blade, np.array([x]), np.array([k]), sysm.tension_per_omega2(np.array([x]))
            )
            A = Ac[0] + sysm.rotor_speed**2 * AW[0] + w * w * Aw[0]
            return (A @ y.reshape(10, 10)).ravel()

        y = solve_ivp(rhs, (st[k], st[k + 1]), y, method="DOP853", rtol=1e-12, atol=1e-14).y[
            :, -1
        ]
    ref = y.reshape(10, 10)
    e1 = np.max(np.linalg.norm(T1 - ref, axis=0) / np.linalg.norm(ref, axis=0))
    e2 = np.max(np.linalg.norm(T2 - ref, axis=0) / np.linalg.norm(ref, axis=0))
    assert e1 < 1e-5
    assert 30.0 < e1 / e2 < 130.0, (e1, e2)
