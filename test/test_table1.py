"""The paper's Table 1: natural frequencies at 360 rpm, with and without absorbers.

Expected numbers are the paper's (rotor_pendulum_ros.config.paper.TABLE1).  Tolerances
(reading notes): the blade alone reproduces to about 0.03 %, so 0.05 %; the absorber
columns sit 0.5-0.9 % off with the absorber at the stated station (the paper's program
seems to have snapped it to a grid station), so 1 %.
"""

import numpy as np
import pytest

from rotor_pendulum_ros.config import paper

ABSORBER_COLUMNS = ["paper_table1_mass", "paper_table1_simple", "paper_table1_spherical"]


def test_blade_alone_within_005_percent(table1_modes, validation):
    res = table1_modes["paper_table1_blade"]
    expected, labels, _ = paper.TABLE1["paper_table1_blade"]
    assert len(res.modes) == len(expected) == 8
    validation(
        "Table 1, blade alone: 8 natural frequencies at 360 rpm",
        "paper Table 1",
        5e-4,
        np.max(np.abs(res.frequencies / np.array(expected) - 1)),
    )
    assert "".join(res.labels) == labels == "FCFTFCFT"
    assert not any(m.pendulum_mode for m in res.modes)


@pytest.mark.parametrize("name", ABSORBER_COLUMNS)
def test_absorber_columns_within_1_percent(table1_modes, name, validation):
    res = table1_modes[name]
    expected, labels, pm = paper.TABLE1[name]
    assert len(res.modes) == len(expected)
    validation(
        f"Table 1, {name.split('_')[-1]} absorber at 65 in: natural frequencies",
        "paper Table 1 (absorber placement: see notes)",
        1e-2,
        np.max(np.abs(res.frequencies / np.array(expected) - 1)),
    )
    assert "".join(res.labels) == labels
    assert [i for i, m in enumerate(res.modes) if m.pendulum_mode] == pm


def test_pendulum_frequencies_of_footnote(table1_modes, validation):
    p = table1_modes["paper_table1_spherical"].pendulum_frequencies["pendulum"]
    validation(
        "Table 1 footnote: uncoupled pendulum frequencies omega_p1, omega_p2",
        "paper Table 1 footnote b (2 decimals)",
        0.006,
        max(abs(p["omega_p1"] - 124.08), abs(p["omega_p2"] - 129.68)),
        "absolute rad/s",
    )
    # footnote b prints two decimals
    assert p["omega_p1"] == pytest.approx(124.08, abs=0.006)
    assert p["omega_p2"] == pytest.approx(129.68, abs=0.006)
    s = table1_modes["paper_table1_simple"].pendulum_frequencies["pendulum"]
    assert s["omega_p1"] is None and s["omega_p2"] == pytest.approx(129.68, abs=0.006)


def test_spherical_angle_ratios(table1_modes):
    """theta1/theta2 does not depend on the mode normalisation (notes): same sign as the
    paper for every mode, and within 10 % for all but the in-plane pendulum mode (whose
    small theta2 is a difference of large terms and 0.07 % off in frequency already
    moves it a lot)."""
    res = table1_modes["paper_table1_spherical"]
    for i, (m, (t1, t2)) in enumerate(zip(res.modes, paper.TABLE1_SPHERICAL_ANGLES)):
        a = m.pendulum_angles["pendulum"]
        ratio = (a["theta1"] / a["theta2"]).real
        assert np.sign(ratio) == np.sign(t1 / t2), i
        if i != 3:
            assert ratio == pytest.approx(t1 / t2, rel=0.10), i
    # the largest pendulum swings occur in the pendulum modes (paper's observation 2)
    th1 = [abs(m.pendulum_angles["pendulum"]["theta1"]) for m in res.modes]
    th2 = [abs(m.pendulum_angles["pendulum"]["theta2"]) for m in res.modes]
    assert int(np.argmax(th1)) == 3 and int(np.argmax(th2)) == 4


def test_absorbers_shift_neighbouring_modes(table1_modes):
    """Paper observation 4: the spherical pendulum lowers the blade modes below its
    uncoupled frequencies and raises those above."""
    blade = table1_modes["paper_table1_blade"].frequencies
    sph = [
        m.frequency for m in table1_modes["paper_table1_spherical"].modes if not m.pendulum_mode
    ]
    assert sph[2] < blade[2]  # mode 3 (F) below omega_p: lowered
    assert sph[3] > blade[3]  # mode 4 (T) above: raised
    assert sph[4] > blade[4]  # mode 5 (F) above: raised
