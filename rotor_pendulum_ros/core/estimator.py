"""The estimator behind the ROS node and the bag replay (no ROS here).

It holds a validated configuration plus the node's run-time settings, keeps the blade
model of the last rotor speed, and turns (rotor speed, harmonic load) into root loads,
pendulum deflections and a status.  The node and ``replay`` call the same methods, so
given the same inputs they publish the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import collections
import itertools
import math

import numpy as np
from typing import Callable

from .rotor import RotorConfig
from .settings import Settings
from .errors import ConfigError, InputError
from .loads import LoadCase, PointLoad
from .family import SpeedFamily
from .model import BladeSystem, BudgetError
from .modes import (
    PREDICT_POINTS, ModalResult, band_of, modal_analysis, nearest_modes, predict_roots,
)
from .interpolant import PiecewiseChebyshev
from .response import ROOT_LOADS, constrained_at, root_loads_of

OK, WARN, ERROR = 0, 1, 2
_LAST = object()  # status(): "the estimator's last modal result"
#: ... and of building a rung's rotor-speed interpolant (about 1,500 march points).
SWEEP_SAMPLES, SWEEP_WORK_BUDGET = 1500, 1_500_000
#: Chebyshev points per piece, geometric cuts and acceptance tolerance of the rotor-speed
#: interpolant.  The march's outputs are smooth (not entire) in Omega and carry the
#: factorisations' round-off of ~1e-11 relative in their small entries, so 1e-10.
SWEEP_DEGREE, SWEEP_OCTAVES, SWEEP_TOL = 16, 6, 1e-10
#: natural-frequency analyses of a rung before its speed family is built (core.family)
FAMILY_AFTER = 2
_TOKENS = itertools.count(1)


class ModalSchedule:
    """When the natural frequencies are recomputed (the node's rule, replayed the same):
    when Omega has moved by more than ``tolerance`` from the last computation, or, once
    Omega has stayed within a tenth of the tolerance for ``hold`` seconds, at the held
    speed if that is more than a tenth of the tolerance from the last computation (so that
    a run-up stopping between two recomputations is not left with the frequencies of a
    speed it has left, and a speed held with jitter is computed once).  Times are the
    rotor-speed stamps [ns].

    A tachometer's noise is not a change of speed: the tolerance is at least NOISE_SIGMAS
    times the noise's standard deviation, estimated from the second differences of the
    last NOISE_WINDOW speeds (median |d2 W| x 1.4826 / sqrt 6: zero for a run-up however
    fast, whose second differences are its acceleration times dt^2; until eight are known,
    the tolerance alone).  Noise of 1 rad/s at 1 kHz against a tolerance of 0.5: 6 to 9 of
    2,000 readings are due (by the tolerance alone, 72 % of them)."""

    NOISE_SIGMAS = 6.0
    NOISE_WINDOW = 64

    def __init__(self, tolerance, hold):
        self.tolerance = float(tolerance)
        self.hold_ns = int(round(float(hold) * 1e9))
        self.last = None  # speed of the last computation
        self._ref = None  # (speed, stamp) where the current hold began
        self._recent = collections.deque(maxlen=3)  # the last three speeds
        # |second differences| of the last NOISE_WINDOW speeds
        self._curvature = collections.deque(maxlen=self.NOISE_WINDOW)

    def noise(self):
        """The speed's noise, one standard deviation [rad/s] (0 before 8 samples)."""
        if len(self._curvature) < 8:
            return 0.0
        return float(np.median(self._curvature)) * 1.4826 / math.sqrt(6.0)

    def _observe(self, W):
        r = self._recent
        r.append(W)
        if len(r) == 3:
            self._curvature.append(abs(r[2] - 2.0 * r[1] + r[0]))

    def due(self, W, stamp_ns):
        W, t = float(W), int(stamp_ns)
        self._observe(W)
        if self.last is None:
            return True
        tol = self.tolerance
        if abs(W - self.last) > tol:
            tol = max(tol, self.NOISE_SIGMAS * self.noise())
            if abs(W - self.last) > tol:
                return True
        if not math.isfinite(tol):  # an infinite tolerance: once, never again
            return False
        if self._ref is None or abs(W - self._ref[0]) > 0.1 * tol or t < self._ref[1]:
            self._ref = (W, t)
            return False
        # held long enough, and somewhere else than the last computation (beyond the hold
        # band): a speed held with jitter below it is computed once, not at every hold
        if t - self._ref[1] < self.hold_ns:
            return False
        tol = max(tol, self.NOISE_SIGMAS * self.noise())
        return abs(W - self.last) > 0.1 * tol

    def done(self, W, stamp_ns):
        self.last = float(W)
        self._ref = (float(W), int(stamp_ns))


@dataclass
class Estimate:
    """One estimate: what the node publishes for one set of inputs."""

    rotor_speed: float
    frequency: float
    root_loads: dict  # name -> complex (paper sign convention)
    pendulum_angles: dict  # absorber -> {angle: complex} [rad]; all pendulums
    constrained: bool
    level: int
    message: str
    values: dict = field(default_factory=dict)


@dataclass
class BatchEstimate:
    """
    Estimates of many inputs at once (replay): arrays over the n inputs.

    ``valid`` is False where there is no excitation (Omega = 0 with a harmonic one); the
    other fields are NaN there.
    """

    rotor_speed: np.ndarray  # (n,) [rad/s]
    frequency: np.ndarray  # (n,) excitation [rad/s]
    root_loads: dict  # name -> (n,) complex (paper sign convention)
    pendulum_angles: dict  # absorber -> {angle: (n,) complex} [rad]
    constrained: np.ndarray  # (n,) bool: at an uncoupled pendulum frequency (eq. 29)
    valid: np.ndarray  # (n,) bool


@dataclass
class BatchOrdersEstimate:
    """Estimates of many inputs for every served order, and the hub loads they give."""

    by_order: dict  # order (None: a fixed excitation frequency) -> BatchEstimate
    hub: list  # [core.hub.HubHarmonic] with (3, n) arrays


@dataclass
class OrdersEstimate:
    """Estimates of every served order at one rotor speed and the hub loads they give."""

    by_order: dict  # order (None: a fixed excitation frequency) -> Estimate
    hub: list  # [core.hub.HubHarmonic]
    level: int
    message: str
    values: dict = field(default_factory=dict)

    @property
    def principal(self) -> Estimate:
        return next(iter(self.by_order.values()))


def _pendulum_angles(system, u):
    """{absorber: {theta1, theta2}} of solutions ``u`` (..., n_unknowns): each free angle's
    column of ``system`` (the absorbers are the same in every model of an estimator), zero
    for an angle the pendulum does not have (a simple pendulum's theta1)."""
    angles = {}
    for j, ab in enumerate(system.absorbers):
        if ab.kind == "mass":
            continue
        names = dict(zip(ab.absorber.angles, system.angle_columns[j]))
        angles[ab.name] = {
            n: (u[..., names[n]] if n in names else np.zeros(u.shape[:-1], complex))
            for n in ("theta1", "theta2")
        }
    return angles


def default_max_rotor_speed(config):
    """Twice the configured rotor speed (at least 10 rad/s): beyond it a message is
    taken for a fault (a rotor does not run at twice its speed)."""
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
        #: unique in this process: names this (config, settings) to a worker's cache
        self.token = next(_TOKENS)
        self.settings = (
            settings
            or Settings(
                default_load_station(config), max_rotor_speed=default_max_rotor_speed(config)
            )
        ).validate(config.blade.span)
        if self.settings.orders and config.frequency > 0.0:
            raise ConfigError(
                "harmonic_orders",
                list(self.settings.orders),
                "needs a harmonic excitation (excitation.frequency = 0): a fixed frequency "
                "has no orders",
            )
        if config.harmonic in self.settings.orders:
            raise ConfigError(
                "harmonic_orders",
                list(self.settings.orders),
                f"must not hold excitation.harmonic ({config.harmonic}): that order's load is "
                "on harmonic_load",
            )
        self._orders = {}
        self._systems = {}
        self._families = {}
        self._modal_calls = {}
        self._sweeps = {}
        self._unit_cases = None
        self.modal: ModalResult | None = None
        self._modal_speed = None
        self._modal_history = []
        self.check_budget()
        for k in self.orders[1:]:  # each order's budget checked now, its models on first use
            self.at_order(k)

    # -- construction ------------------------------------------------------------------
    def check_budget(self) -> None:
        """
        Refuse a configuration whose models exceed the work budget, before any work.

        Segment counts only, not the models (a fraction of a millisecond each): every rung model up
        to ``max_rotor_speed`` (its segments times the interpolant's samples; a BudgetError names
        the excitation), and the natural frequencies' model at ``max_rotor_speed`` (segments times
        the counted search's samples).
        """
        from .model import BudgetError, damping_height
        from .modes import check_modal_work

        cfg = self.config
        key = "excitation.frequency" if cfg.frequency > 0.0 else "excitation.harmonic"
        base = 1.1 * max(cfg.rotor_speed, 1.0)
        for rung in range(int(self.rungs(self.settings.max_rotor_speed)[0]) + 1):
            W = base * 2.0**rung
            n = BladeSystem.count_segments(
                cfg.blade,
                cfg.absorbers,
                W,
                1.0,
                extra_stations=[self.settings.harmonic_load_station],
                excitation=self.excitation_line(),
                budget_key=key,
            )
            if n * SWEEP_SAMPLES > SWEEP_WORK_BUDGET:
                raise BudgetError(
                    key,
                    getattr(cfg, key.split(".")[1]),
                    f"the estimate's model up to Omega = {W:g} rad/s needs {n} segments, "
                    f"{n * SWEEP_SAMPLES:.3g} segment evaluations to interpolate; the work "
                    "budget is "
                    f"{SWEEP_WORK_BUDGET:.3g}",
                )
        n = BladeSystem.count_segments(
            cfg.blade,
            cfg.absorbers,
            self.settings.max_rotor_speed,
            cfg.max_frequency,
            budget_key="max_frequency",
        )
        check_modal_work(
            n,
            None,
            cfg.max_frequency,
            5 + sum(len(a.angles) for a in cfg.absorbers),
            rotor_speed=self.settings.max_rotor_speed,
            delta=damping_height(cfg.blade, cfg.absorbers, cfg.max_frequency),
        )

    def schedule(self) -> ModalSchedule:
        """Return a fresh :class:`ModalSchedule` with this estimator's tolerance and hold."""
        return ModalSchedule(self.settings.frequency_tolerance, self.settings.modes_hold)

    def check_speed(self, value: float) -> float:
        """Check a rotor speed from a message: finite, >= 0 and <= max_rotor_speed."""
        W = check_rotor_speed(value)
        if W > self.settings.max_rotor_speed:
            raise InputError(
                "rotor_speed",
                W,
                f"exceeds max_rotor_speed ({self.settings.max_rotor_speed:g} rad/s)",
            )
        return W

    def excitation_frequency(self, rotor_speed: float) -> float:
        return self.config.excitation_frequency(rotor_speed)

    def excitation_line(self) -> tuple:
        """Return (a, b) of omega^2 = a + b Omega^2 for the configured excitation."""
        cfg = self.config
        if cfg.frequency > 0.0:
            return (cfg.frequency**2, 0.0)
        return (0.0, float(cfg.harmonic) ** 2)

    def rungs(self, rotor_speeds: float | np.ndarray) -> np.ndarray:
        """
        Rung of the design-speed ladder for each rotor speed.

        0 up to 1.1 x the config's speed, then L for (1.1 x 2^(L-1), 1.1 x 2^L] x the config's
        speed.
        """
        W = np.atleast_1d(np.asarray(rotor_speeds, dtype=float))
        base = 1.1 * max(self.config.rotor_speed, 1.0)
        with np.errstate(divide="ignore"):
            r = np.ceil(np.log2(np.maximum(W, 1e-300) / base))
        return np.where(W <= base, 0, r).astype(int)

    def system(self, rotor_speed: float) -> BladeSystem:
        """
        Return the blade model for ``rotor_speed``.

        One model serves every speed up to its design speed, swept over Omega with the excitation
        tied to it (``BladeSystem(excitation=...)``). Design speeds are 1.1 x the config's speed
        times a power of two, a function of the speed alone, so that the node and replay use the
        same model for the same input whatever came before.
        """
        return self._model(int(self.rungs(rotor_speed)[0]))

    def _model(self, rung):
        """The model of rung ``rung`` (see :meth:`system`)."""
        if rung not in self._systems:
            base = 1.1 * max(self.config.rotor_speed, 1.0)
            key = "excitation.frequency" if self.config.frequency > 0.0 else "excitation.harmonic"
            self._systems[rung] = BladeSystem(
                self.config.blade,
                self.config.absorbers,
                base * 2.0**rung,
                1.0,
                extra_stations=[self.settings.harmonic_load_station],
                excitation=self.excitation_line(),
                budget_key=key,
            )
        return self._systems[rung]

    # -- several orders and the hub ---------------------------------------------------
    @property
    def orders(self) -> tuple:
        """
        Return the blade orders served.

        ``excitation.harmonic`` first (the principal order: the plain topics), then
        ``harmonic_orders``; () with a fixed ``excitation.frequency`` (no order: the principal
        estimate alone).
        """
        if self.config.frequency > 0.0:
            return ()
        return (int(self.config.harmonic),) + tuple(int(k) for k in self.settings.orders)

    def at_order(self, order: int | None) -> Estimator:
        """
        Return the estimator of blade order ``order`` (this one for the principal order).

        The same blade and settings excited at ``order`` x Omega, its models built on first use.
        """
        if order is None or order == self.config.harmonic:
            return self
        if order not in self._orders:
            from dataclasses import replace

            self._orders[order] = Estimator(
                replace(self.config, harmonic=int(order)), replace(self.settings, orders=())
            )
        return self._orders[order]

    def hub_orders(self) -> list:
        """Fixed-frame orders p N_b (``rotor.blades``) that the served orders reach."""
        from .hub import reached_orders

        return reached_orders(self.orders, self.config.blades) if self.orders else []

    def hub(self, rotor_speed: float | np.ndarray, root_by_order: dict) -> list:
        """
        Hub loads of ``rotor.blades`` blades from root loads of each order.

        ``root_by_order``: {order: {name: complex or array}}; returns [HubHarmonic] (``core.hub``:
        the hub offset's moment arm included).
        """
        from .hub import hub_harmonics

        return hub_harmonics(
            root_by_order, self.config.blades, self.config.blade.hub_offset, rotor_speed
        )

    def estimate_orders(self, rotor_speed: float, loads: dict) -> OrdersEstimate:
        """
        One estimate per served order and the hub loads they give.

        ``loads`` {order: (q, l_y, l_z)} (an order left out carries no load). The level is the
        worst of the orders' (the principal's message unless another order is nearer a mode).
        """
        by_order = {}
        for k in self.orders or (None,):
            load = loads.get(k, (0j, 0j, 0j))
            by_order[k] = self.at_order(k).estimate(rotor_speed, load)
        principal = by_order[self.orders[0] if self.orders else None]
        level, message = principal.level, principal.message
        for k, e in by_order.items():
            if e is principal or k is None:
                continue
            lv, msg, _ = self.status(e.rotor_speed, e.frequency, e.constrained)
            if lv > level:
                level, message = lv, f"order {k}: {msg}"
        hub = (
            self.hub(principal.rotor_speed, {k: e.root_loads for k, e in by_order.items()})
            if self.orders
            else []
        )
        return OrdersEstimate(by_order, hub, level, message, principal.values)

    def estimate_many_orders(self, speeds: np.ndarray, loads: dict) -> BatchOrdersEstimate:
        """Vectorised :meth:`estimate_orders`: ``loads`` {order: (n, 3) complex}."""
        W = np.asarray(speeds, dtype=float)
        out = {}
        for k in self.orders or (None,):
            L = loads.get(k)
            L = np.zeros((W.size, 3), complex) if L is None else L
            out[k] = self.at_order(k).estimate_many(W, L)
        hub = self.hub(W, {k: r.root_loads for k, r in out.items()}) if self.orders else []
        return BatchOrdersEstimate(out, hub)

    # -- estimates ---------------------------------------------------------------------
    def natural_frequencies(
        self,
        rotor_speed: float,
        force: bool = False,
        cancel: Callable[[], None] | None = None,
    ) -> tuple:
        """
        Modal result at ``rotor_speed``.

        Recomputed only when the speed moved by more than ``frequency_tolerance`` (continued from
        the last result when it is near). ``cancel``: a callable raising ``Cancelled`` to give up
        (checked at every march). Returns (result, recomputed).
        """
        W = check_rotor_speed(rotor_speed)
        if (
            not force
            and self.modal is not None
            and self._modal_speed is not None
            and abs(W - self._modal_speed) <= self.settings.frequency_tolerance
        ):
            return self.modal, False
        s = self._modal_model(W, cancel)
        s.cancel = cancel
        hist = [h for h in self._modal_history if abs(W - h[0]) <= 5.0]
        self.modal = modal_analysis(
            s,
            self.config.max_frequency,
            guesses=predict_roots(hist, W, band=band_of(self.config.max_frequency)),
            speed_step=(W - hist[-1][0]) if hist else None,
        )
        entry = (W, self.modal.tracked_roots)
        self._modal_history = (self._modal_history + [entry])[-PREDICT_POINTS:]
        self._modal_speed = W
        return self.modal, True

    def _modal_model(self, W, cancel=None):
        """The modal model at ``W``: from the speed family of W's rung (``core.family``:
        built once, then a model at a new speed costs a small product), or the speed's own
        model where the family cannot serve (its checks failed, or the top speed's model
        exceeds the work budget) and for the first FAMILY_AFTER - 1 analyses of a rung (the
        family costs about ten of them to build)."""
        cfg = self.config
        r = int(self.rungs(W)[0])
        calls = self._modal_calls[r] = self._modal_calls.get(r, 0) + 1
        if calls >= FAMILY_AFTER:  # (a one-off: not worth it)
            self._family(r, cancel)
        fam = self._families.get(r)
        if fam is None:
            return BladeSystem(cfg.blade, cfg.absorbers, W, cfg.max_frequency)
        return fam.at(W)

    def _family(self, r, cancel=None):
        """The speed family of rung ``r`` (built at the first call), None where it cannot
        serve."""
        if r not in self._families:
            cfg = self.config
            top = 1.1 * max(cfg.rotor_speed, 1.0) * 2.0**r
            try:
                fam = SpeedFamily(cfg.blade, cfg.absorbers, top, cfg.max_frequency, cancel)
            except BudgetError:
                fam = None
            self._families[r] = fam if fam is not None and fam.usable else None
        return self._families[r]

    def prepare_modes(self, rotor_speed: float) -> bool:
        """
        Build the speed family of ``rotor_speed``'s rung now (``core.family``).

        So that the natural frequencies of a run-up through the rung do not wait for it
        (built at the rung's second analysis otherwise, about ten analyses' time). Returns
        whether the family serves (False: each speed builds its own model).
        """
        return self._family(int(self.rungs(check_rotor_speed(rotor_speed))[0])) is not None

    def prepare(self, rotor_speed: float) -> Estimator:
        """
        Build what an estimate at ``rotor_speed`` needs (its rung's interpolant) now.

        So that the first estimate there does not pay for it.
        """
        W = check_rotor_speed(rotor_speed)
        for k in self.orders or (None,):
            e = self.at_order(k)
            e.sweep(int(e.rungs(min(W, e.settings.max_rotor_speed))[0]))
        return self

    def unit_cases(self) -> list:
        """Return the three unit load cases (q, l_y, l_z = 1) at the load station (made once)."""
        if self._unit_cases is None:
            st, span = self.settings.harmonic_load_station, self.config.blade.span
            self._unit_cases = [
                LoadCase([PointLoad(st, q=1.0, span=span)]),
                LoadCase([PointLoad(st, l_y=1.0, span=span)]),
                LoadCase([PointLoad(st, l_z=1.0, span=span)]),
            ]
        return self._unit_cases

    def sweep(self, rung: int) -> PiecewiseChebyshev:
        """
        Return the rung's interpolant over rotor speed, built on first use.

        A Chebyshev interpolant (``core.interpolant``) of the march's arrays
        (``BladeSystem.sweep_matrices``: the root system, its right-hand sides for unit q, l_y,
        l_z, and the root-load and angle rows) over the rotor speeds the rung serves ((0, design]
        for rung 0, (design/2, design] above); after it a rotor speed costs a polynomial and a
        small solve instead of a march.
        """
        if rung not in self._sweeps:
            system = self._model(rung)
            hi = system.rotor_speed
            lo = 0.0 if rung == 0 else 0.5 * hi
            cases = self.unit_cases()
            k = system.n_unknowns
            self._sweeps[rung] = PiecewiseChebyshev.build(
                lambda W: system.sweep_matrices(W, cases),
                lo,
                hi,
                (2 * k, k + 3),
                degree=SWEEP_DEGREE,
                octaves=SWEEP_OCTAVES,
                tol=SWEEP_TOL,
            )
        return self._sweeps[rung]

    def unit_solutions(self, speeds: np.ndarray, rung: int) -> np.ndarray:
        """
        Unknowns for unit loads at each rotor speed of one rung: (n, n_unknowns, 3).

        The unknowns (root forces, pendulum angles) for unit q, l_y and l_z at each rotor speed in
        ``speeds`` (all on rung ``rung``): M w = rhs solved, the root and angle rows applied to w.
        """
        W = np.atleast_1d(np.asarray(speeds, dtype=float))
        system = self._model(rung)
        cases = self.unit_cases()
        A = self.sweep(rung)(W, direct=lambda v: system.sweep_matrices(v, cases))
        k = system.n_unknowns
        M, rhs, root, root_p, ang, ang_p = BladeSystem.unpack_sweep(A, k)
        w = np.linalg.solve(M, rhs)
        return np.concatenate([root @ w + root_p, ang @ w + ang_p], axis=1)

    def unit_response(self, rotor_speed: float) -> tuple:
        """
        (H, angles) at ``rotor_speed``.

        H (5, 3) the root loads (``ROOT_LOADS`` order) of unit q, l_y, l_z at the load station at
        the excitation, angles {absorber: {angle: (3,)}} their pendulum angles; from the rung's
        interpolant (virtual sensing's H, ``core.identify``).
        """
        W = self.check_speed(rotor_speed)
        rung = int(self.rungs(W)[0])
        U = self.unit_solutions(np.array([W]), rung)[0].T  # (3, n_unknowns)
        root = root_loads_of(U)
        return np.stack([root[k] for k in ROOT_LOADS]), _pendulum_angles(self._model(rung), U)

    def estimate(self, rotor_speed: float, load: tuple) -> Estimate:
        """
        Root loads for a harmonic load at the excitation of ``rotor_speed``.

        ``load`` = (q, l_y, l_z): complex amplitudes at the load station; the excitation is the
        configured harmonic of ``rotor_speed`` (or the fixed frequency). Returns an
        :class:`Estimate`; InputError for an input that cannot be used.
        """
        W = self.check_speed(rotor_speed)
        q, ly, lz = check_load(*load)
        w = self.excitation_frequency(W)
        if w <= 0.0:
            raise InputError("rotor_speed", W, "is zero: no harmonic excitation at rest")
        rung = int(self.rungs(W)[0])
        try:
            res = self._superpose(
                np.array([W]), np.array([[q, ly, lz]], dtype=complex), np.array([w]), rung
            )
        except np.linalg.LinAlgError as exc:
            raise InputError("excitation", w, f"cannot be solved: {exc}") from None
        root = {k: complex(v[0]) for k, v in res["root_loads"].items()}
        for k, v in root.items():
            if not (math.isfinite(v.real) and math.isfinite(v.imag)):
                raise InputError("harmonic_load", (q, ly, lz), f"gives a non-finite {k}")
        angles = {
            a: {n: complex(v[0]) for n, v in d.items()} for a, d in res["pendulum_angles"].items()
        }
        constrained = bool(res["constrained"][0])
        level, message, values = self.status(W, w, constrained)
        return Estimate(
            rotor_speed=W,
            frequency=w,
            root_loads=root,
            pendulum_angles=angles,
            constrained=constrained,
            level=level,
            message=message,
            values=values,
        )

    def _superpose(self, W, L, w, rung):
        """Root loads, angles and the constrained flag for speeds ``W`` (one rung) and
        loads ``L`` (n, 3): unit solutions superposed (the response is linear in the load)."""
        system = self._model(rung)
        U = self.unit_solutions(W, rung)
        u = np.einsum("nkj,nj->nk", U, L)
        return {
            "root_loads": root_loads_of(u),
            "pendulum_angles": _pendulum_angles(system, u),
            "constrained": constrained_at(system.absorbers, w, W),
        }

    def estimate_many(self, speeds: np.ndarray, loads: np.ndarray) -> BatchEstimate:
        """
        Vectorised :meth:`estimate` for many inputs (replay).

        ``speeds`` (n,) rad/s, ``loads`` (n, 3) complex (q, l_y, l_z); equal to one-by-one
        estimates.
        """
        W = np.asarray(speeds, dtype=float)
        L = np.asarray(loads, dtype=complex).reshape(W.size, 3)
        cap = self.settings.max_rotor_speed
        if W.size and not (np.all(np.isfinite(W)) and W.min() >= 0.0 and W.max() <= cap):
            bad = W[~(np.isfinite(W) & (W >= 0.0) & (W <= cap))][0]
            self.check_speed(float(bad))
        if not np.all(np.isfinite(L)):
            raise InputError("harmonic_load", "non-finite", "loads must be finite")
        a, b = self.excitation_line()
        w = np.sqrt(np.maximum(a + b * W * W, 0.0))
        valid = w > 0.0
        n = W.size
        root = {k: np.full(n, np.nan + 0j) for k in ROOT_LOADS}
        constrained = np.zeros(n, dtype=bool)
        angles = {}
        idx = np.where(valid)[0]
        if idx.size == 0:
            return BatchEstimate(W, w, root, angles, constrained, valid)
        rungs = self.rungs(W[idx])
        for rung in np.unique(rungs):  # each model's speeds in one batch
            sel = idx[rungs == rung]
            r = self._superpose(W[sel], L[sel], w[sel], int(rung))
            for k2, v in r["root_loads"].items():
                root[k2][sel] = v
            for an, d in r["pendulum_angles"].items():
                for nm, v in d.items():
                    angles.setdefault(an, {}).setdefault(nm, np.full(n, np.nan + 0j))[sel] = v
            constrained[sel] = r["constrained"]
        return BatchEstimate(W, w, root, angles, constrained, valid)

    def nearest_modes(self, modal: ModalResult, w: np.ndarray) -> tuple:
        """
        Return the natural frequency nearest to each excitation, and whether it is near.

        Index into ``modal``'s modes for each excitation ``w`` (array) and whether ``w`` lies
        within ``resonance_margin`` of it (the WARN rule, :func:`modes.nearest_modes`).
        """
        k, _, near = nearest_modes(modal, w, self.settings.resonance_margin)
        return k, near

    def status(
        self,
        W: float,
        w: float,
        constrained: bool,
        modal: ModalResult | None = _LAST,
    ) -> tuple:
        """
        (level, message, values) of an estimate at (W, w).

        ``modal``: the natural frequencies to compare with (default: the last computed; None:
        none).
        """
        modal = self.modal if modal is _LAST else modal
        values = {"rotor_speed_rad_s": W, "excitation_rad_s": w}
        level, message = OK, "estimating"
        if constrained:
            for a in self.system(W).absorbers:
                for name, wp in zip(("omega_p1", "omega_p2"), a.pendulum_frequencies_at(W)):
                    if wp is not None and abs(w - wp) <= 1e-6 * wp:
                        level = WARN
                        message = (
                            f"excitation {w:.3f} rad/s at the uncoupled frequency {name} of "
                            f"{a.name} (constrained case, eq. 29)"
                        )
        if modal is not None and modal.modes:
            k, near = self.nearest_modes(modal, w)
            m = modal.modes[int(k)]
            tag = f"mode {int(k) + 1} ({m.label}{', PM' if m.pendulum_mode else ''})"
            values.update(
                {
                    "nearest_mode": tag,
                    "nearest_mode_frequency_rad_s": m.frequency,
                    "nearest_mode_margin": abs(w - m.frequency) / m.frequency,
                    "modes_rotor_speed_rad_s": modal.rotor_speed,
                }
            )
            if near and level == OK:
                level = WARN
                message = (
                    f"excitation {w:.3f} rad/s within {100 * self.settings.resonance_margin:g} % "
                    f"of {tag} at {m.frequency:.3f} rad/s"
                )
        return level, message, values
