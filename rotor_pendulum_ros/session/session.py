"""The estimator's session: inputs -> validated state -> the work to estimate, the modal
and sensing schedules, and the status records (diagnostics as data).  No ROS here.

The node (``ros.node``, through :class:`~rotor_pendulum_ros.session.live.LiveSession`) and
replay (``replay.run``) drive the same session, so every rule is decided once:

* an input (rotor speed, load, measured root loads) is validated by the input rules
  (``session.inputs``) against the session's clock (the node's clock, or a bag record's
  log time) and counted; a broken rule raises InputError, which the caller hands to
  :meth:`Session.reject`;
* a rotor speed may make natural frequencies due (``ModalSchedule``, the node's rule):
  :attr:`Session.modal_due` holds (Omega, stamp) until the caller takes it;
* a measured root-load sample feeds virtual sensing (``core.sensing``) when the
  estimator serves blade orders; :meth:`Session.measurement` says when a window is due;
* the outcome of an estimate, a modal analysis or an identification updates a status
  record; :meth:`Session.statuses` gives the four diagnostic statuses (``inputs``,
  ``estimate``, ``node``, ``sensing``) by the node's rules.

A session is not thread-safe: its caller serialises the calls (the live session holds a
lock; replay is sequential).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Sequence

from ..contract import load_topic
from ..core.errors import InputError
from ..core.estimator import ERROR, OK, WARN, Estimator, ModalSchedule, OrdersEstimate
from ..core.modes import ModalResult
from ..core.sensing import SensingResult, VirtualSensor, measured_root_loads
from .inputs import InputState

#: counters of a session, in the order the ``inputs`` status lists them
COUNTERS = (
    "rotor_speed_in",
    "harmonic_load_in",
    "quadrature_in",
    "rejected",
    "computations",
    "outputs",
    "coalesced",
    "lost",
    "modal_computations",
    "modal_abandoned",
    "parameters_rejected",
    "retunes",
    "measured_in",
    "identifications",
)
#: counters reported on the ``node`` or ``sensing`` status instead of ``inputs``
_NOT_INPUTS = ("parameters_rejected", "retunes", "identifications")
#: the default window of virtual sensing [revolutions] (``sensing_revolutions``)
SENSING_REVOLUTIONS = 4.0


@dataclass
class Status:
    """One status record: level (``core.estimator`` OK, WARN, ERROR), message, values."""

    level: int
    message: str
    values: dict = field(default_factory=dict)


class SequenceGaps:
    """
    Inputs lost before the node took them, from gaps in the publishers' sequence numbers.

    ``MessageInfo.publication_sequence_number`` counts each publisher's messages from 1, and
    nothing in a MessageInfo says which publisher sent one.  So each publisher's numbers form
    a stream, and a number continues the stream whose last number is the largest below it
    (within ``window``; the smallest gap it can close).  With one publisher the count is
    exact; with several it is exact while the node takes most of them (a burst through
    the keep-last queue, publishers at different rates alike: ``test_session.py``) and a
    lower bound behind heavier losses, where numbers of different publishers can no
    longer be told apart.  A number that continues none starts a stream (a new
    publisher, or one restarted at 1); at most ``max_streams`` are followed (the one
    continued longest ago is forgotten).
    """

    def __init__(self, window: int = 100_000, max_streams: int = 256):
        self.window = window
        self.max_streams = max_streams
        self.streams: list = []  # [last number, tick of its last use], sorted by number
        self.lost = 0
        self._tick = 0

    def take(self, seq: int | None) -> None:
        """Count the numbers skipped before ``seq`` in the stream it continues."""
        if not seq:
            return
        self._tick += 1
        i = bisect.bisect_left(self.streams, seq, key=lambda st: st[0]) - 1
        if i >= 0 and seq <= self.streams[i][0] + self.window:
            self.lost += seq - self.streams[i][0] - 1
            del self.streams[i]
        elif len(self.streams) >= self.max_streams:
            del self.streams[min(range(len(self.streams)), key=lambda k: self.streams[k][1])]
        bisect.insort(self.streams, [seq, self._tick], key=lambda st: st[0])


class Session:
    """
    The state of one estimator at work (see the module docstring).

    ``joint``: the JointState joint carrying Omega; ``sensing_revolutions``: virtual
    sensing's window; ``schedule``: the modal schedule (default: the estimator's);
    ``now_s``: the session's clock at its start [s] (the first period of the input rates;
    None: the first status starts it).
    """

    def __init__(
        self,
        estimator: Estimator,
        joint: str = "main_rotor",
        sensing_revolutions: float = SENSING_REVOLUTIONS,
        schedule: ModalSchedule | None = None,
        now_s: float | None = None,
    ):
        self.joint = joint
        self.sensing_revolutions = float(sensing_revolutions)
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.rejections: dict = {}
        self.last_rejection = ""
        self.last_parameter_rejection = ""
        self.recent_rejections = 0
        self.gaps: dict = {}
        #: {input topic: publishers on it} as the adapter last saw the graph (the node; a
        #: bag has none): with several, the losses are told apart by numbers only
        self.publishers: dict = {}
        #: bumped at every re-tune: a result of an older estimator is not used
        self.generation = 0
        self.estimate = Status(OK, "waiting for rotor speed")
        self.sensing = Status(OK, "no measured_root_loads yet")
        #: (Omega, stamp_ns) of natural frequencies due, until the caller takes them
        self.modal_due: tuple | None = None
        self.inputs = InputState(joint)
        self._period = dict(self.counts)
        self._period_t = now_s
        self.use(estimator, schedule)

    # -- the estimator ---------------------------------------------------------------------
    def use(self, estimator: Estimator, schedule: ModalSchedule | None = None) -> None:
        """
        Serve ``estimator`` from now on.

        Its schedule, its sensor (with blade orders), its stamp lead. At a re-tune (not the first
        call) the generation moves on and natural frequencies are due at the newest speed.
        """
        first = not hasattr(self, "estimator")
        if not first:
            estimator.modal = None  # its natural frequencies come from this session
        self.estimator = estimator
        self.schedule = schedule or estimator.schedule()
        self.sensor = (
            VirtualSensor(estimator, revolutions=self.sensing_revolutions)
            if estimator.orders
            else None
        )
        self.inputs.max_lead_ns = int(estimator.settings.max_stamp_lead * 1e9)
        if not first:
            self.generation += 1
            self.modal_due = self.inputs.speed

    # -- inputs ----------------------------------------------------------------------------
    def _sequence(self, topic: str, seq: int | None) -> None:
        if seq is not None:
            self.gaps.setdefault(topic, SequenceGaps()).take(seq)

    def rotor_speed(
        self,
        names: Sequence[str],
        velocities: Sequence[float],
        positions: Sequence[float],
        stamp_ns: int,
        now_ns: int = 0,
        seq: int | None = None,
    ) -> float:
        """
        Take a rotor-speed message (JointState fields): Omega [rad/s], or InputError.

        Feeds the sensor's azimuth (the joint's position, when the message has one) and
        makes natural frequencies due when the schedule says so.
        """
        self.counts["rotor_speed_in"] += 1
        self._sequence("rotor_speed", seq)
        W = self.inputs.on_rotor_speed(names, velocities, stamp_ns, self.estimator, now_ns=now_ns)
        if self.sensor is not None:
            names = list(names)
            i = names.index(self.joint)
            pos = positions[i] if len(positions) == len(names) else None
            self.sensor.on_rotor_speed(W, pos, stamp_ns)
        if self.schedule.due(W, stamp_ns):
            self.schedule.done(W, stamp_ns)  # requested: not asked again for this speed
            self.modal_due = self.inputs.speed
        return W

    def load(
        self,
        force: Sequence[float],
        torque: Sequence[float],
        stamp_ns: int,
        now_ns: int = 0,
        quadrature: bool = False,
        order: int | None = None,
        seq: int | None = None,
    ) -> None:
        """Take a load wrench of the principal order or of blade order ``order``; InputError."""
        self.counts["quadrature_in" if quadrature else "harmonic_load_in"] += 1
        self._sequence(load_topic(order, quadrature), seq)
        self.inputs.on_load(force, torque, stamp_ns, quadrature, now_ns=now_ns, order=order)

    def measurement(
        self,
        force: Sequence[float],
        torque: Sequence[float],
        stamp_ns: int,
        seq: int | None = None,
    ) -> bool:
        """
        Take a measured root-load sample.

        True when an identification is due (a full window, once a revolution). False without a
        sensor (no blade orders).
        """
        if self.sensor is None:
            return False
        self.counts["measured_in"] += 1
        self._sequence("measured_root_loads", seq)
        return self.sensor.on_measurement(stamp_ns, measured_root_loads(force, torque))

    def current(self) -> tuple | None:
        """(Omega, {order: load}, newest stamp_ns) to estimate, or None."""
        return self.inputs.current_orders(self.estimator)

    def take_modal_due(self) -> tuple | None:
        """(Omega, stamp_ns) of natural frequencies due (cleared), or None."""
        due, self.modal_due = self.modal_due, None
        return due

    def reject(self, reason: str, n: int = 1) -> str:
        """Count ``n`` rejected inputs of ``reason``; the key (its text before a colon)."""
        key = reason.split(":", 1)[0]
        self.counts["rejected"] += n
        self.recent_rejections += n
        self.rejections[key] = self.rejections.get(key, 0) + n
        self.last_rejection = reason
        return key

    # -- outcomes --------------------------------------------------------------------------
    def estimated(self, est: OrdersEstimate) -> bool:
        """Record a published estimate's status; True if the level changed."""
        self.counts["outputs"] += 1
        changed = est.level != self.estimate.level
        self.estimate = Status(est.level, est.message, est.values)
        return changed

    def estimate_failed(self, W: float, exc: Exception) -> str | None:
        """
        Record an estimate that raised: at rest a WARN status, else a rejection.

        An InputError at rest (no harmonic excitation there) sets the estimate status WARN;
        any other failure is rejected. Returns the rejection's reason, or None.
        """
        if isinstance(exc, InputError):
            self.estimate = Status(WARN if W == 0.0 else ERROR, str(exc),
                                   {"rotor_speed_rad_s": W})
            if W == 0.0:
                return None
            reason = str(exc)
        else:
            reason = f"estimate: {type(exc).__name__}: {exc}"
        self.reject(reason)
        return reason

    def modal_done(self, modal: ModalResult, generation: int) -> bool:
        """
        Natural frequencies computed for ``generation``: in force if still current.

        Else they are due again at the newest speed. True if taken.
        """
        if generation != self.generation:
            self.modal_due = self.modal_due or self.inputs.speed
            return False
        self.estimator.modal = modal
        self.counts["modal_computations"] += 1
        return True

    def modal_abandoned(self, W: float, reason: str, warn: bool = True) -> None:
        """Natural frequencies at ``W`` given up (``warn``: say so on the estimate)."""
        self.counts["modal_abandoned"] += 1
        if warn:
            self.estimate = Status(WARN, f"natural frequencies at {W:.4g} rad/s {reason}",
                                   dict(self.estimate.values))

    def identified(self, res: SensingResult) -> bool:
        """Record an identification's status; True if the level changed."""
        ident = res.identification
        values = {
            "p_value": ident.p_value,
            "chi2": ident.chi2,
            "dof": ident.dof,
            "condition": ident.condition,
            "rotor_speed_rad_s": res.rotor_speed,
            **{
                f"estimate[{u}]": f"{v.real:.6g}{v.imag:+.6g}i"
                for u, v in ident.estimate.items()
            },
        }
        if ident.consistent:
            level, message = OK, "measured root loads consistent with the model"
        else:
            level, message = WARN, (
                f"measured root loads inconsistent with the model (chi-square p = "
                f"{ident.p_value:.3g} < 0.01): an absorber detuned or stuck, or the model"
            )
        self.counts["identifications"] += 1
        changed = level != self.sensing.level
        self.sensing = Status(level, message, values)
        return changed

    def identification_failed(self, exc: Exception) -> None:
        """Record an identification that raised."""
        self.sensing = Status(WARN, f"identification failed: {exc}", {})

    # -- status records --------------------------------------------------------------------
    def input_status(self, now_s: float) -> Status:
        """
        Return the ``inputs`` status over the period since the last call.

        Rates, coalesced inputs, inputs lost before the node took them, rejections; ``now_s``: the
        session's clock [s].
        """
        t0 = now_s if self._period_t is None else self._period_t
        recent, self.recent_rejections = self.recent_rejections, 0
        self.counts["lost"] = sum(g.lost for g in self.gaps.values())
        stats = dict(self.counts)
        dt = max(now_s - t0, 1e-9)
        delta = {k: stats[k] - self._period.get(k, 0) for k in stats}
        self._period, self._period_t = stats, now_s
        rates = {
            f"{k[:-3]}_rate_hz": delta[k] / dt if now_s > t0 else 0.0
            for k in ("rotor_speed_in", "harmonic_load_in", "quadrature_in")
        }
        taken = delta["rotor_speed_in"] + delta["harmonic_load_in"] + delta["quadrature_in"]
        level, message = OK, "inputs OK"
        shared = {t: n for t, n in self.publishers.items() if n > 1}
        if delta["lost"] > 0:
            frac = delta["lost"] / max(delta["lost"] + taken, 1)
            level, message = WARN, (
                f"cannot keep up: {'at least ' if shared else ''}{delta['lost']} input(s) "
                f"lost before the node took them ({100 * frac:.0f} % over {dt:.1f} s)"
                + (
                    "; "
                    + ", ".join(f"{n} publishers on {t}" for t, n in sorted(shared.items()))
                    + " told apart by their sequence numbers only"
                    if shared
                    else ""
                )
            )
        if recent:
            level, message = ERROR, f"rejected {recent} input(s): {self.last_rejection}"
        values = {
            **{k: v for k, v in stats.items() if k not in _NOT_INPUTS},
            **rates,
            "coalesced_recent": delta["coalesced"],
            "lost_recent": delta["lost"],
            "rejected_recent": recent,
            "last_rejection": self.last_rejection,
            **{f"rejected[{k}]": v for k, v in self.rejections.items()},
            **{f"publishers[{t}]": n for t, n in sorted(self.publishers.items())},
        }
        return Status(level, message, values)

    def node_status(self, level: int, message: str) -> Status:
        """
        Return the ``node`` status: the caller's level and message, the session's values.

        ``level`` and ``message`` say whether the node runs, builds a re-tune or sees a duplicate
        name.
        """
        return Status(level, message, {
            "parameters_rejected": self.counts["parameters_rejected"],
            "retunes": self.counts["retunes"],
            "last_parameter_rejection": self.last_parameter_rejection,
            "modal_abandoned": self.counts["modal_abandoned"],
            "generation": self.generation,
        })

    def sensing_status(self) -> Status:
        """Return the ``sensing`` status: the last identification's, with the counts."""
        return Status(self.sensing.level, self.sensing.message, {
            **self.sensing.values,
            "identifications": self.counts["identifications"],
            "measured_in": self.counts["measured_in"],
        })

    def statuses(self, now_s: float, node_level: int, node_message: str) -> dict:
        """
        {suffix: Status} of the diagnostics.

        ``inputs``, ``estimate``, ``node`` and, with virtual sensing, ``sensing`` (``now_s``: see
        :meth:`input_status`).
        """
        out = {
            "inputs": self.input_status(now_s),
            "estimate": Status(self.estimate.level, self.estimate.message,
                               dict(self.estimate.values)),
            "node": self.node_status(node_level, node_message),
        }
        if self.sensor is not None:
            out["sensing"] = self.sensing_status()
        return out
