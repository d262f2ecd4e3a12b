"""The paper's cases (Murthy & Hammond 1981, Tables 1 and 2) as parameter sets.

The blade data are given in imperial units and converted exactly (1 in = 0.0254 m,
1 lbf = 4.4482216152605 N, masses = weights / g with g = 386.4 in/s^2, docs/notes/paper-notes.md);
the rounded SI values printed in the paper are not used.  These dictionaries are the
single source of the shipped ``config/paper_*.yaml`` files
(``python -m rotor_pendulum_ros.config.paper config/`` regenerates them) and of the
embedded default configuration (the Table 2 spherical-pendulum case).

Paper values to compare against are kept here too (``TABLE1``, ``TABLE2``).
"""

from __future__ import annotations

import math
import os

import yaml

INCH = 0.0254
LBF = 4.4482216152605
G_IN = 386.4  # in/s^2, the paper's g
SLUG_PER_IN = LBF / INCH  # lbf s^2/in  ->  kg
OMEGA_360RPM = 360.0 * 2.0 * math.pi / 60.0  # rad/s

SPAN = 260.0 * INCH
PENDULUM_MASS = 15.0 / G_IN * SLUG_PER_IN  # 15 lb weight -> kg


def blade_parameters(collective_deg=0.0):
    """The uniform hingeless blade of the paper ('Numerical Results')."""
    m = 0.5796 / G_IN * LBF / INCH**2  # (lbf/in) / (in/s^2) -> kg/m
    vals = {
        "mass": m,
        "ei_flap": 0.3e8 * LBF * INCH**2,
        "ei_chord": 0.1e10 * LBF * INCH**2,
        "gj": 0.2e8 * LBF * INCH**2,
        "mk1_sq": 0.35 / G_IN * LBF,  # (lbf in) / (in/s^2) -> kg m
        "mk2_sq": 15.456 / G_IN * LBF,
        "cg_offset": -0.6 * INCH,
    }
    blade = {
        "span": SPAN,
        "hub_offset": 0.0,
        "collective_deg": float(collective_deg),
        "stations": [0.0, SPAN],
    }
    for k, v in vals.items():
        blade[k] = [v, v]
    blade["pretwist_deg"] = [0.0, -10.0]  # linear pretwist, 0 at root to -10 deg at tip
    return blade


def _pendulum(kind, station, length, mass=PENDULUM_MASS, eta=0.0, zeta=0.0):
    d = {"type": kind, "station": station, "mass": mass, "eta": eta, "zeta": zeta}
    if kind != "mass":
        d["length"] = length
    return d


def _params(collective_deg, absorber=None, load=False):
    p = {
        "rotor_speed": OMEGA_360RPM,
        "max_frequency": 450.0,
        "blade": blade_parameters(collective_deg),
    }
    if absorber is not None:
        p["absorbers"] = {"names": ["pendulum"], "pendulum": absorber}
    if load:
        # Table 2: out-of-plane load l_z = 500 lbf (2224 N) at the tip, 4/rev
        p["excitation"] = {"harmonic": 4, "frequency": 0.0}
        p["loads"] = {
            "names": ["tip"],
            "tip": {"station": SPAN, "q": 0.0, "l_y": 0.0, "l_z": 500.0 * LBF},
        }
    return p


def cases():
    """name -> flat-or-nested parameter dict of every shipped paper case."""
    xa1 = 65.0 * INCH  # Table 1: 1.651 m (caption rounds to 1.65 m)
    zeta2 = 8.0 * INCH  # Table 2: 20.32 cm
    return {
        "paper_table1_blade": _params(0.0),
        "paper_table1_mass": _params(0.0, _pendulum("mass", xa1, 0.0)),
        "paper_table1_simple": _params(0.0, _pendulum("simple", xa1, 6.0 * INCH)),
        "paper_table1_spherical": _params(0.0, _pendulum("spherical", xa1, 6.0 * INCH)),
        "paper_table2_blade": _params(12.0, None, load=True),
        "paper_table2_simple": _params(
            12.0, _pendulum("simple", 1.6510, 0.1215, zeta=zeta2), load=True
        ),
        "paper_table2_spherical": _params(
            12.0, _pendulum("spherical", 55.0 * INCH, 5.0 * INCH, zeta=zeta2), load=True
        ),
    }


DEFAULT_CASE = "paper_table2_spherical"

#: Table 1 (Omega = 360 rpm): frequencies [rad/s] and labels per column.
TABLE1 = {
    "paper_table1_blade": (
        [40.04, 45.31, 105.74, 138.80, 201.76, 281.94, 336.90, 402.73],
        "FCFTFCFT",
        [],
    ),
    "paper_table1_mass": (
        [40.03, 45.22, 102.31, 138.61, 186.18, 271.18, 318.51, 402.31],
        "FCFTFCFT",
        [],
    ),
    "paper_table1_simple": (
        [40.03, 45.21, 97.27, 131.24, 139.81, 214.26, 270.26, 342.67, 402.83],
        "FCFFTFCFT",
        [3],
    ),
    "paper_table1_spherical": (
        [40.03, 45.19, 97.25, 122.61, 131.28, 139.82, 214.33, 285.06, 342.70, 402.84],
        "FCFCFTFCFT",
        [3, 4],
    ),
}
#: Table 1 pendulum angles [deg] (theta1, theta2) of the spherical column, mode order.
TABLE1_SPHERICAL_ANGLES = [
    (-0.15, 2.04),
    (-2.93, -0.34),
    (4.19, -55.65),
    (287.37, 66.24),
    (-14.31, 154.27),
    (3.10, -35.77),
    (-4.41, -106.22),
    (-56.80, 6.69),
    (-2.58, 82.91),
    (-0.83, 8.44),
]
TABLE1_PENDULUM_FREQUENCIES = (124.08, 129.68)
#: Table 2 root forces (real parts) m_x, m_z, m_y [N m], v_y, v_z [N].
TABLE2 = {
    "paper_table2_blade": (-139.0, -648.0, 1536.0, -1054.0, 3256.0),
    "paper_table2_simple": (-5.0, -576.0, 58.0, -983.0, -0.5),
    "paper_table2_spherical": (130.0, 67.0, 936.0, -298.0, 1762.0),
}


def ros_parameters(params, node="/**"):
    return {node: {"ros__parameters": params}}


def write_configs(directory):
    os.makedirs(directory, exist_ok=True)
    written = []
    for name, params in cases().items():
        path = os.path.join(directory, f"{name}.yaml")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(
                f"# {name}: generated by `python -m rotor_pendulum_ros.config.paper config/`\n"
                "# from the paper's imperial data converted exactly (SI units, angles in deg).\n"
            )
            yaml.safe_dump(ros_parameters(params), fh, sort_keys=False, default_flow_style=None)
        written.append(path)
    return written


if __name__ == "__main__":  # pragma: no cover
    import sys

    for p in write_configs(sys.argv[1] if len(sys.argv) > 1 else "config"):
        print(p)
