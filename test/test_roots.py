"""Root search: close pairs, no poles reported (Fig. 4), complex roots with offsets."""

import numpy as np

from rotor_pendulum_ros.core import Absorber, BladeSystem, modal_analysis, system_for
from rotor_pendulum_ros.core.roots import find_roots

from conftest import paper_config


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
