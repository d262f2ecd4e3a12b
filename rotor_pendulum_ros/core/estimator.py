"""The estimator behind the ROS node and the bag replay (no ROS here).

It holds a validated configuration plus the node's run-time settings, keeps the blade
model of the last rotor speed, and turns (rotor speed, harmonic load) into root loads,
pendulum deflections and a status.  The node and ``replay`` call the same methods, so
given the same inputs they publish the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .config import RotorConfig, config_from_parameters
from .errors import ConfigError, InputError, RotorPendulumError
from .loads import LoadCase, PointLoad
from .model import BladeSystem
from .modes import ModalResult, modal_analysis, predict_roots
from .response import forced_response

OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class Settings:
    """Run-time settings of the estimator (node parameters that are not blade data).

    harmonic_load_station: station of the concentrated load the ``harmonic_load`` topic
        describes [m]; frequency_tolerance: natural frequencies are recomputed when the
        rotor speed has moved by more than this [rad/s]; resonance_margin: WARN when the
        excitation lies within this fraction of a natural frequency.
    """

    harmonic_load_station: float
    frequency_tolerance: float = 0.5
    resonance_margin: float = 0.05
    max_rotor_speed: float = 100.0

    def validate(self, span):
        s = self.harmonic_load_station
        if not (isinstance(s, (int, float)) and math.isfinite(s) and 0.0 <= s <= span):
            raise ConfigError("harmonic_load_station", s, f"must lie on the blade, 0 <= x <= {span} m")
        if not (math.isfinite(self.frequency_tolerance) and self.frequency_tolerance >= 0.0):
            raise ConfigError("frequency_tolerance", self.frequency_tolerance, "must be >= 0 rad/s")
        if not (math.isfinite(self.resonance_margin) and 0.0 <= self.resonance_margin < 1.0):
            raise ConfigError("resonance_margin", self.resonance_margin, "must be in [0, 1)")
        if not (math.isfinite(self.max_rotor_speed) and self.max_rotor_speed > 0.0):
            raise ConfigError("max_rotor_speed", self.max_rotor_speed, "must be > 0 rad/s")
        return self


@dataclass
class Estimate:
    """One estimate: what the node publishes for one set of inputs."""

    rotor_speed: float
    frequency: float
    root_loads: dict                 # name -> complex (paper sign convention)
    pendulum_angles: dict            # absorber -> {angle: complex} [rad]; all pendulums
    constrained: bool
    level: int
    message: str
    values: dict = field(default_factory=dict)


def default_max_rotor_speed(config):
    """Twice the configured rotor speed (at least 10 rad/s): beyond it a message is
    taken for a fault (and the blade model would need thousands of segments)."""
    return max(2.0 * config.rotor_speed, 10.0)


def default_load_station(config):
    for p in config.loads.point:
        return p.station
    return config.blade.span


def check_rotor_speed(value):
    """A rotor speed from a message: finite and >= 0 rad/s, else InputError."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise InputError("rotor_speed", value, "must be a number")
    if not math.isfinite(value):
        raise InputError("rotor_speed", value, "must be finite")
    if value < 0.0:
        raise InputError("rotor_speed", value, "must be >= 0 rad/s (negative speed)")
    return float(value)


def check_load(q, l_y, l_z):
    out = []
    for name, v in (("q", q), ("l_y", l_y), ("l_z", l_z)):
        c = complex(v)
        if not (math.isfinite(c.real) and math.isfinite(c.imag)):
            raise InputError(f"harmonic_load.{name}", v, "must be finite")
        out.append(c)
    return tuple(out)


class Estimator:
    """Root loads and natural frequencies for a configuration at a rotor speed."""

    def __init__(self, config: RotorConfig, settings: Settings | None = None):
        self.config = config
        self.settings = (settings or Settings(default_load_station(config),
                                              max_rotor_speed=default_max_rotor_speed(config))
                         ).validate(config.blade.span)
        self._systems = {}
        self.modal: ModalResult | None = None
        self._modal_speed = None
        self._modal_history = []

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_parameters(cls, params, source="<parameters>"):
        cfg = config_from_parameters(params, source=source)

        def unset(v):
            return v is None or (isinstance(v, float) and math.isnan(v))
        st = params.get("harmonic_load_station")
        mx = params.get("max_rotor_speed")
        settings = Settings(harmonic_load_station=default_load_station(cfg) if unset(st) else st,
                            frequency_tolerance=params.get("frequency_tolerance", 0.5),
                            resonance_margin=params.get("resonance_margin", 0.05),
                            max_rotor_speed=default_max_rotor_speed(cfg) if unset(mx) else mx)
        return cls(cfg, settings)

    def check_speed(self, value):
        """A rotor speed from a message: finite, >= 0 and <= max_rotor_speed."""
        W = check_rotor_speed(value)
        if W > self.settings.max_rotor_speed:
            raise InputError("rotor_speed", W, f"exceeds max_rotor_speed ({self.settings.max_rotor_speed:g} rad/s)")
        return W

    def excitation_frequency(self, rotor_speed):
        return self.config.excitation_frequency(rotor_speed)

    def excitation_line(self):
        """(a, b) of omega^2 = a + b Omega^2 for the configured excitation."""
        cfg = self.config
        if cfg.frequency > 0.0:
            return (cfg.frequency ** 2, 0.0)
        return (0.0, float(cfg.harmonic) ** 2)

    def system(self, rotor_speed):
        """The blade model for ``rotor_speed``: one model serves every speed up to its
        design speed, swept over Omega with the excitation tied to it
        (``BladeSystem(excitation=...)``).  Design speeds are 1.1 x the config's speed
        times a power of two, a function of the speed alone, so that the node and replay
        use the same model for the same input whatever came before."""
        W = float(rotor_speed)
        base = 1.1 * max(self.config.rotor_speed, 1.0)
        level = 0 if W <= base else int(math.ceil(math.log2(W / base)))
        if level not in self._systems:
            self._systems[level] = BladeSystem(
                self.config.blade, self.config.absorbers, base * 2.0 ** level, 1.0,
                extra_stations=[self.settings.harmonic_load_station], excitation=self.excitation_line())
        return self._systems[level]

    # -- estimates ---------------------------------------------------------------------
    def natural_frequencies(self, rotor_speed, force=False):
        """Modal result at ``rotor_speed``; recomputed only when the speed moved by more
        than ``frequency_tolerance`` (continued from the last result when it is near).
        Returns (result, recomputed)."""
        W = check_rotor_speed(rotor_speed)
        if (not force and self.modal is not None and self._modal_speed is not None
                and abs(W - self._modal_speed) <= self.settings.frequency_tolerance):
            return self.modal, False
        s = BladeSystem(self.config.blade, self.config.absorbers, W, self.config.max_frequency)
        hist = [h for h in self._modal_history if abs(W - h[0]) <= 5.0]
        self.modal = modal_analysis(s, self.config.max_frequency, guesses=predict_roots(hist, W))
        self._modal_history = (self._modal_history + [(W, self.modal.roots)])[-2:]
        self._modal_speed = W
        return self.modal, True

    def estimate(self, rotor_speed, load):
        """Root loads for the harmonic ``load`` = (q, l_y, l_z) complex amplitudes at the
        load station, excitation at the configured harmonic of ``rotor_speed``."""
        W = self.check_speed(rotor_speed)
        q, ly, lz = check_load(*load)
        w = self.excitation_frequency(W)
        if w <= 0.0:
            raise InputError("rotor_speed", W, "is zero: no harmonic excitation at rest")
        system = self.system(W)
        loads = LoadCase([PointLoad(self.settings.harmonic_load_station, q=q, l_y=ly, l_z=lz,
                                    name="harmonic_load", span=self.config.blade.span)])
        try:
            res = forced_response(system, loads, [W])
        except RotorPendulumError as exc:
            raise InputError("excitation", w, f"cannot be solved: {exc}") from None
        r = res.at(0)
        for k, v in r["root_loads"].items():
            if not (math.isfinite(v.real) and math.isfinite(v.imag)):
                raise InputError("harmonic_load", (q, ly, lz), f"gives a non-finite {k}")
        angles = {}
        for a in system.absorbers:
            if a.kind == "mass":
                continue
            vals = r["pendulum_angles"].get(a.name, {})
            angles[a.name] = {"theta1": vals.get("theta1", 0j), "theta2": vals.get("theta2", 0j)}
        level, message, values = self.status(W, w, r["constrained"], system)
        return Estimate(rotor_speed=W, frequency=w, root_loads=r["root_loads"], pendulum_angles=angles,
                        constrained=r["constrained"], level=level, message=message, values=values)

    def estimate_many(self, speeds, loads, batch=256):
        """Vectorised :meth:`estimate` for many inputs (replay): ``speeds`` (n,) rad/s,
        ``loads`` (n, 3) complex (q, l_y, l_z).

        The response is linear in the load, so each distinct rotor speed is solved once
        for the three unit loads and the inputs are superposed (equal to the one-by-one
        estimate to round-off).  Returns a dict of arrays: ``frequency``, ``root_loads``
        {name: (n,)}, ``pendulum_angles`` {absorber: {angle: (n,)}}, ``constrained``,
        ``valid`` (False where Omega = 0: no excitation at rest).
        """
        W = np.asarray(speeds, dtype=float)
        L = np.asarray(loads, dtype=complex).reshape(W.size, 3)
        for v in W:
            self.check_speed(float(v))
        if not np.all(np.isfinite(L)):
            raise InputError("harmonic_load", "non-finite", "loads must be finite")
        a, b = self.excitation_line()
        w = np.sqrt(np.maximum(a + b * W * W, 0.0))
        valid = w > 0.0
        n = W.size
        root = {k: np.full(n, np.nan + 0j) for k in ("m_x", "m_z", "m_y", "v_y", "v_z")}
        constrained = np.zeros(n, dtype=bool)
        if not np.any(valid):
            return {"frequency": w, "root_loads": root, "pendulum_angles": {}, "constrained": constrained,
                    "valid": valid}
        st, span = self.settings.harmonic_load_station, self.config.blade.span
        cases = [LoadCase([PointLoad(st, q=1.0, span=span)]), LoadCase([PointLoad(st, l_y=1.0, span=span)]),
                 LoadCase([PointLoad(st, l_z=1.0, span=span)])]
        uniq, inv = np.unique(W[valid], return_inverse=True)
        system = self.system(float(uniq[0]))
        U = np.empty((uniq.size, system.n_unknowns, 3), dtype=complex)
        models = [id(self.system(float(v))) for v in uniq]
        start = 0
        while start < uniq.size:               # runs of speeds sharing a model, in batches
            system = self.system(float(uniq[start]))
            stop = start
            while stop < uniq.size and models[stop] == id(system) and stop - start < batch:
                stop += 1
            aug, rhs, _ = system.transfer_cases(uniq[start:stop], cases)
            U[start:stop] = np.linalg.solve(aug, rhs)
            start = stop
        u = np.einsum("nkj,nj->nk", U[inv], L[valid])
        idx = np.where(valid)[0]
        root["m_x"][idx], root["m_z"][idx], root["m_y"][idx] = u[:, 0], u[:, 1], u[:, 2]
        root["v_y"][idx], root["v_z"][idx] = -u[:, 3], -u[:, 4]
        angles = {}
        for j, ab in enumerate(system.absorbers):   # the absorbers are the same in every model
            if ab.kind == "mass":
                continue
            names = dict(zip(ab.absorber.angles, system.angle_columns[j]))
            angles[ab.name] = {}
            for name in ("theta1", "theta2"):
                arr = np.full(n, np.nan + 0j)
                arr[idx] = u[:, names[name]] if name in names else 0.0
                angles[ab.name][name] = arr
            scale = np.maximum(W[idx] ** 2 * ab.length, 1e-300)
            for den in ab.angle_denominators(w[idx], W[idx]):
                constrained[idx] |= np.abs(den) <= 1e-9 * scale
        return {"frequency": w, "root_loads": root, "pendulum_angles": angles,
                "constrained": constrained, "valid": valid}

    def status(self, W, w, constrained, system):
        values = {"rotor_speed_rad_s": W, "excitation_rad_s": w}
        level, message = OK, "estimating"
        if constrained:
            for a in system.absorbers:
                for name, wp in zip(("omega_p1", "omega_p2"), a.pendulum_frequencies_at(W)):
                    if wp is not None and abs(w - wp) <= 1e-6 * wp:
                        level = WARN
                        message = (f"excitation {w:.3f} rad/s at the uncoupled frequency {name} of "
                                   f"{a.name} (constrained case, eq. 29)")
        if self.modal is not None and self.modal.modes:
            f = self.modal.frequencies
            k = int(np.argmin(np.abs(f - w)))
            m = self.modal.modes[k]
            tag = f"mode {k + 1} ({m.label}{', PM' if m.pendulum_mode else ''})"
            values.update({"nearest_mode": tag, "nearest_mode_frequency_rad_s": m.frequency,
                           "nearest_mode_margin": abs(w - m.frequency) / m.frequency,
                           "modes_rotor_speed_rad_s": self.modal.rotor_speed})
            if abs(w - m.frequency) <= self.settings.resonance_margin * m.frequency and level == OK:
                level = WARN
                message = (f"excitation {w:.3f} rad/s within {100 * self.settings.resonance_margin:g} % "
                           f"of {tag} at {m.frequency:.3f} rad/s")
        return level, message, values
