"""Harmonic loads on the blade (eqs. 23-27): concentrated and distributed.

Amplitudes are complex (in phase + i quadrature) at the excitation frequency.  The load
vector {f} of eq. (23) has f6 = -q, f9 = l_y, f10 = l_z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import ConfigError


def _check_amplitude(key, value):
    c = complex(value)
    if not (math.isfinite(c.real) and math.isfinite(c.imag)):
        raise ConfigError(key, value, "must be finite")
    return c


@dataclass(frozen=True)
class PointLoad:
    """
    A concentrated harmonic load at station x_f (eq. 25).

    q: twisting moment [N m]; l_y: in-plane force [N]; l_z: out-of-plane force [N];
    harmonic: its order N (omega = N Omega), None for the config's excitation.
    """

    station: float
    q: complex = 0.0
    l_y: complex = 0.0
    l_z: complex = 0.0
    name: str = "load"
    span: float | None = None
    harmonic: int | None = None

    def __post_init__(self):
        key = f"loads.{self.name}"
        st = self.station
        if (
            isinstance(st, bool)
            or not isinstance(st, (int, float, np.floating))
            or not math.isfinite(st)
        ):
            raise ConfigError(f"{key}.station", st, "must be a finite number")
        if st < 0.0 or (self.span is not None and st > self.span * (1 + 1e-12)):
            raise ConfigError(
                f"{key}.station", st, f"must lie on the blade, 0 <= x <= {self.span} m"
            )
        object.__setattr__(self, "station", float(st))
        for c in ("q", "l_y", "l_z"):
            object.__setattr__(self, c, _check_amplitude(f"{key}.{c}", getattr(self, c)))

    def vector(self) -> np.ndarray:
        """Return the jump {f} of eq. (25): f6 = -q, f9 = l_y, f10 = l_z."""
        f = np.zeros(10, dtype=complex)
        f[5], f[8], f[9] = -self.q, self.l_y, self.l_z
        return f


@dataclass(frozen=True)
class DistributedLoad:
    """
    A distributed harmonic load table (eq. 24), piecewise linear between stations.

    q [N m/m], l_y [N/m], l_z [N/m] are complex arrays over ``stations``.
    """

    stations: np.ndarray
    q: np.ndarray
    l_y: np.ndarray
    l_z: np.ndarray
    name: str = "distributed"
    span: float | None = None
    harmonic: int | None = None

    def __post_init__(self):
        key = f"loads.{self.name}"
        st = np.asarray(self.stations, dtype=float).ravel()
        if st.size == 0:
            raise ConfigError(f"{key}.stations", [], "must not be empty")
        if st.size < 2:
            raise ConfigError(f"{key}.stations", st.tolist(), "needs at least two stations")
        if not np.all(np.isfinite(st)):
            raise ConfigError(f"{key}.stations", st.tolist(), "must be finite")
        if np.any(np.diff(st) < 0):
            raise ConfigError(f"{key}.stations", st.tolist(), "must be non-decreasing")
        if st[0] < 0.0 or (self.span is not None and st[-1] > self.span * (1 + 1e-12)):
            raise ConfigError(
                f"{key}.stations", st.tolist(), f"must lie on the blade, 0 <= x <= {self.span} m"
            )
        object.__setattr__(self, "stations", st)
        for c in ("q", "l_y", "l_z"):
            arr = np.asarray(getattr(self, c), dtype=complex).ravel()
            if arr.shape != st.shape:
                raise ConfigError(
                    f"{key}.{c}", arr.tolist(), f"needs one value per station ({st.size})"
                )
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"{key}.{c}", arr.tolist(), "must be finite")
            object.__setattr__(self, c, arr)

    def density(self, x: float | np.ndarray) -> np.ndarray:
        """Load vector density {f(x)} (n, 10) at points x (zero outside the table)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.zeros((x.size, 10), dtype=complex)
        inside = (x >= self.stations[0]) & (x <= self.stations[-1])
        for idx, c, sign in ((5, "q", -1.0), (8, "l_y", 1.0), (9, "l_z", 1.0)):
            vals = getattr(self, c)
            re = np.interp(x, self.stations, vals.real)
            im = np.interp(x, self.stations, vals.imag)
            out[:, idx] = np.where(inside, sign * (re + 1j * im), 0.0)
        return out


@dataclass
class LoadCase:
    """All harmonic loads acting together (superposed)."""

    point: list = field(default_factory=list)
    distributed: list = field(default_factory=list)

    @property
    def empty(self) -> bool:
        return not self.point and not self.distributed

    def orders(self, default: int) -> list:
        """Return the harmonic orders of the loads, sorted (``default`` for loads without one)."""
        return sorted({_order(ld, default) for ld in self.point + self.distributed})

    def of_order(self, order: int, default: int) -> LoadCase:
        """Return the loads of harmonic ``order`` (``default`` for loads without one)."""

        def pick(lst):
            return [ld for ld in lst if _order(ld, default) == order]

        return LoadCase(pick(self.point), pick(self.distributed))

    def stations(self) -> list:
        out = [p.station for p in self.point]
        for d in self.distributed:
            out.extend(d.stations.tolist())
        return out


def _order(load, default):
    return default if load.harmonic is None else load.harmonic
