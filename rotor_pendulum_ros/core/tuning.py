"""Absorber tuning: station, length and mass that minimise the root forces.

The paper tuned its pendulums by hand ("by comparing the results obtained by varying the
pendulum parameters: spanwise location, length and mass").  Here the objective is the
weighted norm of the five root forces at the excitation frequency, each relative to the
blade without the absorber,

    J = sqrt( sum_k w_k |F_k / F_k,bare|^2 / sum_k w_k ),    J(bare blade) = 1,

or, with ``objective="hub"``, the same norm of the fixed-frame hub loads of ``rotor.blades``
blades (``core.hub``: every force and moment component of every order p N_b the loads
reach, each relative to the bare blades' -- what the absorbers exist to reduce);
minimised within bounds by scipy's bounded Powell method from several starts (a scrambled
Sobol sample plus the design in the config, so the result is never worse than the
config's design).  The objective has sharp ridges where a natural frequency crosses the
excitation, hence the multiple starts.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import time

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from .errors import ConfigError, RotorPendulumError
from .model import BladeSystem
from .response import forced_response

PARAMS = ("station", "length", "mass")


@dataclass
class TuningResult:
    absorber: object  # tuned Absorber
    initial_absorber: object  # the config's design
    frequency: float  # excitation [rad/s]
    rotor_speed: float
    objective: float  # J at the optimum
    initial_objective: float  # J of the config's design
    bare: np.ndarray  # root forces without the absorber (5 complex)
    initial: np.ndarray  # root forces of the config's design
    tuned: np.ndarray  # root forces of the tuned design
    pendulum_frequencies: tuple  # (omega_p1, omega_p2) of the tuned design
    evaluations: int
    seconds: float
    bounds: dict
    objective_kind: str = "root"  # "root" or "hub"
    hub: dict = None  # objective "hub": {"orders", "bare", "initial", "tuned"} components

    @property
    def reductions(self):
        """Per-component reduction 1 - |F_tuned| / |F_bare| (m_x, m_z, m_y, v_y, v_z)."""
        return 1.0 - np.abs(self.tuned) / np.where(np.abs(self.bare) > 0, np.abs(self.bare), 1.0)

    @property
    def detuning(self):
        """omega - omega_p1 and omega - omega_p2 at the optimum [rad/s] (None if absent)."""
        return tuple(None if p is None else self.frequency - p for p in self.pendulum_frequencies)


def _check_bounds(key, lo_hi, lower_limit, upper_limit):
    lo, hi = lo_hi
    for v in (lo, hi):
        if not math.isfinite(v):
            raise ConfigError(key, f"{lo}:{hi}", "bounds must be finite")
    if lo > hi:
        raise ConfigError(key, f"{lo}:{hi}", "bounds are inverted: MIN must be <= MAX")
    if lo < lower_limit[0] or (lower_limit[1] and lo == lower_limit[0]):
        op = ">" if lower_limit[1] else ">="
        raise ConfigError(key, f"{lo}:{hi}", f"MIN must be {op} {lower_limit[0]}")
    if upper_limit is not None and hi > upper_limit:
        raise ConfigError(key, f"{lo}:{hi}", f"MAX must be <= {upper_limit}")
    return float(lo), float(hi)


def tune_absorber(
    config,
    name,
    station=None,
    length=None,
    mass=None,
    weights=None,
    starts=8,
    seed=1,
    rotor_speed=None,
    frequency=None,
    max_evaluations=400,
    objective="root",
):
    """Tune absorber ``name`` of ``config`` for its load case (see module docstring).

    ``station``, ``length``, ``mass`` are (min, max) bounds; a parameter without bounds
    keeps its value.  ``objective``: "root" (the five root forces at the excitation) or
    "hub" (the hub loads of ``config.blades`` blades from the loads of every order).
    Returns a :class:`TuningResult`.
    """
    if objective not in ("root", "hub"):
        raise ConfigError("objective", objective, "must be root or hub")
    kind = objective  # (the name is the optimiser's function below)
    t0 = time.perf_counter()
    names = [a.name for a in config.absorbers]
    if name not in names:
        raise ConfigError(
            "absorber", name, f"is not an absorber of the config ({', '.join(names) or 'none'})"
        )
    if config.loads.empty:
        raise ConfigError("loads.names", [], "tuning needs a load case")
    idx = names.index(name)
    ab0 = config.absorbers[idx]
    span = config.blade.span
    bounds = {}
    if station is not None:
        bounds["station"] = _check_bounds("station", station, (0.0, True), span)
    if length is not None:
        if ab0.kind == "mass":
            raise ConfigError(
                "length", f"{length[0]}:{length[1]}", "a concentrated mass has no length"
            )
        bounds["length"] = _check_bounds("length", length, (0.0, True), None)
    if mass is not None:
        bounds["mass"] = _check_bounds("mass", mass, (0.0, False), None)
    if not bounds:
        raise ConfigError(
            "station/length/mass", None, "give bounds for at least one parameter"
        )
    W = config.rotor_speed if rotor_speed is None else rotor_speed
    w = config.excitation_frequency(W) if frequency is None else frequency
    others = [a for k, a in enumerate(config.absorbers) if k != idx]
    cuts = config.loads.stations()
    top = max(config.max_frequency, 1.05 * w)
    wts = np.ones(5) if weights is None else np.asarray(weights, dtype=float)

    def roots_for(absorbers):
        s = BladeSystem(config.blade, absorbers, W, top, extra_stations=cuts)
        return forced_response(s, config.loads, [w]).root_vector()[0]

    def hub_for(absorbers):
        """The hub components (6 per reached order: force x, y, z, moment x, y, z)."""
        from .hub import hub_harmonics

        s = BladeSystem(config.blade, absorbers, W, top_hub, extra_stations=cuts)
        roots = {}
        for k in orders:
            r = forced_response(s, config.loads.of_order(k, config.harmonic), [k * W])
            roots[k] = {n: complex(v[0]) for n, v in r.root_loads.items()}
        harm = hub_harmonics(roots, config.blades, config.blade.hub_offset, W)
        vec = [np.concatenate([h.force, h.moment]) for h in harm]
        return [h.order for h in harm], np.concatenate(vec) if vec else np.zeros(0, complex)

    if kind == "hub":
        if config.frequency > 0.0:
            raise ConfigError(
                "excitation.frequency", config.frequency,
                "the hub objective needs harmonic loads (excitation.frequency = 0)",
            )
        orders = config.loads.orders(config.harmonic)
        top_hub = max(config.max_frequency, 1.05 * max(orders) * W)
        hub_orders, hub_bare = hub_for(others)
        if not hub_orders:
            raise ConfigError(
                "rotor.blades", config.blades,
                f"no load order ({orders}) is within one of a multiple of the blade count: "
                "nothing reaches the hub",
            )
        vector_for = lambda absorbers: hub_for(absorbers)[1]  # noqa: E731
        bare_vec = hub_bare
    else:
        vector_for = roots_for
        bare_vec = None

    bare = roots_for(others)
    if bare_vec is None:
        bare_vec = bare
    mag = np.abs(bare_vec)
    floor = 1e-12 * float(mag.max()) if mag.size and mag.max() > 0 else 1.0
    ref = np.where(mag > floor, mag, max(floor, 1e-300))
    if kind == "hub":  # components the bare rotor does not load (by symmetry) do not count
        wts = (mag > floor).astype(float)

    def J(F):
        return float(np.sqrt(np.sum(wts * np.abs(F / ref) ** 2) / np.sum(wts)))

    keys = list(bounds)
    lo = np.array([bounds[k][0] for k in keys])
    hi = np.array([bounds[k][1] for k in keys])
    span_b = np.where(hi > lo, hi - lo, 1.0)
    count = [0]
    best = {"J": math.inf, "x": None}

    def design(u):
        vals = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        return replace(ab0, **{k: float(v) for k, v in zip(keys, vals)})

    def objective(u):
        count[0] += 1
        try:
            F = vector_for(others[:idx] + [design(u)] + others[idx:])
            val = J(F)
        except RotorPendulumError:
            val = 1e6  # exactly at a natural frequency: unbounded
        if not math.isfinite(val):
            val = 1e6
        if val < best["J"]:
            best.update(J=val, x=np.array(u, dtype=float))
        return val

    initial = roots_for(config.absorbers)
    initial_vec = vector_for(config.absorbers)
    J0 = J(initial_vec)
    u0 = np.clip((np.array([getattr(ab0, k) for k in keys]) - lo) / span_b, 0.0, 1.0)
    sample = qmc.Sobol(d=len(keys), scramble=True, seed=seed).random(max(1, starts))
    starts_u = [u0] + [row for row in sample]
    per_start = max(20, max_evaluations // len(starts_u))
    values = [objective(u) for u in starts_u]
    for k in np.argsort(values)[: max(2, starts // 2 + 1)]:
        minimize(
            objective,
            starts_u[k],
            method="Powell",
            bounds=[(0.0, 1.0)] * len(keys),
            options={"maxfev": per_start, "xtol": 1e-4, "ftol": 1e-6},
        )
    tuned_ab = design(best["x"])
    tuned = roots_for(others[:idx] + [tuned_ab] + others[idx:])
    tuned_vec = vector_for(others[:idx] + [tuned_ab] + others[idx:])
    sys_t = BladeSystem(
        config.blade, others[:idx] + [tuned_ab] + others[idx:], W, top, extra_stations=cuts
    )
    pf = sys_t.absorbers[idx].pendulum_frequencies
    return TuningResult(
        absorber=tuned_ab,
        initial_absorber=ab0,
        frequency=float(w),
        rotor_speed=float(W),
        objective=J(tuned_vec),
        initial_objective=J0,
        bare=bare,
        initial=initial,
        tuned=tuned,
        pendulum_frequencies=pf,
        evaluations=count[0],
        seconds=time.perf_counter() - t0,
        bounds=bounds,
        objective_kind=kind,
        hub=(
            {"orders": hub_orders, "bare": bare_vec, "initial": initial_vec, "tuned": tuned_vec}
            if kind == "hub"
            else None
        ),
    )
