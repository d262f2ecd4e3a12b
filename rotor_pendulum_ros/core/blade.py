"""Blade model: spanwise section properties and the centrifugal tension.

SI units throughout.  Spanwise coordinate ``x`` is measured from the blade root
(0 <= x <= R); the distance from the rotation axis is ``hub_offset + x`` (the paper's
``RS``).  Properties are tabulated over stations and interpolated linearly; a station
listed twice makes a step (the first value holds to its left, the second to its right).

Section angle (paper, Nomenclature and docs/notes/paper-notes.md):
beta(x) = collective + pretwist(x), with the pretwist tabulated like the other properties
(the paper's blade: 0 at the root, -10 deg at the tip).  The radii of gyration are taken
about the section mass centre, so the torsional inertia about the elastic axis is
m (k_m1^2 + k_m2^2 + e^2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import ConfigError

#: The spanwise property tables of a blade, in the order of :class:`Blade` fields.
PROPERTY_NAMES = ("mass", "ei_flap", "ei_chord", "gj", "mk1_sq", "mk2_sq", "cg_offset", "pretwist")
#: Properties that must be strictly positive everywhere.
POSITIVE = ("mass", "ei_flap", "ei_chord", "gj")
#: Properties that must be non-negative everywhere.
NON_NEGATIVE = ("mk1_sq", "mk2_sq")


def _finite(name, value):
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ConfigError(name, value, "must be a number")
    if not math.isfinite(float(value)):
        raise ConfigError(name, value, "must be finite")
    return float(value)


@dataclass(frozen=True, eq=False)
class Blade:
    """
    A rotating blade, clamped at the root and free at the tip.

    Attributes (arrays are over ``stations``):
        span: R, blade length from root to tip [m].
        hub_offset: distance from the rotation axis to the root [m] (paper: RS).
        stations: spanwise stations from the root [m], non-decreasing, first 0, last R.
        mass: mass per unit length m [kg/m].
        ei_flap: flapwise (out-of-plane, about the chord line) stiffness EI_1 [N m^2].
        ei_chord: chordwise (in-plane) stiffness EI_2 [N m^2].
        gj: torsional stiffness GJ [N m^2].
        mk1_sq: m k_m1^2, mass moment of inertia per length about the chord line through
            the mass centre [kg m].
        mk2_sq: m k_m2^2, the same about the normal to the chord through the mass centre
            [kg m].
        cg_offset: chordwise offset e of the mass centre from the elastic axis [m]
            (positive along the chordwise axis eta).
        pretwist: built-in twist [rad], added to ``collective``.
        collective: root collective pitch [rad].
        precone: built-in precone gamma [rad], the blade axis out of the plane of rotation
            (toward the rotation axis's positive side for gamma > 0): the centrifugal
            field Omega^2 (p - (p . e) e) of a rotation about e = (sin gamma, 0, cos gamma)
            in the blade's axes gives the tension times cos^2 gamma and a flapwise
            softening m Omega^2 sin^2 gamma w (as the lag's m Omega^2 v), the propeller
            moment times cos^2 gamma; the steady flapwise load -m Omega^2 r sin cos (the
            coning's own) is static and leaves the vibration about the undeformed blade.
            Its couplings through a cg offset are not modelled: a coned blade must have
            cg_offset 0 (``core.model`` refuses it otherwise).  Absorbers take the rotation
            vector as it is (``AbsorberAtStation``).
        loss_factor: hysteretic structural damping g over ``stations`` (or one number),
            >= 0: EI_1, EI_2 and GJ act as (1 + i g) times their value in the harmonic
            equations (centrifugal stiffening is not damped).
    """

    span: float
    hub_offset: float
    stations: np.ndarray
    mass: np.ndarray
    ei_flap: np.ndarray
    ei_chord: np.ndarray
    gj: np.ndarray
    mk1_sq: np.ndarray
    mk2_sq: np.ndarray
    cg_offset: np.ndarray
    pretwist: np.ndarray
    collective: float = 0.0
    loss_factor: np.ndarray = 0.0
    name: str = "blade"
    precone: float = 0.0
    _cum: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        span = _finite("blade.span", self.span)
        if span <= 0.0:
            raise ConfigError("blade.span", self.span, "must be > 0 m")
        hub = _finite("blade.hub_offset", self.hub_offset)
        if hub < 0.0:
            raise ConfigError("blade.hub_offset", self.hub_offset, "must be >= 0 m")
        _finite("blade.collective", self.collective)
        gamma = _finite("blade.precone", self.precone)
        if not abs(gamma) <= 0.5 * math.pi:
            raise ConfigError("blade.precone", self.precone, "must lie in [-pi/2, pi/2] rad")
        object.__setattr__(self, "precone", gamma)
        st = np.asarray(self.stations, dtype=float)
        if st.ndim != 1 or st.size < 2:
            raise ConfigError(
                "blade.stations", list(np.atleast_1d(st)), "needs at least two stations"
            )
        if not np.all(np.isfinite(st)):
            raise ConfigError("blade.stations", st.tolist(), "must be finite")
        if abs(st[0]) > 1e-12 or abs(st[-1] - span) > 1e-9 * span:
            raise ConfigError(
                "blade.stations", st.tolist(), f"must run from 0 to the span {span} m"
            )
        if np.any(np.diff(st) < 0.0):
            raise ConfigError("blade.stations", st.tolist(), "must be non-decreasing")
        for k in range(st.size - 2):
            if st[k] == st[k + 1] == st[k + 2]:
                raise ConfigError(
                    "blade.stations", st.tolist(), "a station may appear at most twice (a step)"
                )
        if st[0] == st[1] or st[-1] == st[-2]:
            raise ConfigError(
                "blade.stations", st.tolist(), "the root and tip stations may not be repeated"
            )
        object.__setattr__(self, "span", span)
        object.__setattr__(self, "hub_offset", hub)
        object.__setattr__(self, "collective", float(self.collective))
        object.__setattr__(self, "stations", st)
        for name in PROPERTY_NAMES:
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim == 0:
                arr = np.full(st.size, float(arr))
            key = f"blade.{name}"
            if arr.shape != st.shape:
                raise ConfigError(
                    key, np.atleast_1d(arr).tolist(), f"needs one value per station ({st.size})"
                )
            if not np.all(np.isfinite(arr)):
                raise ConfigError(key, arr.tolist(), "must be finite")
            if name in POSITIVE and np.any(arr <= 0.0):
                raise ConfigError(key, arr.tolist(), "must be > 0 at every station")
            if name in NON_NEGATIVE and np.any(arr < 0.0):
                raise ConfigError(key, arr.tolist(), "must be >= 0 at every station")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        g = np.asarray(self.loss_factor, dtype=float)
        if g.ndim == 0:
            g = np.full(st.size, float(g))
        if g.shape != st.shape:
            raise ConfigError(
                "blade.loss_factor",
                np.atleast_1d(g).tolist(),
                f"needs one value per station ({st.size}) or one for all",
            )
        if not np.all(np.isfinite(g)) or np.any(g < 0.0):
            raise ConfigError("blade.loss_factor", g.tolist(), "must be finite and >= 0")
        g.setflags(write=False)
        object.__setattr__(self, "loss_factor", g)
        st.setflags(write=False)
        object.__setattr__(self, "_cum", self._centrifugal_cumulative())

    @property
    def damped(self) -> bool:
        """Return True if any station has structural damping (complex stiffnesses)."""
        return bool(np.any(self.loss_factor > 0.0))

    # -- interpolation -------------------------------------------------------------
    @property
    def breakpoints(self) -> np.ndarray:
        """Distinct stations: the ends of the intervals of linear variation."""
        return np.unique(self.stations)

    @property
    def steps(self) -> np.ndarray:
        """Stations listed twice: where the properties jump."""
        st = self.stations
        return st[1:][st[1:] == st[:-1]]

    def interval_index(self, x: float | np.ndarray, side: str = "right") -> np.ndarray:
        """
        Index k of the table interval [stations[k], stations[k+1]] holding x.

        At a step, ``side='right'`` picks the outboard interval, ``'left'`` the inboard
        one.  Zero-length intervals are never returned.
        """
        st = self.stations
        x = np.asarray(x, dtype=float)
        k = np.searchsorted(st, x, side=side) - 1
        k = np.clip(k, 0, st.size - 2)
        # never land on a zero-length interval (a step)
        zero = st[k + 1] == st[k]
        k = np.where(zero & (side == "right"), k + 1, np.where(zero, k - 1, k))
        return np.clip(k, 0, st.size - 2)

    def value(self, name: str, x: float | np.ndarray, side: str = "right") -> np.ndarray:
        """Linear interpolation of property ``name`` at x (arrays allowed)."""
        x = np.asarray(x, dtype=float)
        k = self.interval_index(x, side)
        st = self.stations
        vals = getattr(self, name)
        x0, x1 = st[k], st[k + 1]
        t = (x - x0) / (x1 - x0)
        return vals[k] + t * (vals[k + 1] - vals[k])

    def inertia_weights(self, x: np.ndarray) -> tuple:
        """
        (m, I_p) at stations ``x``.

        Mass per length and polar mass moment per length about the elastic axis, m (k_m1^2 +
        k_m2^2) + m e^2 (the kinetic-energy weights of flap/lag and torsion). Cached per station
        array (mode labels ask for the same stations once per mode).
        """
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        cache = self.__dict__.setdefault("_inertia_cache", {})
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            m = self.value("mass", x)
            ip = (
                self.value("mk1_sq", x)
                + self.value("mk2_sq", x)
                + m * self.value("cg_offset", x) ** 2
            )
            cache[key] = (m, ip)
        return cache[key]

    def section_angle(self, x: float | np.ndarray, side: str = "right") -> np.ndarray:
        """beta(x) = collective + pretwist(x) [rad]."""
        return self.collective + self.value("pretwist", x, side)

    def radius(self, x: float | np.ndarray) -> np.ndarray:
        """Distance from the rotation axis [m]."""
        return self.hub_offset + np.asarray(x, dtype=float)

    # -- centrifugal tension -------------------------------------------------------
    def _centrifugal_cumulative(self):
        """C[k] = integral from 0 to stations[k] of m(s) (RS + s) ds (exact, cubic)."""
        st = self.stations
        k = np.arange(st.size - 1)
        return np.concatenate([[0.0], np.cumsum(self._piece_integral(k, st[:-1], st[1:]))])

    def _piece_integral(self, k, a, b):
        """Integral of m(s)(RS+s) over [a, b] inside table intervals ``k`` (exact; arrays)."""
        st, m, rs = self.stations, self.mass, self.hub_offset
        k = np.asarray(k)
        dx = st[k + 1] - st[k]
        step = dx == 0.0
        slope = np.where(step, 0.0, (m[k + 1] - m[k]) / np.where(step, 1.0, dx))
        # m(s) = m_k + slope (s - s_k);  integrand = m(s) (rs + s)
        c0 = m[k] - slope * st[k]

        def f(s):
            return c0 * (rs * s + 0.5 * s * s) + slope * (0.5 * rs * s * s + s**3 / 3.0)

        return np.where(step, 0.0, f(np.asarray(b, dtype=float)) - f(np.asarray(a, dtype=float)))

    def centrifugal_integral(self, x: float | np.ndarray) -> np.ndarray:
        """Integral from x to the tip of m(s)(RS + s) ds [kg m] (eq. 18 divided by Omega^2)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        k = self.interval_index(x, "right")
        inner = self._cum[k] + self._piece_integral(k, self.stations[k], x)
        return self._cum[-1] - inner

    @property
    def total_mass(self) -> float:
        st, m = self.stations, self.mass
        return float(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(st)))
