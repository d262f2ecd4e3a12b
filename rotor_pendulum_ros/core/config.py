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
import yaml

from .absorbers import Absorber, KINDS
from .blade import Blade
from .errors import ConfigError
from .loads import DistributedLoad, LoadCase, PointLoad

NODE_NAME = "rotor_vibration_estimator"

REQUIRED = object()


@dataclass(frozen=True)
class Key:
    name: str
    kind: str            # 'double', 'double[]', 'int', 'string', 'string[]'
    unit: str
    rule: str
    default: object = REQUIRED
    doc: str = ""


_BLADE_ARRAYS = {
    "mass": ("kg/m", "> 0", "mass per unit length m"),
    "ei_flap": ("N m^2", "> 0", "flapwise bending stiffness EI_1 (about the chord line)"),
    "ei_chord": ("N m^2", "> 0", "chordwise bending stiffness EI_2"),
    "gj": ("N m^2", "> 0", "torsional stiffness GJ"),
    "mk1_sq": ("kg m", ">= 0", "m k_m1^2 about the mass centre (flapwise radius of gyration)"),
    "mk2_sq": ("kg m", ">= 0", "m k_m2^2 about the mass centre (chordwise radius of gyration)"),
    "cg_offset": ("m", "finite", "chordwise mass-centre offset e from the elastic axis"),
    "pretwist_deg": ("deg", "finite", "built-in twist; section angle = collective + pretwist"),
}

SCHEMA = [
    Key("rotor_speed", "double", "rad/s", ">= 0", REQUIRED, "rotor speed Omega"),
    Key("max_frequency", "double", "rad/s", "> 0", 450.0, "top of the band for natural frequencies"),
    Key("blade.span", "double", "m", "> 0", REQUIRED, "blade length R from root to tip"),
    Key("blade.hub_offset", "double", "m", ">= 0", 0.0, "rotation axis to blade root (paper RS)"),
    Key("blade.collective_deg", "double", "deg", "finite", 0.0, "root collective pitch"),
    Key("blade.stations", "double[]", "m", "from 0 to span, non-decreasing; a repeated station is a step",
        REQUIRED, "spanwise stations of the property tables"),
] + [Key(f"blade.{k}", "double[]", u, r + ", one value per station", REQUIRED, d)
     for k, (u, r, d) in _BLADE_ARRAYS.items()] + [
    Key("absorbers.names", "string[]", "-", "unique, no '/'", [], "absorbers on the blade (omit for none)"),
    Key("absorbers.<name>.type", "string", "-", "spherical | simple | mass", REQUIRED, "absorber kind"),
    Key("absorbers.<name>.station", "double", "m", "0 < x <= span", REQUIRED, "hinge station x_A from the root"),
    Key("absorbers.<name>.mass", "double", "kg", ">= 0", REQUIRED, "pendulum or concentrated mass M"),
    Key("absorbers.<name>.length", "double", "m", "> 0 for pendulums", 0.0, "pendulum length l"),
    Key("absorbers.<name>.eta", "double", "m", "finite", 0.0, "chordwise hinge offset eta_A"),
    Key("absorbers.<name>.zeta", "double", "m", "finite", 0.0, "hinge offset zeta_A normal to the chord"),
    Key("excitation.harmonic", "int", "per rev", ">= 1", 4, "excitation order N: omega = N Omega"),
    Key("excitation.frequency", "double", "rad/s", ">= 0", 0.0, "excitation frequency; > 0 overrides the harmonic"),
    Key("loads.names", "string[]", "-", "unique", [], "harmonic loads (omit for none)"),
    Key("loads.<name>.station", "double", "m", "0 <= x <= span", None, "station of a concentrated load x_f"),
    Key("loads.<name>.stations", "double[]", "m", "inside the blade, non-decreasing", None,
        "stations of a distributed load table (instead of station)"),
    Key("loads.<name>.q", "double or double[]", "N m (N m/m)", ">= 0", 0.0, "amplitude of the twisting moment q"),
    Key("loads.<name>.l_y", "double or double[]", "N (N/m)", ">= 0", 0.0, "amplitude of the in-plane force l_y"),
    Key("loads.<name>.l_z", "double or double[]", "N (N/m)", ">= 0", 0.0, "amplitude of the out-of-plane force l_z"),
    Key("loads.<name>.q_phase_deg", "double or double[]", "deg", "finite", 0.0, "phase of q (load = amplitude e^{i phase} e^{i omega t})"),
    Key("loads.<name>.l_y_phase_deg", "double or double[]", "deg", "finite", 0.0, "phase of l_y"),
    Key("loads.<name>.l_z_phase_deg", "double or double[]", "deg", "finite", 0.0, "phase of l_z"),
]

#: Keys of the ROS node that the core ignores (documented with the node).
NODE_KEYS = {"rotor_joint", "frame_id", "use_sim_time", "frequency_tolerance",
             "resonance_margin", "record_path", "diagnostics_period", "qos_depth",
             "harmonic_load_station", "max_rotor_speed"}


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

    def excitation_frequency(self, rotor_speed=None):
        W = self.rotor_speed if rotor_speed is None else rotor_speed
        return self.frequency if self.frequency > 0.0 else self.harmonic * W


# -- reading ---------------------------------------------------------------------------
def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def parameters_from_yaml(text, source="<string>"):
    """The flat parameter dict of a ROS 2 parameters YAML document."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        where = f" at line {line + 1}" if line is not None else ""
        raise ConfigError(source, "<yaml>", f"is not valid YAML{where}") from None
    if not isinstance(doc, dict):
        raise ConfigError(source, type(doc).__name__,
                          "must be a ROS 2 parameters file: '<node>: {ros__parameters: ...}'")
    sections = {k: v for k, v in doc.items() if isinstance(v, dict) and "ros__parameters" in v}
    if not sections:
        raise ConfigError(source, list(doc)[:3],
                          "needs a '/**:' or '<node name>:' entry with 'ros__parameters'")
    params = {}
    for name in sorted(sections, key=lambda n: (n not in ("/**", "**"), n != NODE_NAME, n)):
        body = sections[name]["ros__parameters"]
        if body is None:
            continue
        if not isinstance(body, dict):
            raise ConfigError(f"{name}.ros__parameters", body, "must be a mapping")
        for k, v in _flatten(body).items():
            params.setdefault(k, v)
    return params


def load_parameters(path):
    path = os.fspath(path)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise ConfigError("config", path, f"cannot be read ({exc.strerror})") from None
    return parameters_from_yaml(text, source=path)


def load_config(path) -> RotorConfig:
    """Read a ROS 2 parameters YAML file into a :class:`RotorConfig`."""
    return config_from_parameters(load_parameters(path), source=os.fspath(path))


# -- typed access ------------------------------------------------------------------------
class _Params:
    def __init__(self, params):
        self.p = params
        self.used = set()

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

    def double(self, key, default=REQUIRED, rule=None):
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(key, v, "must be a number")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(key, v, "must be finite")
        if rule is not None:
            ok, text = rule(v)
            if not ok:
                raise ConfigError(key, v, text)
        return v

    def integer(self, key, default=REQUIRED):
        v = self._get(key, default)
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(key, v, "must be an integer")
        return v

    def string(self, key, default=REQUIRED):
        v = self._get(key, default)
        if not isinstance(v, str):
            raise ConfigError(key, v, "must be a string")
        return v

    def strings(self, key, default=REQUIRED):
        v = self._get(key, default)
        if isinstance(v, str) or not isinstance(v, (list, tuple)):
            raise ConfigError(key, v, "must be a list of strings")
        if any(not isinstance(s, str) or not s for s in v):
            raise ConfigError(key, v, "must be a list of non-empty strings")
        if len(set(v)) != len(v):
            raise ConfigError(key, v, "names must be unique")
        return list(v)

    def doubles(self, key, default=REQUIRED, allow_scalar=False):
        v = self._get(key, default)
        if allow_scalar and isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v]
        if isinstance(v, str) or not isinstance(v, (list, tuple)):
            raise ConfigError(key, v, "must be a list of numbers")
        if len(v) == 0:
            raise ConfigError(key, [], "must not be empty")
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ConfigError(key, v, "must be a list of numbers")
            if not math.isfinite(float(x)):
                raise ConfigError(key, v, "must contain only finite numbers")
        return np.array(v, dtype=float)

    def table(self, key, n):
        """A load table: a list with one value per station, or one number for all."""
        arr = self.doubles(key, [0.0] * n, allow_scalar=True)
        if arr.size == 1 and n > 1:
            arr = np.full(n, arr[0])
        if arr.size != n:
            raise ConfigError(key, arr.tolist(), f"needs one value per station ({n})")
        return arr


def _positive(v):
    return v > 0.0, "must be > 0"


def _non_negative(v):
    return v >= 0.0, "must be >= 0"


def config_from_parameters(params, source="<dict>") -> RotorConfig:
    """Build and validate a :class:`RotorConfig` from flat parameters."""
    P = _Params(params)
    rotor_speed = P.double("rotor_speed", rule=_non_negative)
    max_frequency = P.double("max_frequency", 450.0, rule=_positive)
    span = P.double("blade.span", rule=_positive)
    stations = P.doubles("blade.stations")
    arrays = {}
    for key in _BLADE_ARRAYS:
        arrays[key] = P.doubles(f"blade.{key}")
        if arrays[key].size != stations.size:
            raise ConfigError(f"blade.{key}", arrays[key].tolist(),
                              f"needs one value per station ({stations.size} stations)")
    blade = Blade(span=span, hub_offset=P.double("blade.hub_offset", 0.0, rule=_non_negative),
                  stations=stations,
                  mass=arrays["mass"], ei_flap=arrays["ei_flap"], ei_chord=arrays["ei_chord"],
                  gj=arrays["gj"], mk1_sq=arrays["mk1_sq"], mk2_sq=arrays["mk2_sq"],
                  cg_offset=arrays["cg_offset"], pretwist=np.radians(arrays["pretwist_deg"]),
                  collective=math.radians(P.double("blade.collective_deg", 0.0)))
    absorbers = []
    for name in P.strings("absorbers.names", []):
        base = f"absorbers.{name}"
        kind = P.string(f"{base}.type")
        if kind not in KINDS:
            raise ConfigError(f"{base}.type", kind, f"must be one of {', '.join(KINDS)}")
        station = P.double(f"{base}.station")
        if not 0.0 < station <= span:
            raise ConfigError(f"{base}.station", station, f"must lie on the blade, 0 < x <= {span} m")
        absorbers.append(Absorber(
            name=name, kind=kind, station=station,
            mass=P.double(f"{base}.mass", rule=_non_negative),
            length=(P.double(f"{base}.length", rule=_positive) if kind != "mass"
                    else P.double(f"{base}.length", 0.0)),
            eta=P.double(f"{base}.eta", 0.0), zeta=P.double(f"{base}.zeta", 0.0)))
    harmonic = P.integer("excitation.harmonic", 4)
    if harmonic < 1:
        raise ConfigError("excitation.harmonic", harmonic, "must be >= 1")
    frequency = P.double("excitation.frequency", 0.0, rule=_non_negative)
    point, dist = [], []
    for name in P.strings("loads.names", []):
        base = f"loads.{name}"
        if P.has(f"{base}.stations"):
            st = P.doubles(f"{base}.stations")
            comps = {}
            for c in ("q", "l_y", "l_z"):
                amp = P.table(f"{base}.{c}", st.size)
                if np.any(amp < 0.0):
                    raise ConfigError(f"{base}.{c}", amp.tolist(),
                                      "amplitudes must be >= 0 (give the sign as a phase)")
                comps[c] = amp * np.exp(1j * np.radians(P.table(f"{base}.{c}_phase_deg", st.size)))
            dist.append(DistributedLoad(name=name, stations=st, q=comps["q"], l_y=comps["l_y"],
                                        l_z=comps["l_z"], span=span))
        else:
            station = P.double(f"{base}.station")
            amp = {}
            for c in ("q", "l_y", "l_z"):
                a = P.double(f"{base}.{c}", 0.0,
                             rule=lambda v: (v >= 0.0, "amplitudes must be >= 0 (give the sign as a phase)"))
                ph = P.double(f"{base}.{c}_phase_deg", 0.0)
                amp[c] = a * complex(math.cos(math.radians(ph)), math.sin(math.radians(ph)))
            point.append(PointLoad(station=station, name=name, span=span, **amp))
    known_prefixes = ("blade.", "absorbers.", "loads.", "excitation.")
    for key in params:
        if key in P.used or key in NODE_KEYS:
            continue
        if key.startswith(known_prefixes) or key in ("rotor_speed", "max_frequency"):
            raise ConfigError(key, params[key], "is not a known key (see the README's table)")
    return RotorConfig(blade=blade, absorbers=absorbers, rotor_speed=rotor_speed,
                       max_frequency=max_frequency, loads=LoadCase(point, dist),
                       harmonic=harmonic, frequency=frequency, source=source)


def schema_entry(key):
    """The SCHEMA entry of a concrete key (``absorbers.pendulum.mass`` matches
    ``absorbers.<name>.mass``), or None."""
    parts = key.split(".")
    for k in SCHEMA:
        kp = k.name.split(".")
        if len(kp) == len(parts) and all(a == b or a == "<name>" for a, b in zip(kp, parts)):
            return k
    return None


def schema_markdown():
    """The README's table of configuration keys."""
    lines = ["| key | type | unit | rule | default | meaning |",
             "|---|---|---|---|---|---|"]
    for k in SCHEMA:
        d = "required" if k.default is REQUIRED else ("-" if k.default is None else repr(k.default))
        lines.append(f"| `{k.name}` | {k.kind} | {k.unit} | {k.rule} | {d} | {k.doc} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown())
