"""ROS 2 node ``rotor_vibration_estimator``: a thin adapter over ``core.estimator``.

Inputs are coalesced: the subscription callbacks only validate and store the newest
message and wake a worker thread, which computes on the newest inputs and publishes; a
second thread asks a worker process (``worker.ModalWorker``) for the natural frequencies when
the rotor speed has moved (``core.estimator.ModalSchedule``).  The executor therefore
never waits for numerics.

* Parameters: every configuration key, declared with its schema rule and range
  (``params``); an unknown key refuses the start; the parameters rclpy owns
  (``use_sim_time`` ...) are rclpy's.  A live re-tune is validated at once (the rule in the
  reply) and its model built beside the running one, which keeps publishing until the new
  one is ready; a newer set supersedes a build in progress; a result is never computed on a
  mixture of the two.
* Stamps are checked against the node's clock (sim time included): more than
  ``max_stamp_lead`` ahead is a fault; one such stamp cannot freeze the ordering.
* Diagnostics (``/diagnostics``, names ``<fully qualified name>: inputs|estimate|node``,
  ``hardware_id`` parameter): input rates, coalesced inputs, inputs lost before the node
  took them (gaps in the publishers' sequence numbers), rejections by reason; the
  estimate's level and nearest mode; parameter rejections, the model, a duplicate of this
  node's name on the graph.

Run it with ``ros2 run rotor_pendulum_ros estimator --ros-args --params-file X.yaml``
(without a params file it runs the embedded default, the paper's Table 2 case).  The
managed (lifecycle) variant is ``ros.lifecycle`` (executable ``managed_estimator``).
"""

from __future__ import annotations

import collections
import sys
import threading
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from .. import contract, outputs
from ..contract import NODE_NAME, hub_topic_orders, load_topic, order_topic
from ..core.config import is_ros_owned
from ..core.errors import Cancelled, ConfigError, InputError, RotorPendulumError
from ..core.estimator import ERROR, OK, WARN, Estimator
from ..core.inputs import InputState
from ..core.sensing import VirtualSensor, measured_root_loads
from ..io.msgdefs import JOINT_STATE, WRENCH_STAMPED
from . import messages as M
from . import qos as Q
from .params import core_params, declare_all, is_live, plain


def input_topics(estimator):
    """{topic: type} of the node's inputs (``contract.input_topics``)."""
    return contract.input_topics(estimator.orders[1:])


def output_topics(estimator):
    """{topic: type} of the node's outputs (``contract.output_topics``): the principal
    ones, virtual sensing's with harmonic orders, each further order's root loads and
    deflections, and the hub loads of the fixed-frame orders the served orders reach."""
    return contract.output_topics(
        estimator.orders[1:], estimator.hub_orders(), sensing=bool(estimator.orders)
    )


#: for this long after the start [s] a node of the same name on the graph makes this one
#: refuse to run (looked for every DUPLICATE_CHECK_PERIOD: discovery takes a moment)
DUPLICATE_WINDOW, DUPLICATE_CHECK_PERIOD = 5.0, 0.25
#: inputs at least this far apart [s] (500 Hz; by their publishers' stamps) are estimated
#: in their callback (``EstimatorCore._serve_inline``); closer ones, or any while the node
#: is behind, by the estimate thread, which coalesces
INLINE_GAP = 0.002


def _qos(topic):
    return Q.profile(topic)


class SequenceGaps:
    """Inputs lost before the node took them, from gaps in the publishers' sequence
    numbers (``MessageInfo.publication_sequence_number``): each publisher's numbers form a
    stream; a number that continues none of them starts a new one."""

    def __init__(self, window=100_000):
        self.window = window
        self.streams = []
        self.lost = 0

    def take(self, seq):
        if not seq:
            return
        for i, last in enumerate(self.streams):
            if last < seq <= last + self.window:
                self.lost += seq - last - 1
                self.streams[i] = seq
                return
        self.streams = (self.streams + [seq])[-8:]


class EstimatorCore:
    """What the plain and the managed node share; mixed into a ``Node``/``LifecycleNode``."""

    def _init_state(self):
        self._lock = threading.Lock()
        self._publish_lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._stop = False
        self._active = False
        self.stats = {
            "rotor_speed_in": 0,
            "harmonic_load_in": 0,
            "quadrature_in": 0,
            "rejected": 0,
            "computations": 0,
            "outputs": 0,
            "coalesced": 0,
            "lost": 0,
            "modal_computations": 0,
            "modal_abandoned": 0,
            "parameters_rejected": 0,
            "retunes": 0,
            "measured_in": 0,
            "identifications": 0,
        }
        self._period = dict(self.stats)
        self._period_t = time.monotonic()
        self._reasons = {}
        self._last_rejection = ""
        self._last_parameter_rejection = ""
        self._recent_rejections = 0
        self._gaps = {}
        self._dirty = False
        self._busy = False  # an estimate is being made (thread or callback)
        self._last_input = 0.0
        self._input_gaps = collections.deque(maxlen=8)  # the latest inputs' spacing [s]
        self._estimate_cost = 0.0  # an estimate and its publication [s], either path
        self.inline_estimates = 0  # estimates made in their input's callback
        self._modal_request = None
        self._generation = 0
        self._status = (OK, "waiting for rotor speed", {})
        self._pending = None  # newest accepted parameters awaiting their model
        self._building = False
        self._build_wake = threading.Event()
        self._duplicate = None
        self._entities = []
        self.recorder = None
        self._threads = []
        self._last_diag = 0.0
        self._sensor = None
        self._sensing_due = None
        self._sensing_wake = threading.Event()
        self._sensing = (OK, "no measured_root_loads yet", {})

    # -- configuration -----------------------------------------------------------------------
    def _load(self, live_blade=False):
        """Declare the parameters and build the estimator; ConfigError on a bad config."""
        self._params = declare_all(self, live_blade=live_blade)
        self.estimator = Estimator.from_parameters(core_params(self._params), source="parameters")
        self._joint = self.get_parameter("rotor_joint").value
        self._frame = self.get_parameter("frame_id").value
        hw = self.get_parameter("hardware_id").value
        ns = self.get_namespace()
        self._hardware_id = (
            hw or (ns.strip("/") if ns != "/" else "") or self.estimator.config.blade.name
        )
        self._fqn = self.get_fully_qualified_name()
        self.inputs = InputState(
            self._joint, max_lead_ns=int(self.estimator.settings.max_stamp_lead * 1e9)
        )
        self._schedule = self.estimator.schedule()

    def _on_set_parameters(self, params):
        changes = {}
        for prm in params:
            if is_ros_owned(prm.name):
                continue  # rclpy's own (use_sim_time ...)
            if prm.name not in self._params:
                return self._refuse(f"{prm.name}: unknown parameter")
            if not self._settable(prm.name):
                return self._refuse(f"{prm.name}: read-only (restart the node to change it)")
            v = plain(prm.value)
            if (
                isinstance(v, int)
                and not isinstance(v, bool)
                and isinstance(self._params[prm.name], float)
            ):
                v = float(v)
            changes[prm.name] = v
        if not changes:
            return SetParametersResult(successful=True)
        merged = dict(self._params)
        merged.update(changes)
        try:
            # the config's rules and the work budget (the models' segment counts: milliseconds)
            new = Estimator.from_parameters(core_params(merged), source="parameters")
        except RotorPendulumError as exc:
            return self._refuse(str(exc))
        lost = sorted(set(new.hub_orders()) - set(getattr(self, "_hub_topics", {})))
        if self._active and lost:  # the hub topics are made at start
            self.get_logger().warn(
                f"re-tune ({', '.join(changes)}) reaches the hub orders {lost}, which have no "
                "topic (hub topics are made at start): restart the node to publish them"
            )
        with self._lock:
            self._params = merged
            self._pending = new
            self.stats["retunes"] += 1
        self._build_wake.set()
        self.get_logger().info(
            f"re-tune accepted ({', '.join(f'{k}={v}' for k, v in changes.items())}); "
            "building its model beside the running one"
        )
        return SetParametersResult(successful=True)

    def _settable(self, name):
        return is_live(name)

    def _refuse(self, reason):
        with self._lock:
            self.stats["parameters_rejected"] += 1
            self._last_parameter_rejection = reason
        self.get_logger().warn(f"parameter set refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _build_loop(self):
        """Build re-tuned models beside the running one; swap when ready (newest wins)."""
        while not self._stop:
            self._build_wake.wait(0.5)
            self._build_wake.clear()
            with self._lock:
                new, self._pending = self._pending, None
                speed = self.inputs.speed
                self._building = new is not None
            if new is None or self._stop:
                continue
            try:
                if speed is not None:
                    new.prepare(speed[0])
            except RotorPendulumError as exc:
                self.get_logger().error(f"re-tuned model failed: {exc}; the running one stays")
                self._building = False
                continue
            with self._publish_lock, self._lock:
                self._building = False
                if self._pending is not None:  # superseded while building
                    self._build_wake.set()
                    continue
                new.modal = None
                self.estimator = new
                if self._sensor is not None:  # the new model identifies from now on
                    self._sensor = VirtualSensor(new, revolutions=self._sensing_revolutions)
                self._schedule = new.schedule()
                self.inputs.max_lead_ns = int(new.settings.max_stamp_lead * 1e9)
                self._generation += 1
                self._dirty = self.inputs.speed is not None
                self._modal_request = self.inputs.speed
                self._wake.notify_all()
            self._modal_worker.supersede()
            self.get_logger().info("re-tuned model in service")

    # -- entities ----------------------------------------------------------------------------
    def _create_publisher(self, msg, topic):
        return self.create_publisher(msg, topic, _qos(topic))

    def _start_io(self):
        """Publishers, subscriptions, timers, recorder and workers."""
        self._stop = False
        est = self.estimator
        # the design speed's interpolant now, before the first input: built at the first
        # rotor speed, it held that input up for 0.1-1 s (benchmark 11); a speed of another
        # rung still builds its own at its first input, a re-tune beside the running model
        est.prepare(est.config.rotor_speed)
        self._hub_topics = hub_topic_orders(est.hub_orders())
        self._hub_frame = self.get_parameter("hub_frame_id").value
        self.pubs = {}
        classes = {WRENCH_STAMPED: WrenchStamped, JOINT_STATE: JointState}
        for topic, mt in output_topics(est).items():
            if topic not in ("natural_frequencies", "/diagnostics"):
                self.pubs[topic] = self._create_publisher(classes[mt], topic)
        self.pub_modes = self._create_publisher(JointState, "natural_frequencies")
        self.pub_diag = self._create_publisher(DiagnosticArray, "/diagnostics")
        path = self.get_parameter("record_path").value
        if path:
            from .recorder import TopicRecorder

            try:
                self.recorder = TopicRecorder(
                    self, path, {**input_topics(est), **output_topics(est)}
                )
            except RotorPendulumError as exc:
                raise ConfigError("record_path", path, str(exc)) from None
        self._subs = [
            self.create_subscription(
                JointState, "rotor_speed", self._on_rotor_speed, _qos("rotor_speed")
            ),
            self.create_subscription(
                WrenchStamped, "harmonic_load", self._on_load, _qos("harmonic_load")
            ),
            self.create_subscription(
                WrenchStamped,
                "harmonic_load/quadrature",
                self._on_quadrature,
                _qos("harmonic_load/quadrature"),
            ),
        ]
        if est.orders:
            self._sensing_revolutions = self.get_parameter("sensing_revolutions").value
            self._sensor = VirtualSensor(est, revolutions=self._sensing_revolutions)
            self._subs.append(
                self.create_subscription(
                    WrenchStamped,
                    "measured_root_loads",
                    self._on_measured,
                    _qos("measured_root_loads"),
                )
            )
        for k in est.orders[1:]:
            for quad in (False, True):
                self._subs.append(
                    self.create_subscription(
                        WrenchStamped,
                        load_topic(k, quad),
                        self._order_callback(k, quad),
                        _qos(load_topic(k, quad)),
                    )
                )
        self._timers = [
            self.create_timer(
                self.get_parameter("diagnostics_period").value, self._publish_diagnostics
            ),
            self.create_timer(DUPLICATE_CHECK_PERIOD, self._check_duplicate_at_start),
        ]
        self._started = time.monotonic()
        from ..worker import ModalWorker

        self._modal_worker = ModalWorker()
        self._modal_worker.start()
        self._threads = [
            threading.Thread(target=self._estimate_loop, name="estimate", daemon=True),
            threading.Thread(target=self._modal_loop, name="modes", daemon=True),
            threading.Thread(target=self._build_loop, name="retune", daemon=True),
            threading.Thread(target=self._sensing_loop, name="sensing", daemon=True),
        ]
        for t in self._threads:
            t.start()
        self._active = True
        self._startup_log()

    def _stop_io(self):
        with self._lock:
            self._stop = True
            self._active = False
            self._wake.notify_all()
        self._build_wake.set()
        self._sensing_wake.set()
        if getattr(self, "_modal_worker", None) is not None:
            self._modal_worker.shutdown()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads = []
        for s in getattr(self, "_subs", []):
            self.destroy_subscription(s)
        self._subs = []
        for t in getattr(self, "_timers", []):
            self.destroy_timer(t)
        self._timers = []
        if self.recorder is not None:
            self.recorder.close()
            counts = self.recorder.counts
            msg = f"recording closed: {self.recorder.path}: " + ", ".join(
                f"{k} {v}" for k, v in counts.items()
            )
            if self.recorder.writer.error:
                msg += f" (incomplete: {self.recorder.writer.error})"
            sys.stderr.write(msg + "\n")
            self.recorder = None

    def _destroy_publishers(self):
        for p in list(getattr(self, "pubs", {}).values()) + [
            getattr(self, "pub_modes", None),
            getattr(self, "pub_diag", None),
        ]:
            if p is not None:
                try:
                    self.destroy_publisher(p)
                except Exception:
                    pass
        self.pubs, self.pub_modes, self.pub_diag = {}, None, None

    def _startup_log(self):
        est = self.estimator
        cfg = est.config
        src = (
            "embedded default (paper_table2_spherical)"
            if not any(k.startswith("blade.") for k in getattr(self, "_parameter_overrides", {}))
            else "parameters (params file / -p)"
        )
        topics = ", ".join(
            f"{t} -> {self.resolve_topic_name(t)}"
            for t in (*input_topics(est), *output_topics(est))
        )
        orders = (
            f"blade orders {list(est.orders)}, hub orders {est.hub_orders() or 'none'} "
            f"({cfg.blades} blades); "
            if est.orders
            else ""
        )
        m = est._model(0)
        exc = f"{cfg.frequency:g} rad/s" if cfg.frequency > 0 else f"{cfg.harmonic}/rev"
        self.get_logger().info(
            f"{self._fqn}: config {src}; joint {self._joint!r}; frame {self._frame!r}; "
            "hardware_id "
            f"{self._hardware_id!r}; record_path "
            f"{self.get_parameter('record_path').value or '(none)'}; model: "
            f"{m.segments.count} segments, {len(cfg.absorbers)} absorber(s), load at "
            f"{est.settings.harmonic_load_station:.4g} m, excitation {exc}, natural "
            "frequencies to "
            f"{cfg.max_frequency:g} rad/s, max_rotor_speed {est.settings.max_rotor_speed:g} "
            f"rad/s; {orders}topics: {topics}"
        )

    def _check_duplicate_at_start(self):
        self._check_duplicate(refuse=True)
        if (self._refused or time.monotonic() - self._started > DUPLICATE_WINDOW) and len(
            self._timers
        ) > 1:
            self.destroy_timer(self._timers.pop())

    def _check_duplicate(self, refuse=False):
        """Another node of this fully qualified name on the graph: within DUPLICATE_WINDOW
        of the start this node refuses to run (FATAL, non-zero exit); later, an ERROR on
        diagnostics."""
        try:
            names = self.get_node_names_and_namespaces()
        except Exception:
            return
        me = (self.get_name(), self.get_namespace())
        if sum(1 for n in names if n == me) > 1:
            self._duplicate = (
                f"another node named {self._fqn} is on the graph: each input "
                "would be answered twice"
            )
            if refuse:
                self.get_logger().fatal(
                    f"{self._duplicate}; refusing to run (give each instance its own name "
                    "or namespace)"
                )
                self._refused = True

    # -- inputs ------------------------------------------------------------------------------
    def _reject(self, reason):
        with self._lock:
            self.stats["rejected"] += 1
            self._recent_rejections += 1
            key = reason.split(":", 1)[0]
            self._reasons[key] = self._reasons.get(key, 0) + 1
            self._last_rejection = reason
        self.get_logger().warn(f"rejected: {reason}", throttle_duration_sec=1.0)
        if time.monotonic() - self._last_diag > 0.1:
            self._publish_diagnostics()

    def _now(self):
        return self.get_clock().now().nanoseconds

    def _stamp(self, header, now):
        ns = M.stamp_ns(header.stamp)
        return ns if ns > 0 else now

    def _on_rotor_speed(self, msg, info):
        now = self._now()
        ns = self._stamp(msg.header, now)
        try:
            with self._lock:
                self.stats["rotor_speed_in"] += 1
                if info:
                    self._gaps.setdefault("rotor_speed", SequenceGaps()).take(
                        info.get("publication_sequence_number")
                    )
                W = self.inputs.on_rotor_speed(
                    msg.name, msg.velocity, ns, self.estimator, now_ns=now
                )
                if self._sensor is not None:
                    names = list(msg.name)
                    i = names.index(self._joint)
                    pos = msg.position[i] if len(msg.position) == len(names) else None
                    self._sensor.on_rotor_speed(W, pos, ns)
                if self._dirty:
                    self.stats["coalesced"] += 1
                self._dirty = True
                if self._schedule.due(W, ns):
                    self._schedule.done(W, ns)  # requested: not asked again for this speed
                    self._modal_request = self.inputs.speed
                self._wake.notify_all()
        except InputError as exc:
            self._reject(str(exc))
            return
        self._serve_inline(info)

    def _on_load(self, msg, info, quadrature=False, order=None):
        now = self._now()
        ns = self._stamp(msg.header, now)
        f, t = msg.wrench.force, msg.wrench.torque
        topic = load_topic(order, quadrature)
        try:
            with self._lock:
                self.stats["quadrature_in" if quadrature else "harmonic_load_in"] += 1
                if info:
                    self._gaps.setdefault(topic, SequenceGaps()).take(
                        info.get("publication_sequence_number")
                    )
                self.inputs.on_load(
                    (f.x, f.y, f.z), (t.x, t.y, t.z), ns, quadrature, now_ns=now, order=order
                )
                if self._dirty:
                    self.stats["coalesced"] += 1
                self._dirty = True
                self._wake.notify_all()
        except InputError as exc:
            self._reject(str(exc))
            return
        self._serve_inline(info)

    def _on_quadrature(self, msg, info):
        self._on_load(msg, info, quadrature=True)

    def _on_measured(self, msg, info):
        """An instantaneous root-load sample (virtual sensing): demodulated; once a
        revolution of a full window the sensing thread identifies the load."""
        now = self._now()
        ns = self._stamp(msg.header, now)
        f, t = msg.wrench.force, msg.wrench.torque
        try:
            with self._lock:
                self.stats["measured_in"] += 1
                if info:
                    self._gaps.setdefault("measured_root_loads", SequenceGaps()).take(
                        info.get("publication_sequence_number")
                    )
                root = measured_root_loads((f.x, f.y, f.z), (t.x, t.y, t.z))
                if self._sensor.on_measurement(ns, root):
                    self._sensing_due = self._sensor.snapshot(ns)
                    self._sensing_wake.set()
        except RotorPendulumError as exc:
            self._reject(str(exc))

    def _sensing_loop(self):
        """Identify the load from the newest due window and publish it (``core.sensing``)."""
        while not self._stop:
            self._sensing_wake.wait(0.5)
            self._sensing_wake.clear()
            with self._lock:
                snap, self._sensing_due = self._sensing_due, None
                sensor = self._sensor
            if snap is None or sensor is None or self._stop:
                continue
            try:
                res = sensor.solve(snap)
            except RotorPendulumError as exc:
                with self._lock:
                    self._sensing = (WARN, f"identification failed: {exc}", {})
                continue
            ident = res.identification
            stamp = M.time_msg(res.stamp_ns)
            with self._publish_lock:
                for part, msg in zip(
                    ("real", "imag"), M.load_wrenches(ident.estimate, self._frame, stamp)
                ):
                    self._publish(self.pubs.get(f"estimated_load/{part}"), msg)
                angles = ident.predicted["pendulum_angles"]
                if angles:
                    for part, msg in zip(
                        ("real", "imag"), M.angle_states(angles, self._frame, stamp)
                    ):
                        self._publish(self.pubs.get(f"estimated_pendulum_deflection/{part}"), msg)
                if res.hub:
                    for part, msg in zip(
                        ("real", "imag"), M.hub_wrenches(res.hub[0], self._hub_frame, stamp)
                    ):
                        self._publish(self.pubs.get(f"estimated_hub_loads/{part}"), msg)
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
            level, message = (
                (OK, "measured root loads consistent with the model")
                if ident.consistent
                else (
                    WARN,
                    f"measured root loads inconsistent with the model (chi-square p = "
                    f"{ident.p_value:.3g} < 0.01): an absorber detuned or stuck, or the model",
                )
            )
            with self._lock:
                self.stats["identifications"] += 1
                changed = level != self._sensing[0]
                self._sensing = (level, message, values)
            if changed:
                self._publish_diagnostics()

    def _order_callback(self, order, quadrature):
        def cb(msg, info):
            self._on_load(msg, info, quadrature=quadrature, order=order)

        return cb

    # -- workers -----------------------------------------------------------------------------
    def _publish(self, pub, msg):
        """Publish from a worker; after a signal the context is gone first: drop quietly."""
        if self._stop or pub is None or not self.context.ok():
            return False
        try:
            pub.publish(msg)
            return True
        except Exception:
            if self._stop or not self.context.ok():
                return False
            raise

    def _take_work(self):
        """(estimator, current inputs, generation) of the newest inputs; under self._lock."""
        self._dirty = False
        estimator = self.estimator
        return estimator, self.inputs.current_orders(estimator), self._generation

    def _estimate_loop(self):
        while True:
            with self._lock:
                while not self._dirty and not self._stop:
                    self._wake.wait(0.5)
                if self._stop:
                    return
                work = self._take_work()
                self._busy = True
            try:
                self._estimate_and_publish(*work)
            finally:
                with self._lock:
                    self._busy = False

    def _serve_inline(self, info=None):
        """After an input: estimate and publish it here, in the callback, while inputs come
        further apart than INLINE_GAP and twice this path's own cost (the median of the
        last eight spacings, by the publishers' source stamps where the middleware gives
        them: the input rate itself, not the rate at which this executor keeps up) and the
        input did not wait in the queue longer than that spacing (the node is not behind);
        else (or while the estimate thread is busy, or a re-tune swaps) the estimate
        thread, already woken, takes it and coalesces.  Handing each input to the thread
        cost 1.3 ms of median latency at 200 Hz (it waits for the executor to release the
        GIL; measured, benchmark 14); at 1 kHz the thread is what keeps the callbacks
        short."""
        t = time.perf_counter()
        src = info.get("source_timestamp") if info else None
        now = src * 1e-9 if src else t
        self._input_gaps.append(now - self._last_input)
        self._last_input = now
        typical = sorted(self._input_gaps)[len(self._input_gaps) // 2]
        if typical < max(INLINE_GAP, 2.0 * self._estimate_cost):
            return
        received = info.get("received_timestamp") if info else None
        if received and time.time_ns() - received > typical * 1e9:
            return  # it waited longer than the next one takes to come: the node is behind
        if not self._publish_lock.acquire(blocking=False):
            return
        try:
            with self._lock:
                if not self._dirty or self._busy or self._stop:
                    return
                work = self._take_work()
                self._busy = True
            try:
                self._estimate_and_publish(*work, publish_locked=True)
            finally:
                with self._lock:
                    self._busy = False
        finally:
            self._publish_lock.release()
        self.inline_estimates += 1

    def _estimate_and_publish(self, estimator, current, generation, publish_locked=False):
        """Estimate ``current`` (from ``_take_work``) and publish it unless a re-tune has
        replaced ``estimator`` meanwhile (``generation``)."""
        if current is None:
            return
        t0 = time.perf_counter()
        try:
            self._estimate_publish(estimator, current, generation, publish_locked)
        finally:  # both paths keep it current: the inline rule never latches on one spike
            self._estimate_cost = 0.8 * self._estimate_cost + 0.2 * (time.perf_counter() - t0)

    def _estimate_publish(self, estimator, current, generation, publish_locked):
        W, loads, newest_ns = current
        stamp = M.time_msg(newest_ns)
        try:
            est = estimator.estimate_orders(W, loads)
        except InputError as exc:
            with self._lock:
                self._status = (
                    WARN if W == 0.0 else ERROR,
                    str(exc),
                    {"rotor_speed_rad_s": W},
                )
            if W != 0.0:
                self._reject(str(exc))
            return
        except Exception as exc:  # never die on numerics
            self._reject(f"estimate: {type(exc).__name__}: {exc}")
            return
        # check and publish under the publish lock, which a re-tune takes to swap the
        # model: a result of a replaced model is never published, and the input
        # callbacks (which take only self._lock, or try the publish lock) are never held
        # up by publishing.  Root loads first: they are what a controller waits for.
        if not publish_locked:
            self._publish_lock.acquire()
        try:
            with self._lock:
                self.stats["computations"] += 1
                stale = generation != self._generation
            if stale:
                return
            self._publish_estimate(est, stamp)
        finally:
            if not publish_locked:
                self._publish_lock.release()
        with self._lock:
            self.stats["outputs"] += 1
            changed = est.level != self._status[0]
            self._status = (est.level, est.message, est.values)
        if changed:
            self._publish_diagnostics()

    def _publish_estimate(self, est, stamp):
        """Root loads of every order first (what a controller waits for), then the
        deflections, then the hub loads."""
        tags = {k: (None if i == 0 else k) for i, k in enumerate(est.by_order)}
        for k, e in est.by_order.items():
            for part, msg in zip(("real", "imag"), M.root_load_wrenches(e, self._frame, stamp)):
                self._publish(self.pubs.get(order_topic("root_loads", part, tags[k])), msg)
        for k, e in est.by_order.items():
            if e.pendulum_angles:
                for part, msg in zip(("real", "imag"), M.deflection_states(e, self._frame, stamp)):
                    topic = order_topic("pendulum_deflection", part, tags[k])
                    self._publish(self.pubs.get(topic), msg)
        for h in est.hub:
            if h.order not in self._hub_topics:  # reached after a re-tune: no topic (warned)
                continue
            tag = self._hub_topics[h.order]
            for part, msg in zip(("real", "imag"), M.hub_wrenches(h, self._hub_frame, stamp)):
                self._publish(self.pubs.get(order_topic("hub_loads", part, tag)), msg)

    def _modal_loop(self):
        """Ask the modal worker for natural frequencies when the schedule says so; a newer
        request supersedes one in progress, and each has the modal_timeout."""
        while True:
            with self._lock:
                while self._modal_request is None and not self._stop:
                    self._wake.wait(0.5)
                if self._stop:
                    return
                W, ns = self._modal_request
                self._modal_request = None
                estimator = self.estimator
                generation = self._generation
            try:
                modal = self._modal_worker.compute(
                    estimator.token,
                    estimator.config,
                    estimator.settings,
                    W,
                    estimator.settings.modal_timeout,
                    newer=lambda: self._modal_request is not None or self._stop,
                )
            except Cancelled as exc:
                with self._lock:
                    self.stats["modal_abandoned"] += 1
                    if "modal_timeout" in str(exc) or "restarted" in str(exc):
                        self._status = (
                            WARN,
                            f"natural frequencies at {W:.4g} rad/s abandoned: {exc}",
                            dict(self._status[2]),
                        )
                continue
            except Exception as exc:
                if self._stop:
                    return
                with self._lock:
                    self.stats["modal_abandoned"] += 1
                    self._status = (
                        WARN,
                        f"natural frequencies at {W:.4g} rad/s failed: {exc}",
                        dict(self._status[2]),
                    )
                continue
            with self._lock:
                if generation != self._generation:
                    self._modal_request = self._modal_request or self.inputs.speed
                    continue
                estimator.modal = modal
                self.stats["modal_computations"] += 1
            self._publish(
                self.pub_modes, M.natural_frequency_state(modal, self._frame, M.time_msg(ns))
            )

    # -- diagnostics -------------------------------------------------------------------------
    def _publish_diagnostics(self):
        if self._stop or not self._active or not self.context.ok():
            return
        if self._duplicate is None:
            self._check_duplicate()
        with self._lock:
            now = time.monotonic()
            self._last_diag = now
            recent = self._recent_rejections
            self._recent_rejections = 0
            self.stats["lost"] = sum(g.lost for g in self._gaps.values())
            level, message, values = self._status
            stats = dict(self.stats)
            reasons = dict(self._reasons)
            last = self._last_rejection
            dt = max(now - self._period_t, 1e-9)
            delta = {k: stats[k] - self._period.get(k, 0) for k in stats}
            self._period, self._period_t = dict(stats), now
            building = self._pending is not None or self._building
        rates = {
            f"{k[:-3]}_rate_hz": delta[k] / dt
            for k in ("rotor_speed_in", "harmonic_load_in", "quadrature_in")
        }
        taken = delta["rotor_speed_in"] + delta["harmonic_load_in"] + delta["quadrature_in"]
        in_level, in_msg = OK, "inputs OK"
        if delta["lost"] > 0:
            frac = delta["lost"] / max(delta["lost"] + taken, 1)
            in_level, in_msg = WARN, (
                f"cannot keep up: {delta['lost']} input(s) lost before the node took them "
                f"({100 * frac:.0f} % over {dt:.1f} s)"
            )
        if recent:
            in_level, in_msg = ERROR, f"rejected {recent} input(s): {last}"
        inputs = outputs.status(
            f"{self._fqn}: inputs",
            in_level,
            in_msg,
            {
                **{
                    k: v
                    for k, v in stats.items()
                    if k not in ("parameters_rejected", "retunes", "identifications")
                },
                **rates,
                "coalesced_recent": delta["coalesced"],
                "lost_recent": delta["lost"],
                "rejected_recent": recent,
                "last_rejection": last,
                **{f"rejected[{k}]": v for k, v in reasons.items()},
            },
            self._hardware_id,
        )
        estimate = outputs.status(
            f"{self._fqn}: estimate", level, message, values, self._hardware_id
        )
        node_level = ERROR if self._duplicate else OK
        node_msg = self._duplicate or ("re-tuned model building" if building else "running")
        node = outputs.status(
            f"{self._fqn}: node",
            node_level,
            node_msg,
            {
                "parameters_rejected": stats["parameters_rejected"],
                "retunes": stats["retunes"],
                "last_parameter_rejection": self._last_parameter_rejection,
                "modal_abandoned": stats["modal_abandoned"],
                "generation": self._generation,
            },
            self._hardware_id,
        )
        statuses = [inputs, estimate, node]
        if self._sensor is not None:
            with self._lock:
                s_level, s_msg, s_values = self._sensing
                s_values = {**s_values, "identifications": self.stats["identifications"],
                            "measured_in": self.stats["measured_in"]}
            statuses.append(
                outputs.status(f"{self._fqn}: sensing", s_level, s_msg, s_values,
                               self._hardware_id)
            )
        self._publish(
            self.pub_diag,
            M.diagnostic_array(statuses, self.get_clock().now().to_msg()),
        )


class EstimatorNode(EstimatorCore, Node):
    """Rotor speed and harmonic loads in; root loads, deflections, frequencies out."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_state()
        self._refused = False
        try:
            self._load()
        except ConfigError as exc:
            self.get_logger().fatal(f"invalid configuration: {exc}")
            raise
        self.add_on_set_parameters_callback(self._on_set_parameters)
        try:
            self._start_io()
        except ConfigError as exc:
            self.get_logger().fatal(f"invalid configuration: {exc}")
            self._stop_io()
            raise

    def destroy_node(self):
        self._stop_io()
        return super().destroy_node()


def main(args=None):
    """``ros2 run rotor_pendulum_ros estimator``: see ``ros.entry``."""
    from .entry import run

    return run(EstimatorNode, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
