"""Accuracy of the Magnus field integration."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rotor_pendulum_ros.core import BladeSystem, system_for
from rotor_pendulum_ros.core.field import section_matrices
from rotor_pendulum_ros.core.modes import natural_frequencies

from conftest import paper_config


@pytest.mark.parametrize("name", ["paper_table1_spherical", "paper_table2_spherical",
                                  "paper_table1_blade"])
def test_doubling_segments_changes_no_frequency_by_1e6(name):
    cfg = paper_config(name)
    base = natural_frequencies(system_for(cfg, max_frequency=450.0))
    fine = natural_frequencies(BladeSystem(cfg.blade, cfg.absorbers, cfg.rotor_speed, 450.0,
                                           refinement=2.0))
    assert base.size == fine.size
    np.testing.assert_allclose(base.real, fine.real, rtol=1e-6)


def test_transfer_matrix_matches_dop853():
    """T(R) of the twisted blade at 300 rad/s against an independent integration of
    T' = A T with scipy's DOP853 at rtol 1e-12 (different method, same A(x))."""
    cfg = paper_config("paper_table2_blade")
    sysm = system_for(cfg, max_frequency=450.0)
    w = 300.0
    seg = sysm.segments
    props = seg.propagators(np.array([w]))[0]
    T = np.eye(10)
    for P in props:
        T = P.real @ T
    blade = cfg.blade

    def rhs(x, y):
        A0, A2 = section_matrices(blade, np.array([x]), blade.interval_index(np.array([x])),
                                  sysm.rotor_speed, sysm.tension(np.array([x])))
        A = A0[0] + w * w * A2[0]
        return (A @ y.reshape(10, 10)).ravel()

    sol = solve_ivp(rhs, (0.0, blade.span), np.eye(10).ravel(), method="DOP853",
                    rtol=1e-12, atol=1e-14)
    ref = sol.y[:, -1].reshape(10, 10)
    # compare column by column relative to each column's size (columns mix units)
    err = np.linalg.norm(T - ref, axis=0) / np.linalg.norm(ref, axis=0)
    assert np.max(err) < 1e-7
