"""Root search: close pairs, no poles reported (Fig. 4), complex roots with offsets."""

import math

import numpy as np
import pytest

from rotor_pendulum_ros.core import Absorber, BladeSystem, modal_analysis, system_for
from rotor_pendulum_ros.core.modes import band_function, root_cluster
from rotor_pendulum_ros.core.roots import contour_points, count_roots, find_roots, search_band

from helpers import BL, paper_config, uniform_blade


def test_polynomial_with_close_and_double_roots():
    """Known roots, two of them 1e-4 apart (far below the 1.0 grid step, no sign change
    between grid points) and one complex pair member just off the axis."""
    roots = np.array([3.0, 10.0, 10.0001, 17.5 + 1e-3j, 31.0])

    def f(z):
        return np.prod(z[:, None] - roots[None, :], axis=1) * np.exp(0.1 * z)
    found = find_roots(f, 0.5, 40.0, n_grid=40)
    np.testing.assert_allclose(np.sort_complex(found), np.sort_complex(roots), rtol=1e-9)


def test_close_pairs_of_two_nearly_identical_pendulums():
    """Two light spherical pendulums 1e-5 m apart: four pendulum modes within 2e-3 rad/s
    pairs (grid step 2 rad/s) next to the four uncoupled frequencies, all found; plus the
    eight blade modes.  As M -> 0 each root tends to an omega_p (test_closed_forms), so
    at M = 1 g they lie within 0.01 rad/s of them."""
    cfg = paper_config("paper_table1_blade")
    ab = [
        Absorber("a", "spherical", 1.60, 0.001, 0.15, zeta=0.1),
        Absorber("b", "spherical", 1.60001, 0.001, 0.15, zeta=0.1),
    ]
    s = BladeSystem(cfg.blade, ab, cfg.rotor_speed, 450.0)
    res = modal_analysis(s)
    assert len(res.modes) == 12
    wp = sorted(p for a in s.absorbers for p in a.pendulum_frequencies)
    pend = sorted(m.frequency for m in res.modes if m.pendulum_mode)
    assert len(pend) == 4
    np.testing.assert_allclose(pend, wp, atol=0.01)
    assert min(np.diff(pend)) > 1e-5


def test_no_pole_reported_as_root():
    """Fig. 4: the paper's determinant det T_ff changes sign through a pole at each
    omega_p; ours is finite and non-zero there, and no reported root sits at omega_p."""
    cfg = paper_config("paper_table1_spherical")
    s = system_for(cfg)
    p1, p2 = s.absorbers[0].pendulum_frequencies
    res = modal_analysis(s)
    for wp in (p1, p2):
        assert min(abs(res.frequencies - wp)) > 0.5
        raw = s.paper_determinant(np.array([wp - 1e-4, wp + 1e-4])).real
        assert raw[0] * raw[1] < 0  # sign change without a root
        far = s.paper_determinant(np.array([wp - 0.5])).real
        assert abs(raw[0]) > 100 * abs(far[0])  # ... because it blows up
        ours = s.determinant(np.array([wp - 1e-4, wp + 1e-4]))
        assert ours.real[0] * ours.real[1] > 0 and np.all(np.abs(ours) > 0)


def test_offsets_give_complex_roots_reported_by_real_part():
    """Table 2 spherical geometry (zeta_A = 20.32 cm): the roots are complex with small
    imaginary parts (reading notes: 1e-4 to 3e-2 rad/s); without offsets they are real."""
    res = modal_analysis(system_for(paper_config("paper_table2_spherical")))
    im = np.array([abs(m.frequency_imag) for m in res.modes])
    assert im.max() > 1e-6 and im.max() < 0.1
    res0 = modal_analysis(system_for(paper_config("paper_table1_spherical")))
    assert max(abs(m.frequency_imag) for m in res0.modes) < 1e-9


@pytest.mark.slow
def test_continuation_catches_roots_entering_the_band():
    """A run-up in 2.5 rad/s steps with the band's top at 150 rad/s, where flap and
    pendulum modes climb out of the band and (run down) back into it: the continued roots
    (``fan_diagram``'s path, margin set by the step) equal the full scan at every speed.
    Tolerance 1e-8: near the band's top the determinant's round-off moves a root by up to
    ~2e-9 relative (measured), so two searches from different starts agree to that."""
    from rotor_pendulum_ros.core.modes import natural_frequencies, predict_roots

    cfg = paper_config("paper_table2_spherical")
    speeds = np.concatenate([np.arange(0.0, 75.1, 2.5), np.arange(72.5, -0.1, -2.5)])
    history = []
    for W in speeds:
        s = BladeSystem(cfg.blade, cfg.absorbers, float(W), 150.0)
        cont = natural_frequencies(
            s,
            150.0,
            guesses=predict_roots(history[-2:], W),
            speed_step=(W - history[-1][0]) if history else None,
        )
        full = natural_frequencies(s, 150.0)
        history.append((W, cont))
        assert len(cont) == len(
            full
        ), f"Omega={W}: {np.round(cont.real, 2)} vs {np.round(full.real, 2)}"
        np.testing.assert_allclose(np.sort(cont.real), np.sort(full.real), rtol=1e-8)
    counts = [len(h[1]) for h in history]
    assert max(counts) > min(counts)  # roots did cross the band's top


def test_a_tall_contour_is_counted_from_one_batch_of_values():
    """``contour_points`` holds every sample of ``count_roots``' contour, the inner points
    of its vertical edges too (a contour taller than half a cell has them: the
    continuation's counts at the band's ends, evaluated with the secant's starts in one
    march), so that counting from those values calls the function no more where no
    edge needs subdividing; the count is the closed form's (a polynomial's roots: one
    0.8 off the axis inside the 2 rad/s half height, two outside the contour)."""
    roots = np.array([445.0 + 0.8j, 445.0 + 6.0j, 425.0])

    def fun(z):
        z = np.asarray(z, dtype=complex)
        return np.prod((z[..., None] - roots) / 20.0, axis=-1)

    calls = []

    def counted(z):
        calls.append(np.size(z))
        return fun(z)

    args = (440.0, 450.0, 4, 2.0)  # three cells of 3.3 rad/s: two pieces a half-edge
    pts = contour_points(*args, cluster=4)
    assert pts.size > 2 * 7 + 2  # the vertical edges' inner points are among them
    n, reliable = count_roots(counted, *args, values=fun(pts), cluster=4)
    assert (n, reliable) == (1, True) and calls == []
    assert count_roots(counted, *args, cluster=4) == (1, True) and len(calls) == 1


def test_interpolated_propagators_equal_the_exponentials():
    """The per-segment Chebyshev interpolant of exp(Omega^[6](s)) against the Pade
    exponential at 200 frequencies over the band (and complex ones next to the axis), in
    the balanced (dimensionless) coordinates the interpolant works in: 1e-12 relative to
    each segment matrix's largest entry (its acceptance tolerance; measured ~4e-15)."""
    cfg = paper_config("paper_table2_spherical")
    for W in (0.0, 37.7):
        s = BladeSystem(cfg.blade, cfg.absorbers, W, 450.0)
        seg = s.segments
        w = np.concatenate([np.random.default_rng(2).uniform(0.0, 450.0, 200), [0.0, 450.0]])
        for z in (w, w * (1 + 1e-7j)):
            d = seg.scale
            got = seg.propagators(z * z) / d[:, None] * d[None, :]
            ref = seg.propagators(z * z, exact=True) / d[:, None] * d[None, :]
            scale = np.abs(ref).max(axis=(2, 3), keepdims=True)
            assert np.max(np.abs(got - ref) / scale) < 1e-12
        assert seg._interpolant is not None and seg._interpolant.covered


def _alike(k, spread, hinge_damping=0.0):
    """k spherical pendulums like the paper's (Table 2), ``spread`` m apart from its
    station, a k-th of its mass each: pendulums tuned alike, their modes side by side."""
    cfg = paper_config("paper_table2_spherical")
    a = cfg.absorbers[0]
    return cfg, [
        Absorber(f"p{i}", "spherical", a.station + spread * i, a.mass / k, a.length,
                 eta=a.eta, zeta=a.zeta, hinge_damping=hinge_damping)
        for i in range(k)
    ]


def _fine_count(s, delta, cells=4000, lo=0.45, top=450.0):
    """The band's roots counted on a contour about 40 times finer than the search's (its
    pieces 0.11 rad/s long, so that no cluster turns the phase by a turn between samples):
    the reference count, independent of the search's sampling and seeding."""
    n, reliable = count_roots(s.determinant, lo, top, cells, delta)
    assert reliable
    return n


@pytest.mark.parametrize("k, factor", [(4, 1.0), (3, 0.3)])
def test_pendulums_tuned_alike_every_root_found(k, factor, validation):
    """k pendulums 0.05 m apart put 2k modes side by side, within one 4 rad/s cell of the
    search: all of the band's roots are found, as many as a contour 40 times finer
    counts (before the lines were sampled by the cluster rule, roots.line_pieces, the
    search counted and found 14 of 16 at the design speed with four, 11 of 15 at 0.3 of
    it with three, silently)."""
    cfg, ab = _alike(k, 0.05)
    s = BladeSystem(cfg.blade, ab, factor * cfg.rotor_speed, 450.0)
    res = modal_analysis(s, 450.0)
    validation(
        f"{k} spherical pendulums 0.05 m apart at {factor:g} x the design speed: roots "
        "found",
        "argument principle on a contour 40 times finer",
        0,
        abs(len(res.roots) - _fine_count(s, 0.5)),
        "absolute (roots)",
    )
    assert sum(m.pendulum_mode for m in res.modes) == 2 * k


def test_pendulums_at_rest_static_roots_divided_out():
    """At rest each free pendulum angle puts a double zero at omega = 0 (one with a
    hinge damper), 0.45 rad/s left of the band: three spherical pendulums put twelve
    there, which turned the phase by more than a turn along the first cell's edge (the
    first search counted 11 and found 9; a finer grid then agreed).  With the static
    roots divided out (modes.band_function) the first search is complete, with the nine
    blade modes a fine contour counts; a damped simple pendulum beside them (a zero of
    order one and the overdamped root 2 i c / (2 M l^2)) likewise (without the division
    the search raises a SolverError there)."""
    cfg, ab = _alike(3, 0.8)
    s = BladeSystem(cfg.blade, ab, 0.0, 450.0)
    static = [z for a in s.absorbers for z in a.uncoupled_roots()]
    assert len(static) == 12 and not any(static)
    res = search_band(band_function(s, 0.45), 0.45, 450.0, n_grid=112, delta=0.9,
                      cluster=root_cluster(s))
    assert res.complete and res.counted == _fine_count(s, 0.9)
    damped = ab[:2] + [Absorber("d", "simple", 4.4, 2.0, 0.1, hinge_damping=0.2)]
    s = BladeSystem(cfg.blade, damped, 0.0, 450.0)
    assert len(modal_analysis(s, 450.0).roots) == _fine_count(s, s.damping_height(450.0))


@pytest.mark.slow
def test_overdamped_pendulum_pair_found(validation):
    """The paper's pendulum damped to zeta = 0.25 at its design frequency (3.3 Omega) is
    damped past half critical at 0.3 of the design speed: its two roots lie about 31
    rad/s off the real axis.  The search finds all eleven roots a fine contour counts
    (it raised a SolverError, counting eleven and finding ten), and the two damped ones
    lie within 5 % of the uncoupled closed form i g +- sqrt(omega_p^2 - g^2), g = c / (2 M
    l^2) (the blade couples them: 1.2 % and 4.2 % measured)."""
    cfg = paper_config("paper_table2_spherical")
    a = cfg.absorbers[0]
    c = 2 * 0.25 * a.mass * a.length**2 * 3.3 * cfg.rotor_speed
    ab = [Absorber(a.name, a.kind, a.station, a.mass, a.length, eta=a.eta, zeta=a.zeta,
                   hinge_damping=c)]
    s = BladeSystem(cfg.blade, ab, 0.3 * cfg.rotor_speed, 450.0)
    roots = modal_analysis(s, 450.0).roots
    assert len(roots) == _fine_count(s, s.damping_height(450.0))
    worst = max(
        np.min(np.abs(roots - z)) / abs(z)
        for z in s.absorbers[0].uncoupled_roots()
        if z.real > 0
    )
    validation(
        "pendulum damped past half critical (0.3 x design speed): its two roots",
        "uncoupled closed form i g +- sqrt(omega_p^2 - g^2) (the blade couples them)",
        0.05,
        worst,
    )


@pytest.mark.slow
def test_a_pendulum_damped_far_off_the_axis_is_found_in_one_search():
    """Table 2's pendulum with a hinge damper of 20 N m s/rad: its pair of roots lies about
    100 rad/s off the real axis (c / (2 M l^2) = 91 rad/s uncoupled), the contour is 137
    rad/s tall, 34 cells of the search.  Every root a fine contour counts is found, with
    fewer determinant evaluations than the vertical edges alone take with every inner edge
    sampled at half a cell's width: 15,707 samples, after which that search misses a root
    and is made again on grids twice and four times as fine (about 330,000 evaluations)."""
    cfg = paper_config("paper_table2_spherical")
    a = cfg.absorbers[0]
    ab = [Absorber(a.name, a.kind, a.station, a.mass, a.length, eta=a.eta, zeta=a.zeta,
                   hinge_damping=20.0)]
    s = BladeSystem(cfg.blade, ab, cfg.rotor_speed, 450.0)
    evaluations = [0]
    determinant = s.determinant

    def counted(z):
        evaluations[0] += np.size(z)
        return determinant(z)

    s.determinant = counted
    roots = modal_analysis(s, 450.0).roots
    used = evaluations[0]
    s.determinant = determinant
    assert len(roots) == _fine_count(s, s.damping_height(450.0))
    assert max(roots.imag) > 90.0  # the damped pendulum's pair is among them
    assert used < 15_707, used


def test_a_repeated_root_is_found_as_often_as_it_is_a_root(validation):
    """A uniform blade of equal flap and chord stiffness at rest, without twist or offsets:
    its first flap and first lag modes coincide (a double root: one point to every
    starting point).  Both are reported, each with its own pure shape, at the
    Euler-Bernoulli closed form 1.875^2 sqrt(EI/m)/L^2 (the uniform field is exact to
    1e-9 measured: tolerance 1e-8)."""
    from rotor_pendulum_ros.core.roots import multiplicity

    assert multiplicity(lambda z: (z - 1.0) ** 2 * (z + 3.0), 1.0, 0.5) == 2
    b = uniform_blade(L=2.0, m=3.0, ei1=3e5, ei2=3e5, gj=2e4, mk1=0.0, mk2=0.25)
    res = modal_analysis(BladeSystem(b, [], 0.0, 600.0), 600.0)
    bending = [m for m in res.modes if m.label in "FC"]
    assert sorted(m.label for m in bending[:2]) == ["C", "F"]
    assert all(max(m.energy_shares.values()) > 1 - 1e-9 for m in bending[:2])
    closed = BL[0] ** 2 * math.sqrt(3e5 / 3.0) / 2.0**2
    validation(
        "equal flap and chord stiffness at rest: the double root, twice",
        "Euler-Bernoulli closed form (1.875^2 sqrt(EI/m)/L^2)",
        1e-8,
        max(abs(m.frequency - closed) / closed for m in bending[:2]),
    )


@pytest.mark.parametrize("delta", [0.0, 3.0, 40.0])
def test_the_budget_counts_every_sample_of_a_first_pass(delta):
    """The work budget's samples of a pass (``modes.pass_samples``) are the evaluations
    ``search_band`` makes, counted by a wrapper on a function without roots (nothing to
    refine): the three lines, and the vertical edges of a contour made tall by damping
    (the inner ones in INNER_VERTICAL_PIECES, the two ends in full).  A budget that counted
    the lines alone let a damped search take 10-30 times its count."""
    from rotor_pendulum_ros.core.modes import GRID_PER_RAD_S, pass_samples
    from rotor_pendulum_ros.core.roots import INNER_VERTICAL_PIECES

    calls = []

    def fun(z):
        z = np.asarray(z)
        calls.append(z.size)
        return np.exp(0.01 * z) + 0.0 * z  # no zeros anywhere

    lo, top = 1.0, 400.0
    n = int(math.ceil(GRID_PER_RAD_S * (top - lo)))
    width = (top - lo) / (n - 1)
    d = max(0.5 * width, delta)
    res = search_band(fun, lo, top, n_grid=n, delta=d, inner=INNER_VERTICAL_PIECES)
    assert res.counted == 0 and res.roots.size == 0
    assert sum(calls) == pass_samples(lo, top, n, delta)


def test_a_pass_beyond_the_budget_is_not_made():
    """counted_roots refuses a pass whose samples exceed ``max_samples`` in one line
    naming the budget, before evaluating anything (a tall contour's inner edges in full
    grow with the square of the grid)."""
    from rotor_pendulum_ros.core.errors import SolverError
    from rotor_pendulum_ros.core.modes import counted_roots

    calls = []

    def fun(z):
        calls.append(np.size(z))
        return np.asarray(z) - 100.0

    with pytest.raises(SolverError, match="beyond the work budget"):
        counted_roots(fun, 1.0, 400.0, min_delta=100.0, max_samples=1000)
    assert calls == []
    assert counted_roots(fun, 1.0, 400.0, min_delta=100.0).roots.size == 1


def test_a_continued_run_up_is_the_counted_search_with_two_marches(validation, monkeypatch):
    """The sample bag's run-up (0 to 37.7 rad/s in 0.5 rad/s steps) through the
    estimator's continued analyses -- roots predicted through up to five speeds, the
    secant's first evaluation made by the march whose states give the shapes -- against a
    counted search at every speed (a fresh model each): the same number of modes, every
    frequency within 1e-9 (the secant's 1e-8 tolerance, converged quadratically), the same
    labels and pendulum flags, and every shape the same (MAC above 1 - 1e-9).  Clear of
    the veerings (above 25 rad/s; below, the pendulum modes cross the flap and chord ones
    and a few roots take more secant steps), a continued analysis makes two marches: the
    first batch (predictions, secant partners, the band's ends) and the recorded one
    (not a second secant step for some roots, nor a march of the shapes' own).  Where
    the continuation cannot vouch for a stretch (a veering: two guesses converged to one
    root, or far from their guess) and its secant found as many distinct
    roots there as the argument principle counts, those are the stretch's roots without
    a counted search of it, and so are the roots the deflated secant adds from the
    pendulums' uncoupled roots and the guesses (the pendulum roots entering the band at
    0.5 rad/s and crossing the first flap mode near 2-3 rad/s; they enter the history
    from rest at 0, ``ModalResult.entering``): the counted search runs once, at rest."""
    from rotor_pendulum_ros.core import modes as modes_module
    from rotor_pendulum_ros.core.estimator import Estimator
    from rotor_pendulum_ros.core.modes import mac, shape_signature
    from rotor_pendulum_ros.core.model import BladeSystem as System

    searched = []
    counted = modes_module.counted_roots

    def counting_searches(*a, **k):
        searched.append(current[0])
        return counted(*a, **k)

    monkeypatch.setattr(modes_module, "counted_roots", counting_searches)
    current = [0.0]

    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    marches = []
    real = System.march

    def counting(self, *a, **k):
        marches.append(1)
        return real(self, *a, **k)

    worst, worst_mac, counts = 0.0, 0.0, []
    grid = np.linspace(0.0, cfg.blade.span, 41)
    for W in np.arange(0.0, 37.8, 0.5):
        marches.clear()
        System.march = counting
        current[0] = float(W)
        try:
            cont = est.natural_frequencies(float(W), force=True)[0]
        finally:
            System.march = real
        counts.append(len(marches))
        n_searched = len(searched)
        system = System(cfg.blade, cfg.absorbers, float(W), cfg.max_frequency)
        full = modal_analysis(system, cfg.max_frequency)
        del searched[n_searched:]  # (the reference's own search)
        assert [(m.label, m.pendulum_mode) for m in cont.modes] == [
            (m.label, m.pendulum_mode) for m in full.modes], W
        worst = max(worst, float(np.max(np.abs(cont.frequencies / full.frequencies - 1))))
        for a, b in zip(cont.modes, full.modes):
            worst_mac = max(worst_mac, 1.0 - mac(shape_signature(system, a, grid),
                                                 shape_signature(system, b, grid)))
    assert worst_mac < 1e-9
    speeds = np.arange(0.0, 37.8, 0.5)
    assert all(c == 2 for W, c in zip(speeds, counts) if W >= 25.0), counts
    assert searched == [0.0], searched
    validation(
        "sample run-up 0 to 37.7 rad/s, 0.5 rad/s steps: continued natural frequencies",
        "the counted search at every speed", 1e-9, worst,
    )


def test_deflation_finds_the_root_beside_a_known_one():
    """(z - 1)(z - 1.001)(z - 3): the secant started at 0.9999 converges to the known
    root 1 (checked); divided by (z - 1) it converges to 1.001 instead, to the secant's
    1e-8 (relative; the closed form's root).  No more roots are returned than wanted, and
    with every root of the window known none."""
    from rotor_pendulum_ros.core.modes import _deflated_roots
    from rotor_pendulum_ros.core.roots import secant

    def fun(z):
        z = np.asarray(z, dtype=complex)
        return (z - 1.0) * (z - 1.001) * (z - 3.0)

    x, ok = secant(fun, np.array([0.9999 + 0j]), np.array([0.99991 + 0j]), 1e-12)
    assert ok[0] and abs(x[0] - 1.0) < 1e-9
    found = _deflated_roots(fun, [1.0], ([0.9999],), 0.5, 2.0, 0.1, 2)
    assert len(found) == 1 and abs(found[0] - 1.001) < 1e-8
    two = _deflated_roots(fun, [1.0], ([0.9999, 2.9],), 0.5, 4.0, 0.1, 1)
    assert len(two) == 1 and min(abs(two[0] - 1.001), abs(two[0] - 3.0)) < 1e-8
    assert _deflated_roots(fun, [1.0, 1.001], ([0.9999],), 0.5, 2.0, 0.1, 1) == []


def test_the_pendulum_roots_at_rest_enter_the_history_at_zero():
    """At rest a free pendulum angle's uncoupled root is 0 (omega_p = 0: eq. 8 with Omega =
    0), left of the band: the result carries one per angle (two for the spherical
    pendulum) ahead of the band's roots; turning at 3 rad/s the roots are in the band
    (omega_p1 = 3.3 Omega on the paper's design, above its 0.45 rad/s start) and none is
    carried."""
    cfg = paper_config("paper_table2_spherical")
    rest = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, 0.0, 450.0), 450.0)
    assert rest.entering.size == 2 and not np.any(rest.entering)
    np.testing.assert_array_equal(rest.tracked_roots[2:], rest.roots)
    turning = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, 3.0, 450.0), 450.0)
    assert turning.entering.size == 0


def test_predictions_extrapolate_smooth_roots_and_not_crowded_ones():
    """omega(Omega) = sqrt(a + b Omega^2) sampled at 0.6 rad/s steps: five speeds predict
    the next to 5e-8, a hundred times better than three (8.6e-6: the error of a Lagrange
    extrapolation falls like the step to the power of the points); an entry with one root
    more (it left the band) still serves; a root that jumps about between entries
    (crowded, veering) gets the quadratic's prediction."""
    from rotor_pendulum_ros.core.modes import predict_roots

    def roots(W):
        return np.sqrt(np.array([50.0, 900.0, 4000.0]) + np.array([1.2, 3.0, 7.4]) * W * W)

    Ws = 20.0 + 0.6 * np.arange(6)
    hist = [(W, roots(W)) for W in Ws[:5]]
    five = predict_roots(hist, Ws[5])
    three = predict_roots(hist[-3:], Ws[5])
    exact = roots(Ws[5])
    assert 100 * np.max(np.abs(five / exact - 1)) < np.max(np.abs(three / exact - 1))
    more = [(W, np.append(r, 100.0 + W)) for W, r in hist[:2]] + hist[2:]
    np.testing.assert_allclose(predict_roots(more, Ws[5]), five, rtol=1e-12)
    jumpy = [(W, r * np.array([1.0, 1.0 + 0.01 * (-1) ** i, 1.0])) for i, (W, r) in
             enumerate(hist)]
    got = predict_roots(jumpy, Ws[5])
    quad = predict_roots(jumpy[-3:], Ws[5])
    assert got[1] == quad[1] and got[0] != quad[0]


def test_a_root_that_left_at_the_top_keeps_its_neighbours_history():
    """Ten pendulums' roots crowd (0.3 rad/s apart) and rise with Omega (2 rad/s a step):
    after the highest left the band at its top, the nearest-root partnering finds no
    partner (each moved further than half its gap): alone it leaves the newest roots as
    the prediction (3 % off; 50-70 marches of secant steps on the benchmark's blade).  A
    root can leave the band only at its ends: with the band, the older entries keep their
    roots without the one that left at the top, and the quadratic predicts these linear
    roots exactly (to round-off, 1e-12); a root as close to the bottom end as to the top
    leaves it ambiguous (the nearest-root partnering decides)."""
    from rotor_pendulum_ros.core.modes import predict_roots

    c = 3.3 + 0.0125 * np.arange(8)  # 0.3 rad/s apart at 24 rad/s, 2 rad/s a step

    def roots(W, top):
        r = c * W
        return r[r < top]

    Ws = 23.4 + 0.6 * np.arange(4)
    top = c[-1] * Ws[2] - 0.15  # the highest leaves the band between the second and third
    hist = [(W, roots(W, top)) for W in Ws[:3]]
    assert [len(r) for _, r in hist] == [8, 8, 7]
    exact = c[:7] * Ws[3]
    np.testing.assert_allclose(predict_roots(hist, Ws[3], band=(0.45, top)), exact,
                               rtol=1e-12)
    newest = predict_roots(hist, Ws[3])
    np.testing.assert_array_equal(newest, hist[-1][1])  # no band: the newest roots
    near_bottom = [(W, np.concatenate([[1.0], r])) for W, r in hist[:2]] + hist[2:]
    np.testing.assert_array_equal(
        predict_roots(near_bottom, Ws[3], band=(0.45, top)), hist[-1][1]
    )
