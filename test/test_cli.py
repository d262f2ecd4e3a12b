"""The command-line contract (`rotor-pendulum modes|fan`) and bad-input behaviour.

Run through a subprocess, as other tools use it.
"""

import json
import os

import pytest
import yaml

from rotor_pendulum_ros.config import paper

from helpers import CONFIG_DIR, run


@pytest.mark.process
def test_modes_json_contract():
    p = run("modes", os.path.join(CONFIG_DIR, "paper_table1_spherical.yaml"), "--json", check_rc=0)
    out = json.loads(p.stdout)
    assert set(out) >= {"rotor_speed_rad_s", "modes", "pendulum_frequencies_rad_s"}
    assert out["rotor_speed_rad_s"] == pytest.approx(paper.OMEGA_360RPM)
    freqs = [m["frequency_rad_s"] for m in out["modes"]]
    assert freqs == sorted(freqs)
    expected, labels, pm = paper.TABLE1["paper_table1_spherical"]
    assert freqs == pytest.approx(expected, rel=1e-2)
    assert "".join(m["label"] for m in out["modes"]) == labels
    assert [i for i, m in enumerate(out["modes"]) if m["pendulum_mode"]] == pm
    for m in out["modes"]:
        ang = m["pendulum_angles_deg"]["pendulum"]
        assert isinstance(ang["theta1"], float) and isinstance(ang["theta2"], float)
    pf = out["pendulum_frequencies_rad_s"]["pendulum"]
    assert pf["omega_p1"] == pytest.approx(124.08, abs=0.006)
    assert pf["omega_p2"] == pytest.approx(129.68, abs=0.006)


@pytest.mark.process
def test_modes_options_and_table():
    p = run(
        "modes",
        "paper_table1_blade",
        "--rotor-speed",
        "0",
        "--max-frequency",
        "100",
        "--json",
        check_rc=0,
    )
    out = json.loads(p.stdout)
    assert out["rotor_speed_rad_s"] == 0.0
    assert all(m["frequency_rad_s"] <= 100.0 for m in out["modes"])
    assert out["pendulum_frequencies_rad_s"] == {}
    p = run("modes", check_rc=0)  # embedded default: Table 2 spherical case
    assert "paper_table2_spherical" in p.stdout and "PM" in p.stdout
    assert "warning" not in p.stderr


@pytest.mark.process
def test_fan_json_and_plot(tmp_path):
    png = tmp_path / "fan.png"
    p = run(
        "fan",
        "paper_table1_blade",
        "--speeds",
        "0:40:5",
        "--max-frequency",
        "150",
        "--plot",
        str(png),
        "--json",
        check_rc=0,
    )
    out = json.loads(p.stdout)
    assert out["rotor_speeds_rad_s"] == pytest.approx([0, 10, 20, 30, 40])
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    flap1 = out["modes"][0]
    assert flap1["label"] == "F"
    f = flap1["frequencies_rad_s"]
    assert all(b > a for a, b in zip(f, f[1:]))  # centrifugal stiffening
    for m in out["modes"]:
        assert len(m["frequencies_rad_s"]) == 5


def write_cfg(tmp_path, mutate):
    params = yaml.safe_load(open(os.path.join(CONFIG_DIR, "paper_table1_spherical.yaml")))
    body = params["/**"]["ros__parameters"]
    mutate(body)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(params))
    return str(path)


BAD = {
    "missing": (lambda b: b["blade"].pop("gj"), "blade.gj"),
    "wrong_type": (lambda b: b["blade"].__setitem__("span", "long"), "blade.span"),
    "zero_stiffness": (lambda b: b["blade"].__setitem__("ei_flap", [0.0, 0.0]), "blade.ei_flap"),
    "negative_mass": (lambda b: b["blade"].__setitem__("mass", [-1.0, 10.0]), "blade.mass"),
    "outside": (
        lambda b: b["absorbers"]["pendulum"].__setitem__("station", 7.5),
        "absorbers.pendulum.station",
    ),
    "length": (
        lambda b: b["absorbers"]["pendulum"].__setitem__("length", 0.0),
        "absorbers.pendulum.length",
    ),
    "negative_speed": (lambda b: b.__setitem__("rotor_speed", -3.0), "rotor_speed"),
    "nan": (lambda b: b["blade"].__setitem__("gj", [float("nan"), 1.0]), "blade.gj"),
    "kind": (
        lambda b: b["absorbers"]["pendulum"].__setitem__("type", "bifilar"),
        "absorbers.pendulum.type",
    ),
    "unknown": (lambda b: b["blade"].__setitem__("ei_flp", [1.0, 1.0]), "blade.ei_flp"),
}


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_config_one_line_exit_2(tmp_path, case):
    mutate, key = BAD[case]
    p = run("modes", write_cfg(tmp_path, mutate), "--json")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert key in lines[0] and "Traceback" not in p.stderr
    assert p.stdout == ""


@pytest.mark.process
def test_bad_command_line_exit_2(tmp_path):
    for args in (
        ["modes", "paper_table1_blade", "--rotor-speed", "-1"],
        ["modes", "paper_table1_blade", "--max-frequency", "nan"],
        ["fan", "paper_table1_blade", "--speeds", "10:5:3"],
        ["fan", "paper_table1_blade", "--speeds", "a:b"],
        ["modes", str(tmp_path / "missing.yaml")],
    ):
        p = run(*args)
        assert p.returncode == 2, args
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_core_raises_typed_error_with_the_same_message():
    from rotor_pendulum_ros.core import Absorber, ConfigError

    with pytest.raises(ConfigError, match=r"absorbers\.p\.length: 0\.0 is invalid: must be > 0"):
        Absorber("p", "spherical", 1.0, 1.0, 0.0)


def test_shipped_configs_match_generator():
    """config/*.yaml are generated from config.paper (the single source of the data)."""
    import numpy as np
    from rotor_pendulum_ros.config import config_from_parameters, load_config, flat_parameters
    from rotor_pendulum_ros.core.blade import PROPERTY_NAMES

    for name, params in paper.cases().items():
        a = load_config(os.path.join(CONFIG_DIR, f"{name}.yaml"))
        b = config_from_parameters(flat_parameters(params))
        for prop in PROPERTY_NAMES + ("stations",):
            np.testing.assert_array_equal(getattr(a.blade, prop), getattr(b.blade, prop))
        assert (a.blade.span, a.blade.collective) == (b.blade.span, b.blade.collective)
        assert a.absorbers == b.absorbers and a.rotor_speed == b.rotor_speed
        assert a.loads == b.loads


@pytest.mark.process
def test_fan_and_modes_label_a_mode_alike():
    """One labelling rule: at every speed of a fan, each track's label and pendulum flag are
    those ``modes`` gives at that speed (the 112.2 rad/s mode at 37.7 rad/s is a
    pendulum-torsion mode in both, though it starts as a flap mode at low speed); at rest
    no mode is a pendulum mode (the pendulums' own modes are at 0 rad/s, outside the band)."""
    speeds = [0.0, 37.69911184307752 / 2, 37.69911184307752]
    fan = json.loads(
        run(
            "fan",
            "paper_table2_spherical",
            "--speeds",
            f"0:{speeds[-1]!r}:3",
            "--json",
            check_rc=0,
        ).stdout
    )
    assert fan["rotor_speeds_rad_s"] == pytest.approx(speeds, rel=1e-12)
    for j, W in enumerate(speeds):
        modes = json.loads(
            run(
                "modes", "paper_table2_spherical", "--rotor-speed", repr(W), "--json", check_rc=0
            ).stdout
        )["modes"]
        points = sorted(
            (t["frequencies_rad_s"][j], t["labels"][j], t["pendulum_modes"][j])
            for t in fan["modes"]
            if t["frequencies_rad_s"][j] is not None
        )
        assert len(points) == len(modes)
        for (f, lab, pm), m in zip(points, modes):
            assert f == pytest.approx(m["frequency_rad_s"], rel=1e-9)
            assert (lab, pm) == (m["label"], m["pendulum_mode"]), (W, f)
        if W == 0.0:
            assert not any(m["pendulum_mode"] for m in modes)
    at_design = {round(m["frequency_rad_s"], 1): (m["label"], m["pendulum_mode"]) for m in modes}
    assert at_design[112.2] == ("T", True)


@pytest.mark.process
def test_replay_modes_tolerance_once_computes_the_natural_frequencies_once(tmp_path):
    """``--modes-tolerance once`` (or inf): one natural_frequencies message for the whole
    sample run-up (inf was refused, and 1000 still gave 41 through the hold rule); a word
    that is neither a number nor 'once' is one line naming the option."""
    from rotor_pendulum_ros.io.bag import BagReader

    from helpers import SAMPLE

    out = tmp_path / "out"
    run("replay", SAMPLE, "--out", str(out), "--no-plots", "--modes-tolerance", "once",
        check_rc=0)
    with BagReader(str(out / "bag")) as r:
        n = sum(1 for m in r.messages() if m.topic.endswith("natural_frequencies"))
    assert n == 1
    p = run("replay", SAMPLE, "--out", str(tmp_path / "o2"), "--modes-tolerance", "never")
    assert p.returncode == 2 and "--modes-tolerance" in p.stderr and "once" in p.stderr
