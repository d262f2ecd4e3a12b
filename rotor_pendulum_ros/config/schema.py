"""The configuration schema: every key of a config file and of the node, with its type,
unit, rule, default and meaning (``core.rules.Key``).

:data:`SCHEMA` is the rotor (blade tables, absorbers, loads, excitation); :data:`NODE_SCHEMA`
the node's own parameters, the estimator's settings among them (``core.settings``).  The
configuration reference (``docs/configuration.md``) is generated from them
(``python -m rotor_pendulum_ros.config.markdown``), the node declares its parameters from
them (``ros.params``) and ``config.build`` checks every value against them.
"""

from __future__ import annotations

from ..core.rules import REQUIRED, Key
from ..core.settings import SETTINGS_KEYS

#: the longest property table a blade may have
MAX_STATIONS = 10_000

#: blade tables: unit, lo, hi, lo_open, meaning
BLADE_ARRAYS = {
    "mass": ("kg/m", 0.0, 1e5, True, "mass per unit length m"),
    "ei_flap": (
        "N m^2",
        0.0,
        1e13,
        True,
        "flapwise bending stiffness EI_1 (about the chord line)",
    ),
    "ei_chord": ("N m^2", 0.0, 1e13, True, "chordwise bending stiffness EI_2"),
    "gj": ("N m^2", 0.0, 1e13, True, "torsional stiffness GJ"),
    "mk1_sq": (
        "kg m",
        0.0,
        1e5,
        False,
        "m k_m1^2 about the mass centre (flapwise radius of gyration)",
    ),
    "mk2_sq": (
        "kg m",
        0.0,
        1e5,
        False,
        "m k_m2^2 about the mass centre (chordwise radius of gyration)",
    ),
    "cg_offset": ("m", -10.0, 10.0, False, "chordwise mass-centre offset e from the elastic axis"),
    "pretwist_deg": (
        "deg",
        -180.0,
        180.0,
        False,
        "built-in twist; section angle = collective + pretwist",
    ),
}

SCHEMA = (
    [
        Key("rotor_speed", "double", "rad/s", "rotor speed Omega", REQUIRED, 0.0, 5000.0),
        Key(
            "max_frequency",
            "double",
            "rad/s",
            "top of the band for natural frequencies",
            450.0,
            0.0,
            1e5,
            True,
        ),
        Key(
            "blade.span",
            "double",
            "m",
            "blade length R from root to tip",
            REQUIRED,
            0.0,
            300.0,
            True,
        ),
        Key(
            "blade.hub_offset",
            "double",
            "m",
            "rotation axis to blade root (paper RS)",
            0.0,
            0.0,
            1000.0,
        ),
        Key("blade.collective_deg", "double", "deg", "root collective pitch", 0.0, -90.0, 90.0),
        Key(
            "blade.loss_factor",
            "double or double[]",
            "-",
            "structural loss factor g: EI_1, EI_2, GJ act as (1 + i g) times their value",
            0.0,
            0.0,
            1.0,
            extra="one number, or one value per station",
        ),
        Key(
            "blade.stations",
            "double[]",
            "m",
            "spanwise stations of the property tables",
            REQUIRED,
            0.0,
            "blade.span",
            extra=("from 0 to the span, non-decreasing, a repeated station is a step, "
                   "at most 10000"),
        ),
    ]
    + [
        Key(f"blade.{k}", "double[]", u, d, REQUIRED, lo, hi, op, extra="one value per station")
        for k, (u, lo, hi, op, d) in BLADE_ARRAYS.items()
    ]
    + [
        Key(
            "absorbers.names",
            "string[]",
            "-",
            "absorbers on the blade (omit for none)",
            [],
            extra="unique, no '/', at most 64",
        ),
        Key(
            "absorbers.<name>.type",
            "string",
            "-",
            "absorber kind",
            REQUIRED,
            choices=("spherical", "simple", "mass"),
        ),
        Key(
            "absorbers.<name>.station",
            "double",
            "m",
            "hinge station x_A from the root",
            REQUIRED,
            0.0,
            "blade.span",
            lo_open=True,
        ),
        Key(
            "absorbers.<name>.mass",
            "double",
            "kg",
            "pendulum or concentrated mass M",
            REQUIRED,
            0.0,
            1e4,
        ),
        Key(
            "absorbers.<name>.length",
            "double",
            "m",
            "pendulum length l",
            0.0,
            0.0,
            "blade.span",
            extra="> 0 for pendulums",
        ),
        Key(
            "absorbers.<name>.eta", "double", "m", "chordwise hinge offset eta_A", 0.0, -10.0, 10.0
        ),
        Key(
            "absorbers.<name>.zeta",
            "double",
            "m",
            "hinge offset zeta_A normal to the chord",
            0.0,
            -10.0,
            10.0,
        ),
        Key(
            "absorbers.<name>.hinge_damping",
            "double",
            "N m s/rad",
            "viscous damping c of each free pendulum angle about its hinge",
            0.0,
            0.0,
            1e6,
        ),
        Key(
            "rotor.blades",
            "int",
            "-",
            "N_b identical, equally spaced blades (hub loads)",
            4,
            1,
            64,
        ),
        Key(
            "excitation.harmonic",
            "int",
            "per rev",
            "excitation order N: omega = N Omega",
            4,
            1,
            64,
        ),
        Key(
            "excitation.frequency",
            "double",
            "rad/s",
            "excitation frequency; > 0 overrides the harmonic",
            0.0,
            0.0,
            1e5,
        ),
        Key(
            "loads.names",
            "string[]",
            "-",
            "harmonic loads (omit for none)",
            [],
            extra="unique, at most 64",
        ),
        Key(
            "loads.<name>.station",
            "double",
            "m",
            "station of a concentrated load x_f",
            None,
            0.0,
            "blade.span",
        ),
        Key(
            "loads.<name>.stations",
            "double[]",
            "m",
            "stations of a distributed load table (instead of station)",
            None,
            0.0,
            "blade.span",
            extra="non-decreasing",
        ),
        Key(
            "loads.<name>.harmonic",
            "int",
            "per rev",
            "the load's harmonic order (omega = order x Omega)",
            "excitation.harmonic",
            1,
            64,
            extra="default: excitation.harmonic; only with excitation.frequency = 0",
        ),
        Key(
            "loads.<name>.q",
            "double or double[]",
            "N m (N m/m)",
            "amplitude of the twisting moment q",
            0.0,
            0.0,
            1e9,
            extra="a sign is given as the phase",
        ),
        Key(
            "loads.<name>.l_y",
            "double or double[]",
            "N (N/m)",
            "amplitude of the in-plane force l_y",
            0.0,
            0.0,
            1e9,
            extra="a sign is given as the phase",
        ),
        Key(
            "loads.<name>.l_z",
            "double or double[]",
            "N (N/m)",
            "amplitude of the out-of-plane force l_z",
            0.0,
            0.0,
            1e9,
            extra="a sign is given as the phase",
        ),
        Key(
            "loads.<name>.q_phase_deg",
            "double or double[]",
            "deg",
            "phase of q (load = amplitude e^{i phase} e^{i omega t})",
            0.0,
            -360.0,
            360.0,
        ),
        Key(
            "loads.<name>.l_y_phase_deg",
            "double or double[]",
            "deg",
            "phase of l_y",
            0.0,
            -360.0,
            360.0,
        ),
        Key(
            "loads.<name>.l_z_phase_deg",
            "double or double[]",
            "deg",
            "phase of l_z",
            0.0,
            -360.0,
            360.0,
        ),
    ]
)

#: The node's own parameters (run-time settings, not blade data).  NaN (harmonic_load_station,
#: max_rotor_speed) means "derived": the rule then does not apply.
NODE_SCHEMA = [
    Key(
        "rotor_joint",
        "string",
        "-",
        "JointState joint whose velocity is the rotor speed",
        "main_rotor",
    ),
    Key("frame_id", "string", "-", "frame of the published root loads", "blade_root"),
    Key("hub_frame_id", "string", "-", "frame of the published hub loads", "hub"),
    Key(
        "hardware_id",
        "string",
        "-",
        "hardware_id of the diagnostics (empty: the node's namespace, else " "the blade's name)",
        "",
    ),
    *SETTINGS_KEYS,
    Key(
        "sensing_revolutions",
        "double",
        "rev",
        "window of the demodulation of measured_root_loads (virtual sensing): whole "
        "revolutions; latency half of it",
        4.0,
        1.0,
        1000.0,
    ),
    Key("diagnostics_period", "double", "s", "period of /diagnostics", 1.0, 0.01, 3600.0),
    Key(
        "record_path",
        "string",
        "-",
        "if set, record inputs and outputs to this rosbag2 (MCAP) folder",
        "",
    ),
]
NODE_KEYS = {k.name for k in NODE_SCHEMA}
#: Parameters rclpy declares on every node (settable, and found in a ``ros2 param dump``).
ROS_OWNED = {"use_sim_time", "start_type_description_service"}
ROS_OWNED_PREFIXES = ("qos_overrides.",)


#: Keys a running node may change (a parameter set rebuilds the model); the rest are read-only.
LIVE_SUFFIXES = (".station", ".length", ".mass")
LIVE_KEYS = {
    "excitation.harmonic",
    "excitation.frequency",
    "harmonic_load_station",
    "frequency_tolerance",
    "modes_hold",
    "resonance_margin",
    "max_frequency",
    "max_rotor_speed",
    "max_stamp_lead",
    "modal_timeout",
}


def is_live(key):
    return key in LIVE_KEYS or (key.startswith("absorbers.") and key.endswith(LIVE_SUFFIXES))


def is_ros_owned(key):
    return key in ROS_OWNED or key.startswith(ROS_OWNED_PREFIXES)


def schema_entry(key):
    """The SCHEMA (or NODE_SCHEMA) entry of a concrete key (``absorbers.pendulum.mass``
    matches ``absorbers.<name>.mass``), or None."""
    parts = key.split(".")
    for k in SCHEMA + NODE_SCHEMA:
        kp = k.name.split(".")
        if len(kp) == len(parts) and all(a == b or a == "<name>" for a, b in zip(kp, parts)):
            return k
    return None
