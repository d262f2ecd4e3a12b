"""`rotor-pendulum response` and `tune`: JSON contracts, tuning quality, bad input."""

import json
import os

import numpy as np
import pytest
import yaml

from rotor_pendulum_ros.config import paper

from helpers import NAMES, CONFIG_DIR
from helpers import run


@pytest.mark.process
def test_response_json_contract_table2():
    p = run("response", os.path.join(CONFIG_DIR, "paper_table2_blade.yaml"), "--json", check_rc=0)
    out = json.loads(p.stdout)
    assert out["rotor_speed_rad_s"] == pytest.approx(paper.OMEGA_360RPM)
    (r,) = out["results"]
    assert r["frequency_rad_s"] == pytest.approx(150.7965, abs=1e-4)
    assert set(r["root_loads"]) == set(NAMES) and r["constrained"] is False
    re = [r["root_loads"][k][0] for k in NAMES]
    np.testing.assert_allclose(re, paper.TABLE2["paper_table2_blade"], rtol=1e-2)


@pytest.mark.process
@pytest.mark.slow
def test_response_harmonic_sweep_plot_and_angles(tmp_path):
    png = tmp_path / "fr.png"
    p = run(
        "response",
        "paper_table2_spherical",
        "--frequencies",
        "100:200:11",
        "--plot",
        str(png),
        "--json",
        check_rc=0,
    )
    out = json.loads(p.stdout)
    assert [r["frequency_rad_s"] for r in out["results"]] == pytest.approx(
        np.linspace(100, 200, 11)
    )
    for r in out["results"]:
        ang = r["pendulum_angles_deg"]["pendulum"]
        assert len(ang["theta1"]) == 2 and len(ang["theta2"]) == 2
    assert png.read_bytes()[:4] == b"\x89PNG"
    a = json.loads(
        run("response", "paper_table2_spherical", "--harmonic", "4", "--json", check_rc=0).stdout
    )
    b = json.loads(run("response", "paper_table2_spherical", "--json", check_rc=0).stdout)
    assert a == b


@pytest.mark.process
def test_response_at_pendulum_frequency_is_flagged_constrained():
    out = json.loads(run("modes", "paper_table2_spherical", "--json", check_rc=0).stdout)
    wp = out["pendulum_frequencies_rad_s"]["pendulum"]["omega_p2"]
    r = json.loads(
        run(
            "response", "paper_table2_spherical", "--frequency", repr(wp), "--json", check_rc=0
        ).stdout
    )["results"][0]
    assert r["constrained"] is True
    assert all(np.isfinite(r["root_loads"][k]).all() for k in NAMES)


@pytest.mark.process
@pytest.mark.slow
def test_tune_beats_the_papers_hand_tuned_design(tmp_path):
    """The README's claim: with bounds 0.5-3 m, 5-30 cm, 3-10 kg the tuner finds a weighted
    norm J below 0.5 against about 0.74 for the paper's hand-tuned design (55 in, 5 in,
    15 lb), with all five root-force magnitudes below the bare blade's; and the written
    config reproduces the tuned root loads."""
    out_cfg = tmp_path / "tuned.yaml"
    p = run(
        "tune",
        "paper_table2_spherical",
        "--absorber",
        "pendulum",
        "--station",
        "0.5:3",
        "--length",
        "0.05:0.3",
        "--mass",
        "3:10",
        "--write-config",
        str(out_cfg),
        "--json",
        check_rc=0,
    )
    out = json.loads(p.stdout)
    assert out["initial"] == pytest.approx(
        {"station": 1.397, "length": 0.127, "mass": paper.PENDULUM_MASS}
    )
    # J of the paper's design from the forced responses with and without the pendulum,
    # computed here (J = sqrt(mean_k |F_k / F_k,bare|^2), docs/cli.md), not by the tuner
    from dataclasses import replace

    from rotor_pendulum_ros.core.response import response_for
    from helpers import paper_config

    cfg = paper_config("paper_table2_spherical")
    w = cfg.excitation_frequency()
    F = response_for(cfg, [w]).root_loads
    F0 = response_for(replace(cfg, absorbers=[]), [w]).root_loads
    J = float(np.sqrt(np.mean([abs(F[k][0] / F0[k][0]) ** 2 for k in NAMES])))
    assert out["initial_objective"] == pytest.approx(J, rel=1e-9)
    assert out["objective"] < 0.5
    t = out["tuned"]
    assert 0.5 <= t["station"] <= 3 and 0.05 <= t["length"] <= 0.3 and 3 <= t["mass"] <= 10
    for k in NAMES:
        assert abs(complex(*out["root_loads"]["tuned"][k])) < abs(
            complex(*out["root_loads"]["bare"][k])
        ), k
    r = json.loads(run("response", str(out_cfg), "--json", check_rc=0).stdout)["results"][0]
    for k in NAMES:
        assert r["root_loads"][k] == pytest.approx(
            out["root_loads"]["tuned"][k], rel=1e-6, abs=1e-6
        )
    assert set(out["reduction"]) == set(NAMES)


def mutate_cfg(tmp_path, fn, name="paper_table2_spherical.yaml"):
    params = yaml.safe_load(open(os.path.join(CONFIG_DIR, name)))
    fn(params["/**"]["ros__parameters"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(params))
    return str(path)


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize(
    "case,key",
    [
        ("station", "loads.tip.station"),
        ("negative", "loads.tip.l_z"),
        ("nan", "loads.tip.l_z"),
        ("empty_table", "loads.tip.stations"),
        ("no_loads", "loads.names"),
    ],
)
def test_response_bad_load_input(tmp_path, case, key):
    def fn(b):
        tip = b["loads"]["tip"]
        if case == "station":
            tip["station"] = 9.0
        elif case == "negative":
            tip["l_z"] = -5.0
        elif case == "nan":
            tip["l_z"] = float("nan")
        elif case == "empty_table":
            tip.pop("station")
            tip["stations"] = []
            tip["l_z"] = []
        else:
            b.pop("loads")

    p = run("response", mutate_cfg(tmp_path, fn), "--json")
    assert p.returncode == 2 and key in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert "Traceback" not in p.stderr


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.parametrize(
    "args,key",
    [
        (["response", "paper_table2_blade", "--frequency", "0"], "--frequency"),
        (["response", "paper_table2_blade", "--frequency", "-3"], "--frequency"),
        (["response", "paper_table2_blade", "--frequencies", "0:10:3"], "--frequencies"),
        (
            ["tune", "paper_table2_spherical", "--absorber", "pendulum", "--station", "2:1"],
            "--station",
        ),
        (
            ["tune", "paper_table2_spherical", "--absorber", "pendulum", "--length", "0.2:0.1"],
            "--length",
        ),
        (
            ["tune", "paper_table2_spherical", "--absorber", "pendulum", "--station", "1:9"],
            "--station",
        ),
        (["tune", "paper_table2_spherical", "--absorber", "nope", "--mass", "1:2"], "--absorber"),
    ],
)
def test_bad_command_line(args, key):
    p = run(*args)
    assert p.returncode == 2 and key in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


@pytest.mark.process
def test_response_along_the_span_meets_the_boundary_conditions():
    """Clamped root (displacements 0) and free tip (forces 0 beyond the tip load); the root
    end of the span matches the root loads (state holds -v_y, -v_z)."""
    out = json.loads(
        run("response", "paper_table2_blade", "--along-span", "--json", check_rc=0).stdout
    )
    r = out["results"][0]
    st = r["along_span"]["states"]
    x = r["along_span"]["x_m"]
    assert x[0] == 0.0 and x[-1] == pytest.approx(6.604)
    for k in ("w", "v", "psi", "nu", "phi"):  # zero to round-off of the largest value
        big = max(abs(complex(*v)) for v in st[k])
        assert abs(complex(*st[k][0])) <= 1e-12 * big
    assert st["-v_z"][0][0] == pytest.approx(-r["root_loads"]["v_z"][0])
    assert st["m_y"][0][0] == pytest.approx(r["root_loads"]["m_y"][0])
    # at the tip only the applied load remains: -v_z jumps by l_z to zero
    assert abs(st["m_y"][-1][0]) < 1e-6 * abs(st["m_y"][0][0])
