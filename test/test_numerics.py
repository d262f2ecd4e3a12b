"""The clamped-free problem at every rotor speed and band, against an independent
finite-element model (``fe_model``: Hermite elements from the energy functional, absorbers
from their kinematics, a quadratic eigenproblem -- nothing of the transfer code).

Tolerances: frequencies within 3e-5 of the FE (ten times the worst observed, 3e-6 on the
soft blade at 200 rad/s: the FE's own discretisation, 160 against 320 elements differ by
up to 7e-6 there), none missing or spurious (equal counts); root loads within 1e-4 of the
FE's largest (ten times the 9.8e-6 observed); convergence of our own discretisation 1e-7
at 200 rad/s.
"""

import dataclasses
import json

import numpy as np
import pytest

from rotor_pendulum_ros.core import Blade, BladeSystem
from rotor_pendulum_ros.core.loads import LoadCase, PointLoad
from rotor_pendulum_ros.core.modes import modal_analysis, natural_frequencies
from rotor_pendulum_ros.core.response import forced_response

from helpers import NAMES, paper_config
from fe_model import FEModel
from helpers import run


def scaled(cfg, factor):
    """The config with every stiffness times ``factor`` (a stiff and a soft blade)."""
    b = cfg.blade
    nb = Blade(
        span=b.span,
        hub_offset=b.hub_offset,
        stations=b.stations,
        mass=b.mass,
        ei_flap=b.ei_flap * factor,
        ei_chord=b.ei_chord * factor,
        gj=b.gj * factor,
        mk1_sq=b.mk1_sq,
        mk2_sq=b.mk2_sq,
        cg_offset=b.cg_offset,
        pretwist=b.pretwist,
        collective=b.collective,
    )
    return dataclasses.replace(cfg, blade=nb)


def blades():
    base = paper_config("paper_table2_spherical")  # with its pendulum and hinge offsets
    return {"paper": base, "stiff": scaled(base, 10.0), "soft": scaled(base, 0.1)}


BLADES = blades()


@pytest.mark.slow
@pytest.mark.parametrize("blade", sorted(BLADES))
@pytest.mark.parametrize("W", [0.0, 37.7, 90.0, 150.0, 200.0])
def test_natural_frequencies_against_fe(blade, W, validation):
    """Every natural frequency below 450 rad/s, as many as the FE finds, within 3e-5 (the
    module docstring)."""
    cfg = BLADES[blade]
    res = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, W, 450.0), 450.0)
    fe = FEModel(cfg.blade, cfg.absorbers, W, n=200).frequencies(450.0)
    ours = res.frequencies
    assert len(ours) == len(fe), f"{blade} at {W}: {np.round(ours, 3)} vs FE {np.round(fe, 3)}"
    validation(
        f"{blade} blade + spherical pendulum at Omega = {W:g} rad/s: all frequencies < 450",
        "independent FE model (200 Hermite elements)",
        3e-5,
        np.max(np.abs(ours / fe - 1)),
    )
    assert np.all(np.diff(ours) > 0)  # no mode twice


@pytest.mark.slow
@pytest.mark.parametrize("blade", ["paper", "soft"])
def test_a_2000_rad_s_band_against_fe(blade, validation):
    cfg = BLADES[blade]
    res = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, 37.7, 2000.0), 2000.0)
    fe = FEModel(cfg.blade, cfg.absorbers, 37.7, n=200).frequencies(2000.0)
    assert len(res.modes) == len(fe) > 20
    validation(
        f"{blade} blade + pendulum at 360 rpm: all {len(fe)} frequencies < 2000 rad/s",
        "independent FE model (200 Hermite elements)",
        3e-5,
        np.max(np.abs(res.frequencies / fe - 1)),
    )


def test_no_mode_appears_at_a_vanishing_rotor_speed():
    """Omega = 1e-300 is Omega = 0 (no mode more than at rest)."""
    cfg = BLADES["paper"]
    a = natural_frequencies(BladeSystem(cfg.blade, cfg.absorbers, 0.0, 450.0)).real
    b = natural_frequencies(BladeSystem(cfg.blade, cfg.absorbers, 1e-300, 450.0)).real
    assert len(a) == len(b)
    np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize(
    "name", ["paper_table2_blade", "paper_table2_spherical", "paper_table2_simple"]
)
def test_root_loads_at_100_rad_s_against_fe(name, validation):
    """The 4/rev tip load at 100 rad/s (2.7 times the design speed): the five root loads
    within 1e-4 of the FE forced response's largest (the module docstring)."""
    cfg = paper_config(name)
    W = 100.0
    w = 4 * W
    ours = forced_response(
        BladeSystem(cfg.blade, cfg.absorbers, W, 1.05 * w, extra_stations=cfg.loads.stations()),
        cfg.loads,
        [w],
    )
    ours = np.array([ours.root_loads[k][0] for k in NAMES])
    ld = cfg.loads.point[0]
    fe = FEModel(cfg.blade, cfg.absorbers, W, n=200, stations=cfg.loads.stations()).root_loads(
        w, ld.station, q=ld.q, l_y=ld.l_y, l_z=ld.l_z
    )
    fe = np.array([fe[k] for k in NAMES])
    validation(
        f"{name}: five root loads at Omega = 100 rad/s, 4/rev",
        "independent FE model",
        1e-4,
        np.max(np.abs(ours - fe)) / np.max(np.abs(fe)),
        "relative to the largest",
    )


def test_fe_root_load_convention_from_statics():
    """The FE's reactions are read in the paper's convention: a static tip force F_z gives
    v_z = F and m_y = F R (a positive moment is EI times a positive curvature), F_y gives
    v_y = F and m_z = F R, a tip torque q gives m_x = q -- as our transfer solution does."""
    L, F = 5.0, 1000.0
    b = Blade(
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
        pretwist=[0.0, 0.0],
    )
    fe = FEModel(b, [], 0.0, n=20)
    s = BladeSystem(b, [], 0.0, 100.0, extra_stations=[L])
    for load in ({"l_z": F}, {"l_y": F}, {"q": F}):
        f = fe.root_loads(1e-4, L, **load)
        t = forced_response(s, LoadCase([PointLoad(L, **load)]), [1e-4])
        for k in NAMES:
            assert f[k].real == pytest.approx(t.root_loads[k][0].real, rel=1e-6, abs=1e-6 * F)
    assert fe.root_loads(1e-4, L, l_z=F)["m_y"].real == pytest.approx(F * L, rel=1e-6)


@pytest.mark.parametrize(
    "name", ["paper_table1_blade", "paper_table1_spherical", "paper_table2_spherical"]
)
def test_doubling_the_segments_at_200_rad_s(name, validation):
    """Our own discretisation: twice the segments move no frequency below 450 rad/s by
    more than 1e-7 at 200 rad/s (5.3 times the design speed)."""
    cfg = paper_config(name)
    f1 = natural_frequencies(BladeSystem(cfg.blade, cfg.absorbers, 200.0, 450.0)).real
    f2 = natural_frequencies(
        BladeSystem(cfg.blade, cfg.absorbers, 200.0, 450.0, refinement=2.0)
    ).real
    assert len(f1) == len(f2)
    validation(
        f"{name}: frequencies at Omega = 200 rad/s, segments doubled",
        "own refinement (discretisation error)",
        1e-7,
        np.max(np.abs(f2 - f1) / f1),
    )


@pytest.mark.process
def test_the_command_line_at_500_rad_s():
    """13 times the design speed: exit 0, no warning, the FE's modes."""
    p = run(
        "modes",
        "paper_table1_blade",
        "--rotor-speed",
        "500",
        "--max-frequency",
        "800",
        "--json",
        check_rc=0,
    )
    assert "warning" not in p.stderr.lower() and "Traceback" not in p.stderr
    out = json.loads(p.stdout)
    ours = np.array([m["frequency_rad_s"] for m in out["modes"]])
    cfg = paper_config("paper_table1_blade")
    fe = FEModel(cfg.blade, [], 500.0, n=200).frequencies(800.0)
    assert len(ours) == len(fe)
    np.testing.assert_allclose(ours, fe, rtol=1e-4)


def test_estimates_at_six_times_the_design_speed(validation):
    """The node's estimator up to 6 x the design speed (max_rotor_speed raised): root loads
    equal the forced response of the same model and, within 1e-3, the FE's."""
    from rotor_pendulum_ros.core.estimator import Estimator, Settings

    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg, Settings(cfg.blade.span, max_rotor_speed=6.5 * cfg.rotor_speed))
    ld = cfg.loads.point[0]
    worst = 0.0
    for W in (2.0 * cfg.rotor_speed, 4.0 * cfg.rotor_speed, 6.0 * cfg.rotor_speed):
        e = est.estimate(W, (ld.q, ld.l_y, ld.l_z))
        ours = np.array([e.root_loads[k] for k in NAMES])
        fe = FEModel(cfg.blade, cfg.absorbers, W, n=200, stations=[cfg.blade.span]).root_loads(
            4 * W, ld.station, q=ld.q, l_y=ld.l_y, l_z=ld.l_z
        )
        fe = np.array([fe[k] for k in NAMES])
        worst = max(worst, np.max(np.abs(ours - fe)) / np.max(np.abs(fe)))
    validation(
        "node estimator at 2, 4, 6 x the design speed: five root loads",
        "independent FE model",
        1e-3,
        worst,
        "relative to the largest",
    )


@pytest.mark.slow
def test_node_natural_frequencies_from_the_speed_family(validation):
    """The estimator's natural frequencies come from a speed family (``core.family``: one
    segmentation per rung, propagators interpolated in Omega^2): at rest, at the design
    speed, at rung edges and at 4 x the design speed, every frequency below 450 rad/s as
    many as and within 3e-5 of the FE (the module docstring), and within 1e-7 of the
    speed's own model (the two segmentations' discretisation errors, each below 1e-7 at
    200 rad/s by the doubling test)."""
    from rotor_pendulum_ros.core.estimator import Estimator, Settings

    cfg = paper_config("paper_table2_spherical")
    W0 = cfg.rotor_speed
    est = Estimator(cfg, Settings(cfg.blade.span, max_rotor_speed=6.5 * W0))
    worst_fe = worst_own = 0.0
    for W in (0.0, 12.0, W0, 1.1 * W0, 1.3 * W0, 1.6 * W0, 2.0 * W0, 2.2 * W0, 4.0 * W0):
        ours = est.natural_frequencies(W, force=True)[0].frequencies
        own = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, W, 450.0), 450.0).frequencies
        fe = FEModel(cfg.blade, cfg.absorbers, W, n=200).frequencies(450.0)
        assert len(ours) == len(fe) == len(own), (W, ours, own, fe)
        worst_fe = max(worst_fe, np.max(np.abs(ours / fe - 1)))
        worst_own = max(worst_own, np.max(np.abs(ours / own - 1)))
    # rungs 0 and 1 were asked four times each: their families were built at the second
    assert est._families[0].usable and est._families[1].usable
    assert 2 not in est._families  # asked once: its own model
    validation(
        "node natural frequencies (speed family) at 0 to 4 x the design speed",
        "independent FE model (200 Hermite elements)",
        3e-5,
        worst_fe,
    )
    assert worst_own <= 1e-7, worst_own


def test_a_prepared_rung_serves_its_first_analyses_from_its_family(monkeypatch):
    """``prepare_modes`` builds the rung's speed family before any analysis (the node's
    worker does it at start and at each re-tune, ``LiveSession``): the first analyses of a
    run-up from rest then take their models from it and none builds its own (without it
    the first does, and the second builds the family: 0.2 s); their frequencies are each
    speed's own model's to 1e-9 (the family's discretisation, as above; measured 3e-11),
    same count."""
    from rotor_pendulum_ros.core import estimator as estimator_module
    from rotor_pendulum_ros.worker import modal_job, prepare_job

    cfg = paper_config("paper_table2_spherical")
    est = estimator_module.Estimator(cfg)
    assert est.prepare_modes(0.0)
    own_models = []

    class Counted(BladeSystem):
        def __init__(self, *a, **k):
            own_models.append(a[2])
            super().__init__(*a, **k)

    monkeypatch.setattr(estimator_module, "BladeSystem", Counted)
    for W in (0.0, 0.6, 1.2):
        ours = est.natural_frequencies(W, force=True)[0].frequencies
        own = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, W, 450.0), 450.0).frequencies
        assert len(ours) == len(own)
        np.testing.assert_allclose(ours, own, rtol=1e-9)
    assert own_models == []
    # the worker's job builds its estimator's family; the requests after it use that one
    assert prepare_job(12345, cfg, est.settings, 0.0)
    own_models.clear()  # (the estimator's own checks build the top speed's model)
    modal_job(12345, cfg, est.settings, 0.6, 60.0)
    assert own_models == []
    fresh = estimator_module.Estimator(cfg)
    own_models.clear()
    fresh.natural_frequencies(0.0, force=True)
    assert own_models == [0.0]  # unprepared: its own model


def test_a_family_that_fails_its_check_is_not_used(monkeypatch):
    """A speed family whose Omega^2 interpolant misses its tolerance (made impossible
    here) is not used: the estimator builds each speed's own model, whose frequencies it
    then reports exactly (the same computation)."""
    from rotor_pendulum_ros.core import family
    from rotor_pendulum_ros.core.estimator import Estimator

    monkeypatch.setattr(family, "SPEED_TOL", 0.0)
    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    for W in (28.0, 29.0):
        est.natural_frequencies(W, force=True)  # the family is tried at the second analysis
    ours = est.natural_frequencies(30.0, force=True)[0].frequencies
    assert est._families == {0: None}
    own = modal_analysis(BladeSystem(cfg.blade, cfg.absorbers, 30.0, 450.0), 450.0).frequencies
    np.testing.assert_allclose(ours, own, rtol=1e-12)


def test_a_family_too_large_for_its_memory_budget_is_not_built(monkeypatch):
    """Beyond FAMILY_BYTES (a blade tabulated at hundreds of stations) no family is
    sampled: the estimator goes on with each speed's own model."""
    from rotor_pendulum_ros.core import family
    from rotor_pendulum_ros.core.estimator import Estimator

    monkeypatch.setattr(family, "FAMILY_BYTES", 1024)
    cfg = paper_config("paper_table2_spherical")
    est = Estimator(cfg)
    for W in (28.0, 29.0, 30.0):
        assert len(est.natural_frequencies(W, force=True)[0].frequencies) > 5
    assert est._families == {0: None}


def _group_cases():
    cfg = paper_config("paper_table2_spherical")
    damped = dataclasses.replace(
        cfg, blade=dataclasses.replace(cfg.blade, loss_factor=np.full(2, 0.03))
    )
    return {"paper": (cfg, 37.7), "paper_4x": (cfg, 150.0), "damped": (damped, 37.7)}


@pytest.mark.parametrize("name", sorted(_group_cases()))
def test_group_propagators_equal_the_products_of_the_segments(name):
    """The march's group propagators (``BladeSystem._group_steps``: the product of the
    segments between two stops, interpolated in omega^2) against the products of each
    segment's Pade exponential (``FieldSegments.direct``, no interpolant), on the real
    axis and 0.15 of the band's half width off it (the domain they serve): within 2e-11 of
    each row's largest entry, the bound itself (the interpolants are accepted at GROUP_TOL
    = 1e-12 on the axis; off it the Chebyshev error may grow up to (1.16)^19 = 17 times,
    the bound in ``field``; measured 3.4e-12 to 1.1e-11 on different CPUs)."""
    cfg, W = _group_cases()[name]
    s = BladeSystem(cfg.blade, cfg.absorbers, W, 450.0)
    lo, hi = s.segments.s_range
    half = 0.5 * (hi - lo)
    off = 0.15j * half * np.array([1, -1, 1, -1, 1])
    sv = np.concatenate([np.linspace(lo, hi, 7), np.linspace(lo, hi, 5) + off])
    steps = s._group_steps(sv)
    assert steps is not None and len(steps) < s.segments.count
    _, groups, idx = s._groups()
    direct = s._products(s.segments.direct(sv), idx)
    worst = 0.0
    for g, (b, G) in enumerate(steps):
        ref = direct[:, g]
        scale = np.abs(ref).max(axis=2, keepdims=True)
        worst = max(worst, float(np.max(np.abs(G - ref) / scale)))
    assert worst < 17 * BladeSystem.GROUP_TOL + 1e-12, worst


def test_the_march_by_groups_equals_the_march_by_segments(monkeypatch):
    """The frequency function and the forced response of the paper blade with its
    pendulum, marched by groups and (their interpolant refused: GROUP_TOL < 0) segment by
    segment: the same to 1e-11 (the interpolants' 1e-12 through a few products)."""
    from rotor_pendulum_ros.core import model

    cfg = paper_config("paper_table2_spherical")
    om = np.array([30.0, 97.3 + 1e-3j, 250.0, 440.0 - 0.5j])
    case = LoadCase([PointLoad(cfg.blade.span, q=10.0, l_y=200.0, l_z=2224.0)])
    grouped = BladeSystem(cfg.blade, cfg.absorbers, 37.7, 450.0, extra_stations=[cfg.blade.span])
    d1, u1 = grouped.determinant(om), grouped.solve(om, [case])
    assert any(v is not None for v in grouped._group_cache.values())
    monkeypatch.setattr(model.BladeSystem, "GROUP_TOL", -1.0)
    plain = BladeSystem(cfg.blade, cfg.absorbers, 37.7, 450.0, extra_stations=[cfg.blade.span])
    d2, u2 = plain.determinant(om), plain.solve(om, [case])
    assert all(v is None for v in plain._group_cache.values())
    np.testing.assert_allclose(d1, d2, rtol=1e-11, atol=1e-11 * np.abs(d2).max())
    np.testing.assert_allclose(u1, u2, rtol=1e-10, atol=1e-11 * np.abs(u2).max())


def test_the_states_along_the_span_of_a_recorded_march_by_groups(monkeypatch):
    """A recorded march by groups keeps the stacks at its stops only and fills the edges
    inside a group from the state at its tip side, segment by segment: the mode shapes
    (the null vectors of the paper blade's roots, its pendulum's among them) and a tip
    load's states at every edge equal those of the march that records every edge
    (segment by segment, the group interpolant refused), within 1e-10 of each point's
    largest state entry (the interpolants' 1e-12 through the growth between two
    factorisations, at most 1e3; measured 1e-12 and 2.4e-12)."""
    from rotor_pendulum_ros.core import model

    cfg = paper_config("paper_table2_spherical")
    case = LoadCase([PointLoad(cfg.blade.span, q=10.0, l_y=200.0, l_z=2224.0)])

    def along(grouped):
        if not grouped:
            monkeypatch.setattr(model.BladeSystem, "GROUP_TOL", -1.0)
        s = BladeSystem(cfg.blade, cfg.absorbers, 37.7, 450.0)
        roots = natural_frequencies(s, 450.0)
        m = s.march(roots, record=True)
        kinds = {r[0] for r in m.records}
        assert ("inner" in kinds) == grouped
        w = np.linalg.svd(m.M)[2][:, -1, :].conj()
        forced = forced_response(s, case, np.array([30.0, 97.3, 250.0]), along_span=True)
        return roots, m, w, s, forced

    roots, mg, wg, sg, fg = along(True)
    roots_p, mp, wp, sp, fp = along(False)
    np.testing.assert_allclose(roots, roots_p, rtol=1e-10)
    for a, b in ((sg.states(mg, wp), sp.states(mp, wp)), (fg.states, fp.states)):
        scale = np.abs(b).max(axis=(1, 2), keepdims=True)
        assert np.max(np.abs(a - b) / scale) < 1e-10
