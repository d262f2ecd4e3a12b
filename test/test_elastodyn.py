"""OpenFAST ElastoDyn blades (``config.elastodyn``): against pyBModes's own ElastoDyn
adapter run side by side, what ElastoDyn does not carry stated, broken files in one line."""

import math
import os
import warnings

import numpy as np
import pytest
import yaml

from rotor_pendulum_ros.config import config_from_parameters, flat_parameters
from rotor_pendulum_ros.config.elastodyn import elastodyn_parameters
from rotor_pendulum_ros.core.errors import ConfigError
from rotor_pendulum_ros.core.estimator import Estimator

from helpers import run


def _main_file():
    resources = pytest.importorskip("importlib.resources")
    pytest.importorskip("pybmodes", reason="its reference decks and adapter are the reference")
    d = (resources.files("pybmodes") / "_examples/reference_decks/nrel5mw_land")
    return str(d / "NRELOffshrBsline5MW_Onshore_ElastoDyn.dat")


@pytest.mark.slow
def test_the_nrel5mw_elastodyn_blade_matches_pybmodes(validation):
    """The NREL 5-MW ElastoDyn blade (49 stations, AdjBlMs 1.04536) at 12.1 rpm with
    ElastoDyn's assumptions (GJ 100 x the larger bending stiffness, thin sections, no
    offsets): the first eight frequencies equal pyBModes's ElastoDyn adapter's (its
    structural twist kept, ``elastodyn_compatible=False``) refined to 1281 nodes, precone
    0 on our side (pyBModes does not model it).  Tolerance 2e-4 as test_bmodes.py's, with
    pyBModes's own change from 641 nodes below half of it (measured: 8e-6)."""
    from pybmodes.models import RotatingBlade

    main = _main_file()

    def pyb(n):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = RotatingBlade.from_elastodyn(main, elastodyn_compatible=False, n_nodes=n)
            return 2 * math.pi * np.asarray(r.run(n_modes=8, check_model=False).frequencies)

    coarse, fine = pyb(641), pyb(1281)
    assert np.max(np.abs(coarse / fine - 1)) < 1e-4
    params, _ = elastodyn_parameters(main, 100.0, without_precone=True)
    cfg = config_from_parameters(flat_parameters(params))
    modal = Estimator(cfg).natural_frequencies(cfg.rotor_speed, force=True)[0]
    ours = np.array([float(np.real(m.frequency)) for m in modal.modes])[:8]
    validation(
        "ElastoDyn NREL 5-MW blade (precone 0), 12.1 rpm: first eight natural frequencies",
        "pyBModes 1.19.1's ElastoDyn adapter side by side, 1281 nodes", 2e-4,
        np.max(np.abs(ours / fine - 1)),
    )


@pytest.mark.process
def test_import_states_what_elastodyn_does_not_carry(tmp_path):
    """The written params file names the torsion stiffness, rotary inertias and offsets
    ElastoDyn has not, with the values taken (``--gj-ratio 2``: GJ twice the larger bending
    stiffness at every station), and the adjustment factors applied."""
    main = _main_file()
    out = tmp_path / "ed.yaml"
    run("import", main, "--gj-ratio", "2", "--max-frequency", "50", "--out", str(out),
        check_rc=0)
    text = out.read_text()
    assert "NOT IN ELASTODYN" in text and "blade.gj = 2 x max(FlpStff, EdgStff)" in text
    assert "AdjBlMs (1.04536)" in text and "blade.cg_offset = 0" in text
    b = yaml.safe_load(text)["/**"]["ros__parameters"]["blade"]
    assert b["gj"] == [2 * max(f, e) for f, e in zip(b["ei_flap"], b["ei_chord"])]
    assert b["mass"][0] == pytest.approx(678.935 * 1.04536)
    assert b["precone_deg"] == -2.5


def test_a_broken_elastodyn_blade_is_one_line(tmp_path):
    """A main file without BldFile(1), a blade file whose NBlInpSt promises more rows than
    follow, a non-finite stiffness: one line naming the field."""
    main = tmp_path / "main.dat"
    main.write_text("x\n63 TipRad\n1.5 HubRad\n0 PreCone(1)\n12 RotSpeed\n0 BlPitch(1)\n")
    with pytest.raises(ConfigError, match="no BldFile"):
        elastodyn_parameters(str(main))
    main.write_text(main.read_text() + '"blade.dat" BldFile(1)\n')
    blade = tmp_path / "blade.dat"
    head = ("x\n3 NBlInpSt\n1 AdjBlMs\n1 AdjFlSt\n1 AdjEdSt\n---\n"
            "BlFract StrcTwst BMassDen FlpStff EdgStff\n(-) (deg) (kg/m) (Nm^2) (Nm^2)\n")
    blade.write_text(head + "0 0 100 1e8 1e9\n1 0 100 1e8 1e9\n")
    with pytest.raises(ConfigError, match="NBlInpSt.*but 2 rows"):
        elastodyn_parameters(str(main))
    blade.write_text(head + "0 0 100 1e8 1e9\n0.5 0 100 nan 1e9\n1 0 100 1e8 1e9\n")
    with pytest.raises(ConfigError, match="finite"):
        elastodyn_parameters(str(main))
    blade.write_text(head + "0 0 100 1e8 1e9\n0.5 0 100 1e8 1e9\n1 0 100 1e8 1e9\n")
    params, notes = elastodyn_parameters(str(main))
    assert os.path.basename(str(blade)) in notes[0] and len(params["blade"]["mass"]) == 3
