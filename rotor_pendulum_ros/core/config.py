"""Configuration: one ROS 2 parameters YAML for the node and the command line.

The file is a ROS 2 parameters file (``<node name>: ros__parameters: ...`` or
``/**: ros__parameters: ...``); nested keys are the dotted parameter names.  SI units;
angles carry an explicit ``_deg`` suffix.  :data:`SCHEMA` lists every key with its type,
unit, rule and default; the README table is generated from it
(``python -m rotor_pendulum_ros.core.config``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os

import numpy as np

from .absorbers import Absorber, KINDS
from .blade import Blade
from .errors import ConfigError
from .loads import DistributedLoad, LoadCase, PointLoad

NODE_NAME = "rotor_vibration_estimator"
NODE_FQN = "/" + NODE_NAME
#: the longest property table a blade may have
MAX_STATIONS = 10_000

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One parameter: type, unit, structured rule, default and meaning.

    The rule is data: a range ``lo`` .. ``hi`` (numbers, or the name of another key whose
    value bounds it, e.g. ``"blade.span"``), open at an end with ``lo_open``/``hi_open``,
    plus ``extra`` words for what a range cannot say.  The README's rule text, the core's
    checks and the node's parameter descriptors all come from it.  The bounds are
    physical plausibility: a value outside them is a typo or a fault, not a rotor.
    """

    name: str
    kind: str  # 'double', 'double[]', 'int', 'string', 'string[]', 'double or double[]'
    unit: str
    doc: str
    default: object = REQUIRED
    lo: object = None
    hi: object = None
    lo_open: bool = False
    hi_open: bool = False
    extra: str = ""
    choices: tuple = ()

    @property
    def rule(self):
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.lo is not None and self.hi is not None:
            parts.append(
                f"{_num(self.lo)} {'<' if self.lo_open else '<='} x "
                f"{'<' if self.hi_open else '<='} "
                f"{_num(self.hi)}"
            )
        elif self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_num(self.lo)}")
        elif self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_num(self.hi)}")
        if self.extra:
            parts.append(self.extra)
        return ", ".join(parts) or ("-" if self.kind.startswith("string") else "finite")

    def bounds(self, context=None):
        """(lo, hi) as numbers, references resolved in ``context`` ({key: value})."""

        def val(b):
            if isinstance(b, str):
                v = (context or {}).get(b)
                return (
                    float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
                )
            return None if b is None else float(b)

        return val(self.lo), val(self.hi)

    def check(self, value, context=None):
        """None if every number in ``value`` lies in the range, else the rule it breaks."""
        lo, hi = self.bounds(context)
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        bad = (lo is not None and np.any(arr <= lo if self.lo_open else arr < lo)) or (
            hi is not None and np.any(arr >= hi if self.hi_open else arr > hi)
        )
        if not bad:
            return None
        rule = self.rule
        if lo is not None and isinstance(self.lo, str):
            rule = rule.replace(self.lo, f"{self.lo} = {lo:g}")
        if hi is not None and isinstance(self.hi, str):
            rule = rule.replace(self.hi, f"{self.hi} = {hi:g}")
        return f"must be {rule}" + ("" if self.unit in ("-", "") else f" [{self.unit}]")


def _num(v):
    return v if isinstance(v, str) else f"{v:g}"


#: blade tables: unit, lo, hi, lo_open, meaning
_BLADE_ARRAYS = {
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
        for k, (u, lo, hi, op, d) in _BLADE_ARRAYS.items()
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
    Key(
        "harmonic_load_station",
        "double",
        "m",
        "station of the load on harmonic_load (NaN: the config's first "
        "point load, else the tip)",
        float("nan"),
        0.0,
        "blade.span",
        extra="or NaN",
    ),
    Key(
        "harmonic_orders",
        "int[]",
        "per rev",
        "blade orders served besides excitation.harmonic: each has its own load topic "
        "harmonic_load/order_<k> and outputs root_loads/order_<k>/..., and all orders "
        "make the hub loads (empty: excitation.harmonic only)",
        [],
        1,
        64,
        extra="distinct; needs excitation.frequency = 0",
    ),
    Key(
        "frequency_tolerance",
        "double",
        "rad/s",
        "recompute natural frequencies when Omega moved more than " "this",
        0.5,
        0.0,
        100.0,
    ),
    Key(
        "modes_hold",
        "double",
        "s",
        "recompute natural frequencies at the held speed once Omega has stayed "
        "within a tenth of frequency_tolerance this long",
        0.5,
        0.0,
        3600.0,
    ),
    Key(
        "resonance_margin",
        "double",
        "-",
        "WARN when the excitation is within this fraction of a natural " "frequency",
        0.05,
        0.0,
        1.0,
        hi_open=True,
    ),
    Key(
        "max_rotor_speed",
        "double",
        "rad/s",
        "faster rotor speeds are rejected as faults (NaN: twice " "rotor_speed, at least 10)",
        float("nan"),
        0.0,
        5000.0,
        lo_open=True,
        extra="or NaN",
    ),
    Key(
        "max_stamp_lead",
        "double",
        "s",
        "a stamp further ahead of the node's clock is a fault",
        0.5,
        0.0,
        3600.0,
    ),
    Key(
        "modal_timeout",
        "double",
        "s",
        "a natural-frequency computation taking longer is abandoned",
        30.0,
        0.1,
        3600.0,
    ),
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


@dataclass
class RotorConfig:
    """What a configuration file describes."""

    blade: Blade
    absorbers: list
    rotor_speed: float
    max_frequency: float = 450.0
    loads: LoadCase = field(default_factory=LoadCase)
    harmonic: int = 4
    frequency: float = 0.0
    source: str = "<dict>"
    blades: int = 4

    def excitation_frequency(self, rotor_speed=None):
        W = self.rotor_speed if rotor_speed is None else rotor_speed
        return self.frequency if self.frequency > 0.0 else self.harmonic * W


# -- reading ---------------------------------------------------------------------------
def parameters_from_yaml(text, source="<string>", node=None):
    """The flat parameters the node ``node`` (fully qualified name; default
    ``/rotor_vibration_estimator``) takes from a ROS 2 parameters file, read by the rules
    of rcl and rclpy (``core.paramfile``)."""
    from .paramfile import parameters_for

    return parameters_for(text, node or NODE_FQN, source=source)


def load_parameters(path, node=None):
    path = os.fspath(path)
    from .paramfile import MAX_BYTES

    try:
        st = os.stat(path)
        if not os.path.isfile(path):
            raise ConfigError("config", path, "is not a regular file")
        if st.st_size > MAX_BYTES:
            raise ConfigError(
                "config",
                path,
                f"is {st.st_size} bytes, larger than a parameter file may be " f"({MAX_BYTES})",
            )
        with open(path, "rb") as fh:
            text = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError("config", path, f"cannot be read ({exc.strerror})") from None
    return parameters_from_yaml(text, source=path, node=node)


def load_config(path, node=None) -> RotorConfig:
    """Read a ROS 2 parameters YAML file into a :class:`RotorConfig` (the sections that
    apply to the node ``node``, default ``/rotor_vibration_estimator``)."""
    return config_from_parameters(load_parameters(path, node), source=os.fspath(path))


def flat_parameters(d, prefix=""):
    """Nested parameters ({'blade': {'span': 6.6}}) as the flat dotted keys a node has
    ({'blade.span': 6.6})."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat_parameters(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# -- typed access ------------------------------------------------------------------------
class _Params:
    """Typed reads of flat parameters, each checked against its schema entry's range
    (references such as ``blade.span`` resolved from the values read so far)."""

    def __init__(self, params):
        self.p = params
        self.used = set()
        self.context = {}

    def _range(self, key, value):
        entry = schema_entry(key)
        if entry is not None:
            broken = entry.check(value, self.context)
            if broken:
                raise ConfigError(
                    key, value.tolist() if isinstance(value, np.ndarray) else value, broken
                )
        self.context[key] = value
        return value

    def has(self, key):
        return key in self.p

    def _get(self, key, default):
        if key in self.p and self.p[key] is not None:
            self.used.add(key)
            return self.p[key]
        if key in self.p and self.p[key] is None and default is REQUIRED:
            raise ConfigError(key, None, "has no value")
        if default is REQUIRED:
            raise ConfigError(key, "<missing>", "is required")
        self.used.add(key)
        return default

    def double(self, key, default=REQUIRED):
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(key, v, "must be a number")
        try:
            v = float(v)
        except OverflowError:
            raise ConfigError(key, v, "must be a finite number") from None
        if not math.isfinite(v):
            raise ConfigError(key, v, "must be finite")
        return self._range(key, v)

    def integer(self, key, default=REQUIRED):
        v = self._get(key, default)
        if isinstance(v, float) and v.is_integer() and abs(v) < 2**53:
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(key, v, "must be an integer")
        return self._range(key, v)

    def string(self, key, default=REQUIRED):
        v = self._get(key, default)
        if not isinstance(v, str):
            raise ConfigError(key, v, "must be a string")
        return v

    def strings(self, key, default=REQUIRED, limit=64):
        v = self._get(key, default)
        if isinstance(v, str) or not isinstance(v, (list, tuple)):
            raise ConfigError(key, v, "must be a list of strings")
        if len(v) > limit:
            raise ConfigError(key, v, f"at most {limit} names")
        if any(not isinstance(s, str) or not s or len(s) > 200 for s in v):
            raise ConfigError(
                key, v, "must be a list of non-empty strings (at most 200 characters)"
            )
        if len(set(v)) != len(v):
            raise ConfigError(key, v, "names must be unique")
        return list(v)

    def doubles(self, key, default=REQUIRED, allow_scalar=False, limit=MAX_STATIONS):
        v = self._get(key, default)
        if allow_scalar and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v]
        if isinstance(v, str) or not isinstance(v, (list, tuple)):
            raise ConfigError(key, v, "must be a list of numbers")
        if len(v) == 0:
            raise ConfigError(key, [], "must not be empty")
        if len(v) > limit:
            raise ConfigError(key, v, f"at most {limit} values")
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ConfigError(key, v, "must be a list of numbers")
        try:
            arr = np.array(v, dtype=float)
        except OverflowError:
            raise ConfigError(key, v, "must contain only finite numbers") from None
        if not np.all(np.isfinite(arr)):
            raise ConfigError(key, v, "must contain only finite numbers")
        return self._range(key, arr)

    def table(self, key, n):
        """A load table: a list with one value per station, or one number for all."""
        arr = self.doubles(key, [0.0] * n, allow_scalar=True)
        if arr.size == 1 and n > 1:
            arr = np.full(n, arr[0])
        if arr.size != n:
            raise ConfigError(key, arr.tolist(), f"needs one value per station ({n})")
        return arr


def config_from_parameters(params, source="<dict>") -> RotorConfig:
    """Build and validate a :class:`RotorConfig` from flat parameters."""
    P = _Params(params)
    rotor_speed = P.double("rotor_speed")
    max_frequency = P.double("max_frequency", 450.0)
    span = P.double("blade.span")
    stations = P.doubles("blade.stations")
    arrays = {}
    for key in _BLADE_ARRAYS:
        arrays[key] = P.doubles(f"blade.{key}")
        if arrays[key].size != stations.size:
            raise ConfigError(
                f"blade.{key}",
                arrays[key].tolist(),
                f"needs one value per station ({stations.size} stations)",
            )
    blade = Blade(
        span=span,
        hub_offset=P.double("blade.hub_offset", 0.0),
        stations=stations,
        mass=arrays["mass"],
        ei_flap=arrays["ei_flap"],
        ei_chord=arrays["ei_chord"],
        gj=arrays["gj"],
        mk1_sq=arrays["mk1_sq"],
        mk2_sq=arrays["mk2_sq"],
        cg_offset=arrays["cg_offset"],
        pretwist=np.radians(arrays["pretwist_deg"]),
        collective=math.radians(P.double("blade.collective_deg", 0.0)),
        loss_factor=P.table("blade.loss_factor", stations.size),
    )
    absorbers = []
    for name in P.strings("absorbers.names", []):
        base = f"absorbers.{name}"
        kind = P.string(f"{base}.type")
        if kind not in KINDS:
            raise ConfigError(f"{base}.type", kind, f"must be one of {', '.join(KINDS)}")
        station = P.double(f"{base}.station")
        length = P.double(f"{base}.length") if kind != "mass" else P.double(f"{base}.length", 0.0)
        if kind != "mass" and length <= 0.0:
            raise ConfigError(f"{base}.length", length, "must be > 0 m for a pendulum")
        absorbers.append(
            Absorber(
                name=name,
                kind=kind,
                station=station,
                mass=P.double(f"{base}.mass"),
                length=length,
                eta=P.double(f"{base}.eta", 0.0),
                zeta=P.double(f"{base}.zeta", 0.0),
                hinge_damping=P.double(f"{base}.hinge_damping", 0.0),
            )
        )
    blades = P.integer("rotor.blades", 4)
    harmonic = P.integer("excitation.harmonic", 4)
    frequency = P.double("excitation.frequency", 0.0)
    point, dist = [], []

    def load_order(base):
        """A load's own harmonic order (default: the excitation's); only with a harmonic
        excitation (excitation.frequency = 0)."""
        key = f"{base}.harmonic"
        if P.has(key) and frequency > 0.0:
            raise ConfigError(
                key, P.p[key], "needs a harmonic excitation (excitation.frequency = 0)"
            )
        return P.integer(key, harmonic)

    for name in P.strings("loads.names", []):
        base = f"loads.{name}"
        if P.has(f"{base}.stations"):
            st = P.doubles(f"{base}.stations")
            comps = {}
            for c in ("q", "l_y", "l_z"):
                amp = P.table(f"{base}.{c}", st.size)
                comps[c] = amp * np.exp(1j * np.radians(P.table(f"{base}.{c}_phase_deg", st.size)))
            dist.append(
                DistributedLoad(
                    name=name,
                    stations=st,
                    q=comps["q"],
                    l_y=comps["l_y"],
                    l_z=comps["l_z"],
                    span=span,
                    harmonic=load_order(base),
                )
            )
        else:
            station = P.double(f"{base}.station")
            amp = {}
            for c in ("q", "l_y", "l_z"):
                a = P.double(f"{base}.{c}", 0.0)
                ph = P.double(f"{base}.{c}_phase_deg", 0.0)
                amp[c] = a * complex(math.cos(math.radians(ph)), math.sin(math.radians(ph)))
            point.append(
                PointLoad(station=station, name=name, span=span, harmonic=load_order(base), **amp)
            )
    for key in params:
        if key in P.used or key in NODE_KEYS or is_ros_owned(key):
            continue
        parts = key.split(".")
        if (
            len(parts) == 3
            and parts[0] in ("absorbers", "loads")
            and schema_entry(key) is not None
        ):
            raise ConfigError(
                key,
                params[key],
                f"is not a known key: {parts[1]!r} is not listed in " f"{parts[0]}.names",
            )
        raise ConfigError(key, params[key], "is not a known key (see the README's table)")
    return RotorConfig(
        blade=blade,
        absorbers=absorbers,
        rotor_speed=rotor_speed,
        max_frequency=max_frequency,
        loads=LoadCase(point, dist),
        harmonic=harmonic,
        frequency=frequency,
        source=source,
        blades=blades,
    )


def schema_entry(key):
    """The SCHEMA (or NODE_SCHEMA) entry of a concrete key (``absorbers.pendulum.mass``
    matches ``absorbers.<name>.mass``), or None."""
    parts = key.split(".")
    for k in SCHEMA + NODE_SCHEMA:
        kp = k.name.split(".")
        if len(kp) == len(parts) and all(a == b or a == "<name>" for a, b in zip(kp, parts)):
            return k
    return None


def schema_markdown():
    """The README's table of configuration keys."""
    lines = ["| key | type | unit | rule | default | meaning |", "|---|---|---|---|---|---|"]
    for k in SCHEMA:
        d = (
            "required"
            if k.default is REQUIRED
            else ("-" if k.default is None else repr(k.default))
        )
        lines.append(f"| `{k.name}` | {k.kind} | {k.unit} | {k.rule} | {d} | {k.doc} |")
    return "\n".join(lines)


def node_markdown():
    """The README's table of the node's own parameters."""
    lines = [
        "| parameter | type | unit | rule | default | live | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in NODE_SCHEMA:
        d = "NaN" if isinstance(k.default, float) and k.default != k.default else repr(k.default)
        lines.append(
            f"| `{k.name}` | {k.kind} | {k.unit} | {k.rule} | {d} | "
            f"{'yes' if is_live(k.name) else 'no'} "
            f"| {k.doc} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown())
    print()
    print(node_markdown())
