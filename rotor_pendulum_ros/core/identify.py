"""Virtual sensing: the harmonic airload from measured root loads, and what follows from it.

The forced response is linear in the load: the five root-load phasors R (paper sign
convention, ``response.ROOT_LOADS``) of a harmonic load f = (q, l_y, l_z) at one station
are R = H f, H (5 x 3) the root loads of unit q, l_y and l_z through the same transfer
solution (``response.forced_response``, no second model).  From any subset of measured
R with standard deviations sigma (of the real and of the imaginary part, independent),
the unknown components of f follow by weighted least squares on the real form

    [Re R; Im R] = [[Re H, -Im H], [Im H, Re H]] [Re f; Im f],

with covariance (J^T W J)^-1, W = diag(1/sigma^2), and the residual's chi-square with
2 n_measured - 2 n_unknown degrees of freedom: its p-value tests the model (a detuned or
stuck absorber makes the measurements inconsistent with it).  ``consistent`` is p >= 0.01.
A measured set that cannot determine the unknowns (fewer equations, or a weighted J whose
condition number exceeds 1e10) is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .errors import ConfigError
from .loads import LoadCase, PointLoad
from .response import ROOT_LOADS, forced_response

UNKNOWNS = ("q", "l_y", "l_z")
#: p-value below which the measurements are inconsistent with the model
CONSISTENCY_P = 0.01
#: largest condition number of the weighted problem taken as identifiable
MAX_CONDITION = 1e10


@dataclass
class Identification:
    """The identified load and its consequences.

    estimate: {unknown: complex}; std: {unknown: (s_re, s_im)}; covariance: (2n, 2n) over
    (Re, Im) of each unknown in ``unknowns`` order; chi2, dof, p_value, consistent;
    condition: of the weighted least-squares matrix; predicted: {"root_loads": {load:
    complex}, "pendulum_angles": {absorber: {angle: complex}}}.
    """

    unknowns: tuple
    estimate: dict
    std: dict
    covariance: np.ndarray
    chi2: float
    dof: int
    p_value: float
    consistent: bool
    condition: float
    predicted: dict
    residuals: dict = field(default_factory=dict)

    def as_dict(self):
        def pair(v):
            return [float(np.real(v)), float(np.imag(v))]

        pred = {
            "root_loads": {k: pair(v) for k, v in self.predicted["root_loads"].items()},
            "pendulum_angles": {
                a: {n: pair(v) for n, v in d.items()}
                for a, d in self.predicted["pendulum_angles"].items()
            },
        }
        if "hub" in self.predicted:
            pred["hub"] = self.predicted["hub"]
        return {
            "unknowns": list(self.unknowns),
            "estimate": {k: pair(v) for k, v in self.estimate.items()},
            "std": {k: [float(a), float(b)] for k, (a, b) in self.std.items()},
            "covariance": self.covariance.tolist(),
            "chi2": float(self.chi2),
            "dof": int(self.dof),
            "p_value": float(self.p_value),
            "consistent": bool(self.consistent),
            "condition": float(self.condition),
            "residuals": {k: pair(v) for k, v in self.residuals.items()},
            "predicted": pred,
        }


def unit_responses(system, omega, station):
    """(H, angles): H (5, 3) complex root loads of unit q, l_y, l_z at ``station`` at the
    excitation ``omega`` [rad/s] (``system`` built with ``station`` among its stations);
    angles {absorber: {angle: (3,) complex}} the pendulum angles of the same unit loads."""
    span = system.blade.span
    H = np.zeros((5, 3), dtype=complex)
    angles = {}
    for j, name in enumerate(UNKNOWNS):
        r = forced_response(
            system, LoadCase([PointLoad(station, span=span, **{name: 1.0})]), [omega]
        )
        H[:, j] = r.root_vector()[0]
        for a, d in r.pendulum_angles.items():
            for n, v in d.items():
                angles.setdefault(a, {}).setdefault(n, np.zeros(3, complex))[j] = v[0]
    return H, angles


def chi2_sf(x, dof):
    """P(X > x) for X chi-square with ``dof`` (a positive integer) degrees of freedom: the
    regularised upper incomplete gamma function Q(dof/2, x/2) by its finite sums
    (Abramowitz and Stegun 26.4.4-26.4.5): e^{-x/2} sum_{i<k} (x/2)^i / i! for dof = 2k,
    and erfc(sqrt(x/2)) + sqrt(2x/pi) e^{-x/2} sum_{i<k} x^i / (1 3 ... (2i+1)) for dof =
    2k + 1.  Exact for the few degrees of freedom an identification has (2 x root loads -
    2 x unknowns, at most 10), without importing scipy.stats (half a second the node's
    sensing thread would spend holding the interpreter at its first identification)."""
    dof = int(dof)
    if dof < 1:
        raise ValueError(f"dof must be a positive integer, not {dof}")
    x = float(x)
    if x <= 0.0:
        return 1.0
    if not math.isfinite(x):
        return 0.0
    h = 0.5 * x
    if dof % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, dof // 2):
            term *= h / i
            total += term
        return min(1.0, math.exp(-h) * total)
    term, total = math.sqrt(x), math.sqrt(x)
    for i in range(1, (dof - 1) // 2):
        term *= x / (2 * i + 1)
        total += term
    tail = math.sqrt(2.0 / math.pi) * math.exp(-h) * total if dof > 1 else 0.0
    return min(1.0, math.erfc(math.sqrt(h)) + tail)


def identify(system, omega, measured, sigma, unknowns=UNKNOWNS, station=None, unit=None):
    """Identify the load components ``unknowns`` (a subset of q, l_y, l_z; the others
    zero) at ``station`` (default the tip) from ``measured`` root loads {load: complex}
    with standard deviations ``sigma`` {load: s > 0} (of each of the real and imaginary
    parts) at the excitation ``omega``.  ``unit``: (H, angles) of :func:`unit_responses`,
    if already computed.  Returns an :class:`Identification`; ConfigError when the
    measurements cannot determine the unknowns or an input breaks its rule."""
    unknowns = tuple(unknowns)
    bad = [u for u in unknowns if u not in UNKNOWNS]
    if not unknowns or bad or len(set(unknowns)) != len(unknowns):
        raise ConfigError(
            "unknowns", list(unknowns), "must be distinct names among q, l_y, l_z"
        )
    names = [k for k in ROOT_LOADS if k in measured]
    extra = sorted(set(measured) - set(ROOT_LOADS))
    if extra:
        raise ConfigError(
            "root_loads", extra, f"are not root loads (one of {', '.join(ROOT_LOADS)})"
        )
    for k in names:
        v = complex(measured[k])
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            raise ConfigError(f"root_loads.{k}", measured[k], "must be finite")
        s = sigma.get(k) if sigma else None
        if (
            s is None
            or isinstance(s, bool)
            or not isinstance(s, (int, float))
            or not math.isfinite(s)
            or s <= 0.0
        ):
            raise ConfigError(f"sigma.{k}", s, "must be a finite standard deviation > 0")
    n_eq, n_un = 2 * len(names), 2 * len(unknowns)
    if n_eq < n_un:
        raise ConfigError(
            "root_loads",
            names,
            f"{len(names)} measured root load(s) cannot determine {len(unknowns)} complex "
            f"unknown(s) ({', '.join(unknowns)}): measure at least {len(unknowns)}",
        )
    station = system.blade.span if station is None else float(station)
    H, angles = unit if unit is not None else unit_responses(system, omega, station)
    cols = [UNKNOWNS.index(u) for u in unknowns]
    rows = [ROOT_LOADS.index(k) for k in names]
    Hs = H[np.ix_(rows, cols)]
    J = np.block([[Hs.real, -Hs.imag], [Hs.imag, Hs.real]])
    y = np.concatenate(
        [[complex(measured[k]).real for k in names], [complex(measured[k]).imag for k in names]]
    )
    w = 1.0 / np.concatenate([[float(sigma[k]) for k in names]] * 2)
    Jw, yw = J * w[:, None], y * w
    cond = float(np.linalg.cond(Jw))
    if not math.isfinite(cond) or cond > MAX_CONDITION:
        raise ConfigError(
            "root_loads",
            names,
            f"cannot determine {', '.join(unknowns)} at station {station:g} m: the weighted "
            f"problem's condition number is {cond:.3g} (> {MAX_CONDITION:g}); measure other "
            "root loads or identify fewer unknowns",
        )
    x, *_ = np.linalg.lstsq(Jw, yw, rcond=None)
    cov = np.linalg.inv(Jw.T @ Jw)
    r = yw - Jw @ x
    chi2 = float(r @ r)
    dof = n_eq - n_un
    p = chi2_sf(chi2, dof) if dof > 0 else 1.0
    k = len(unknowns)
    est = {u: complex(x[i], x[k + i]) for i, u in enumerate(unknowns)}
    std = {u: (math.sqrt(cov[i, i]), math.sqrt(cov[k + i, k + i])) for i, u in enumerate(unknowns)}
    perm = [v for i in range(k) for v in (i, k + i)]  # (Re u1, Im u1, Re u2, Im u2, ...)
    cov_pairs = cov[np.ix_(perm, perm)]
    f = np.zeros(3, complex)
    for i, c in enumerate(cols):
        f[c] = est[unknowns[i]]
    R = H @ f
    fit = Hs @ np.array([est[u] for u in unknowns])
    return Identification(
        unknowns=unknowns,
        estimate=est,
        std=std,
        covariance=cov_pairs,
        chi2=chi2,
        dof=dof,
        p_value=p,
        consistent=p >= CONSISTENCY_P,
        condition=cond,
        predicted={
            "root_loads": {name: complex(R[i]) for i, name in enumerate(ROOT_LOADS)},
            "pendulum_angles": {
                a: {n: complex(v @ f) for n, v in d.items()} for a, d in angles.items()
            },
        },
        residuals={nm: complex(measured[nm]) - complex(fit[i]) for i, nm in enumerate(names)},
    )
