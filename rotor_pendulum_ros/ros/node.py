"""ROS 2 node ``rotor_vibration_estimator``: a thin adapter over ``core.estimator``.

Inputs are coalesced: the subscription callbacks only validate and store the newest
message and wake a worker thread, which computes on the newest inputs and publishes; a
second worker recomputes the natural frequencies when the rotor speed has moved by more
than ``frequency_tolerance``.  The executor therefore never waits for numerics.

Run it with ``ros2 run rotor_pendulum_ros estimator --ros-args --params-file X.yaml``
(without a params file it runs the embedded default, the paper's Table 2 case).
"""
from __future__ import annotations

import math
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core import _flat, paper
from ..core.config import REQUIRED, SCHEMA, schema_entry
from ..core.errors import ConfigError, InputError, RotorPendulumError
from ..core.estimator import ERROR, OK, WARN, Estimator
from ..core.inputs import InputState
from .. import outputs
from ..io.msgdefs import DIAGNOSTIC_ARRAY, JOINT_STATE, WRENCH_STAMPED
from . import messages as M
from . import qos as Q

NODE_NAME = "rotor_vibration_estimator"

#: keys a parameter set may change at run time (they rebuild the model)
LIVE_SUFFIXES = (".station", ".length", ".mass")
LIVE_KEYS = {"excitation.harmonic", "excitation.frequency", "harmonic_load_station",
             "frequency_tolerance", "resonance_margin", "max_frequency", "max_rotor_speed"}

NODE_PARAMETERS = [
    # name, default, description, read_only
    ("rotor_joint", "main_rotor", "JointState joint whose velocity is the rotor speed [rad/s]", True),
    ("frame_id", "blade_root", "frame of the published root loads", True),
    ("harmonic_load_station", float("nan"),
     "station of the load on harmonic_load [m]; NaN = the config's first point load, else the tip", False),
    ("frequency_tolerance", 0.5, "recompute natural frequencies when Omega moved more than this [rad/s]", False),
    ("resonance_margin", 0.05, "WARN when the excitation is within this fraction of a natural frequency", False),
    ("max_rotor_speed", float("nan"),
     "rotor speeds above this are rejected as faults [rad/s]; NaN = twice rotor_speed (at least 10)", False),
    ("diagnostics_period", 1.0, "period of /diagnostics [s]", True),
    ("record_path", "", "if set, record inputs and outputs to this rosbag2 (MCAP) folder", True),
]

OUTPUT_TOPICS = {"root_loads/real": WRENCH_STAMPED, "root_loads/imag": WRENCH_STAMPED,
                 "pendulum_deflection/real": JOINT_STATE, "pendulum_deflection/imag": JOINT_STATE,
                 "natural_frequencies": JOINT_STATE, "/diagnostics": DIAGNOSTIC_ARRAY}
INPUT_TOPICS = {"rotor_speed": JOINT_STATE, "harmonic_load": WRENCH_STAMPED,
                "harmonic_load/quadrature": WRENCH_STAMPED}


def _qos(role):
    return Q.rclpy_profile(Q.offered(role))


def _range_descriptor(entry, read_only, doc_extra=""):
    d = ParameterDescriptor(description=f"{entry.doc} [{entry.unit}] ({entry.rule}){doc_extra}",
                            read_only=read_only, dynamic_typing=False)
    if entry.kind == "double" and entry.rule.startswith((">= 0", "> 0")):
        d.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=1e12, step=0.0)]
    if entry.kind == "int" and entry.rule.startswith(">= 1"):
        d.integer_range = [IntegerRange(from_value=1, to_value=1000, step=1)]
    return d


def _is_live(key):
    return key in LIVE_KEYS or (key.startswith("absorbers.") and key.endswith(LIVE_SUFFIXES))


class EstimatorNode(Node):
    """Rotor speed and harmonic loads in; root loads, deflections, frequencies out."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.Lock()
        self._publish_lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._stop = False
        self.stats = {"rotor_speed_in": 0, "harmonic_load_in": 0, "quadrature_in": 0, "rejected": 0,
                      "computations": 0, "outputs": 0, "coalesced": 0, "modal_computations": 0}
        self._reasons = {}
        self._last_rejection = ""
        self._recent_rejections = 0
        self._params = self._declare_all()
        try:
            self.estimator = Estimator.from_parameters(self._core_params(self._params), source="parameters")
        except ConfigError as exc:
            self.get_logger().fatal(f"invalid configuration: {exc}")
            raise
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._joint = self.get_parameter("rotor_joint").value
        self._frame = self.get_parameter("frame_id").value
        # newest inputs (the rules are the core's, shared with replay)
        self.inputs = InputState(self._joint)
        self._dirty = False
        self._modal_request = None
        self._generation = 0
        self._status = (OK, "waiting for rotor speed", {})
        # outputs
        self.pub_root = {p: self.create_publisher(WrenchStamped, f"root_loads/{p}", _qos(f"root_loads/{p}"))
                         for p in ("real", "imag")}
        self.pub_defl = {p: self.create_publisher(JointState, f"pendulum_deflection/{p}",
                                                  _qos(f"pendulum_deflection/{p}")) for p in ("real", "imag")}
        self.pub_modes = self.create_publisher(JointState, "natural_frequencies", _qos("natural_frequencies"))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", _qos("/diagnostics"))
        self.recorder = None
        path = self.get_parameter("record_path").value
        if path:
            from .recorder import TopicRecorder
            try:
                self.recorder = TopicRecorder(self, path, {**INPUT_TOPICS, **OUTPUT_TOPICS})
            except Exception as exc:
                self.get_logger().fatal(f"record_path: {path!r} is invalid: {exc}")
                raise ConfigError("record_path", path, str(exc)) from None
        # inputs: sensor-data QoS (best effort), with a queue deep enough that a burst at
        # 1 kHz is taken whole and coalesced here rather than dropped by the middleware
        self.create_subscription(JointState, "rotor_speed", self._on_rotor_speed, _qos("rotor_speed"))
        self.create_subscription(WrenchStamped, "harmonic_load", self._on_load, _qos("harmonic_load"))
        self.create_subscription(WrenchStamped, "harmonic_load/quadrature", self._on_quadrature,
                                 _qos("harmonic_load/quadrature"))
        self._diag_timer = self.create_timer(self.get_parameter("diagnostics_period").value,
                                             self._publish_diagnostics)
        self._last_diag = 0.0
        from ..workers import ModalWorker
        self._modal_worker = ModalWorker()
        self._modal_busy = False
        self._workers = [threading.Thread(target=self._estimate_loop, name="estimate", daemon=True),
                         threading.Thread(target=self._modal_loop, name="modes", daemon=True)]
        for t in self._workers:
            t.start()
        self.get_logger().info(
            f"estimating for {len(self.estimator.config.absorbers)} absorber(s), load at "
            f"{self.estimator.settings.harmonic_load_station:.4g} m, "
            f"excitation {'%.4g rad/s' % self.estimator.config.frequency if self.estimator.config.frequency > 0 else '%d/rev' % self.estimator.config.harmonic}")

    # -- parameters ------------------------------------------------------------------------
    def _declare_all(self):
        overrides = {name: p.value for name, p in getattr(self, "_parameter_overrides", {}).items()}
        user_config = any(k.startswith("blade.") for k in overrides)
        base = {} if user_config else _flat(paper.cases()[paper.DEFAULT_CASE])
        values = dict(base)
        values.update(overrides)
        declared = {}

        def declare(key, entry_kind, value, descriptor):
            if entry_kind == "double" and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if entry_kind == "double[]" and isinstance(value, (list, tuple)):
                value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
            if entry_kind == "int" and isinstance(value, float) and value.is_integer():
                value = int(value)
            if value is None:
                return
            try:
                self.declare_parameter(key, value, descriptor, ignore_override=True)
            except Exception as exc:  # type errors of a params file: name the key
                raise ConfigError(key, value, f"cannot be declared as {entry_kind} ({type(exc).__name__})") from None
            declared[key] = self.get_parameter(key).value

        for entry in SCHEMA:
            if "<name>" in entry.name:
                continue
            key = entry.name
            if key not in values:
                if entry.default is REQUIRED:
                    raise ConfigError(key, "<missing>", "is required")
                values[key] = entry.default if entry.default != [] else None
            declare(key, entry.kind, values[key], _range_descriptor(entry, not _is_live(key)))
        for group in ("absorbers", "loads"):
            for name in declared.get(f"{group}.names") or []:
                prefix = f"{group}.{name}."
                keys = {k for k in values if k.startswith(prefix)}
                for entry in SCHEMA:
                    if entry.name.startswith(f"{group}.<name>."):
                        k = prefix + entry.name.split(".")[-1]
                        if k in values:
                            keys.add(k)
                for k in sorted(keys):
                    entry = schema_entry(k)
                    if entry is None:
                        raise ConfigError(k, values[k], "is not a known key (see the README's table)")
                    kind = entry.kind
                    if " or " in kind:
                        kind = "double[]" if isinstance(values[k], (list, tuple)) else "double"
                    declare(k, kind, values[k], _range_descriptor(entry, not _is_live(k)))
        for name, default, doc, ro in NODE_PARAMETERS:
            v = values.get(name, default)
            kind = "double" if isinstance(default, float) else "string"
            declare(name, kind, v, ParameterDescriptor(description=doc, read_only=ro))
        unknown = [k for k in overrides if k not in declared and k != "use_sim_time"]
        for k in unknown:
            self.get_logger().warn(f"parameter {k} is not used by {NODE_NAME}")
        return declared

    @staticmethod
    def _core_params(params):
        p = dict(params)
        for key in ("harmonic_load_station", "max_rotor_speed"):
            v = p.get(key)
            if v is None or (isinstance(v, float) and math.isnan(v)):
                p.pop(key, None)
        for k in ("rotor_joint", "frame_id", "diagnostics_period", "record_path"):
            p.pop(k, None)
        return p

    def _on_set_parameters(self, params):
        changes = {}
        for prm in params:
            if prm.name not in self._params:
                return SetParametersResult(successful=False, reason=f"{prm.name}: unknown parameter")
            if not _is_live(prm.name):
                return SetParametersResult(successful=False,
                                           reason=f"{prm.name}: read-only (restart the node to change it)")
            v = prm.value
            if isinstance(v, int) and not isinstance(v, bool) and isinstance(self._params[prm.name], float):
                v = float(v)
            changes[prm.name] = v
        try:
            merged = dict(self._params)
            merged.update(changes)
            new = Estimator.from_parameters(self._core_params(merged), source="parameters")
        except RotorPendulumError as exc:
            self._reject(str(exc), log=True)
            return SetParametersResult(successful=False, reason=str(exc))
        with self._publish_lock, self._lock:
            new.modal = None
            self.estimator = new
            self._params = merged
            self._generation += 1
            self._dirty = self.inputs.speed is not None
            self._modal_request = self.inputs.speed
            self._wake.notify_all()
        self.get_logger().info(f"re-tuned: {', '.join(f'{k}={v}' for k, v in changes.items())}")
        return SetParametersResult(successful=True)

    # -- inputs ----------------------------------------------------------------------------
    def _reject(self, reason, log=True):
        with self._lock:
            self.stats["rejected"] += 1
            self._recent_rejections += 1
            key = reason.split(":", 1)[0]
            self._reasons[key] = self._reasons.get(key, 0) + 1
            self._last_rejection = reason
        if log:
            self.get_logger().warn(f"rejected: {reason}", throttle_duration_sec=1.0)
        now = time.monotonic()
        if now - self._last_diag > 0.1:
            self._publish_diagnostics()

    def _stamp(self, header):
        ns = M.stamp_ns(header.stamp)
        return ns if ns > 0 else self.get_clock().now().nanoseconds

    def _on_rotor_speed(self, msg):
        ns = self._stamp(msg.header)
        try:
            with self._lock:
                self.stats["rotor_speed_in"] += 1
                self.inputs.on_rotor_speed(msg.name, msg.velocity, ns, self.estimator)
                if self._dirty:
                    self.stats["coalesced"] += 1
                self._dirty = True
                self._modal_request = self.inputs.speed
                self._wake.notify_all()
        except InputError as exc:
            self._reject(str(exc))

    def _on_load(self, msg, quadrature=False):
        ns = self._stamp(msg.header)
        f, t = msg.wrench.force, msg.wrench.torque
        try:
            with self._lock:
                self.stats["quadrature_in" if quadrature else "harmonic_load_in"] += 1
                self.inputs.on_load((f.x, f.y, f.z), (t.x, t.y, t.z), ns, quadrature)
                if self._dirty:
                    self.stats["coalesced"] += 1
                self._dirty = True
                self._wake.notify_all()
        except InputError as exc:
            self._reject(str(exc))

    def _on_quadrature(self, msg):
        self._on_load(msg, quadrature=True)

    # -- workers ---------------------------------------------------------------------------
    def _publish(self, pub, msg):
        """Publish from a worker; after a signal the context is gone first: drop quietly."""
        if self._stop or not self.context.ok():
            return False
        try:
            pub.publish(msg)
            return True
        except Exception:
            if self._stop or not self.context.ok():
                return False
            raise

    def _estimate_loop(self):
        while True:
            with self._lock:
                while not self._dirty and not self._stop:
                    self._wake.wait(0.5)
                if self._stop:
                    return
                self._dirty = False
                estimator = self.estimator
                current = self.inputs.current(estimator)
                generation = self._generation
            if current is None:
                continue
            W, load, newest_ns = current
            stamp = M.time_msg(newest_ns)
            try:
                est = estimator.estimate(W, load)
            except InputError as exc:
                with self._lock:
                    self._status = (WARN if W == 0.0 else ERROR, str(exc), {"rotor_speed_rad_s": W})
                if W != 0.0:
                    self._reject(str(exc))
                continue
            except Exception as exc:  # never die on numerics
                self._reject(f"estimate: {type(exc).__name__}: {exc}")
                continue
            # check and publish under the publish lock, which a re-tune takes to swap the
            # model: a result of a replaced model is never published, and the input
            # callbacks (which take only self._lock) are never held up by publishing.
            # Root loads first: they are what a controller waits for.
            with self._publish_lock:
                with self._lock:
                    self.stats["computations"] += 1
                    stale = generation != self._generation
                if stale:
                    continue
                for pub, msg in zip((self.pub_root["real"], self.pub_root["imag"]),
                                    M.root_load_wrenches(est, self._frame, stamp)):
                    self._publish(pub, msg)
                if est.pendulum_angles:
                    for pub, msg in zip((self.pub_defl["real"], self.pub_defl["imag"]),
                                        M.deflection_states(est, self._frame, stamp)):
                        self._publish(pub, msg)
            with self._lock:
                self.stats["outputs"] += 1
                changed = est.level != self._status[0]
                self._status = (est.level, est.message, est.values)
            if changed:
                self._publish_diagnostics()

    def _modal_loop(self):
        """Ask the modal worker process for natural frequencies whenever the rotor speed
        has moved by more than ``frequency_tolerance`` since the last result."""
        while True:
            with self._lock:
                while self._modal_request is None and not self._stop:
                    self._wake.wait(0.5)
                if self._stop:
                    return
                W, ns = self._modal_request
                self._modal_request = None
                estimator = self.estimator
                params = self._core_params(self._params)
                generation = self._generation
            last = estimator.modal
            if last is not None and abs(W - last.rotor_speed) <= estimator.settings.frequency_tolerance:
                continue
            try:
                modal = self._modal_worker.compute(params, W)
            except Exception as exc:
                if self._stop:
                    return
                self._reject(f"natural_frequencies: {type(exc).__name__}: {exc}")
                continue
            with self._lock:
                if generation != self._generation:
                    self._modal_request = self.inputs.speed      # parameters changed meanwhile
                    continue
                estimator.modal = modal
                self.stats["modal_computations"] += 1
            self._publish(self.pub_modes, M.natural_frequency_state(modal, self._frame, M.time_msg(ns)))

    # -- diagnostics -----------------------------------------------------------------------
    def _publish_diagnostics(self):
        if self._stop or not self.context.ok():
            return
        with self._lock:
            self._last_diag = time.monotonic()
            recent = self._recent_rejections
            self._recent_rejections = 0
            level, message, values = self._status
            stats = dict(self.stats)
            reasons = dict(self._reasons)
            last = self._last_rejection
        inputs = outputs.status(
            f"{NODE_NAME}: inputs", ERROR if recent else OK,
            f"rejected {recent} input(s): {last}" if recent else "inputs OK",
            {**stats, "rejected_recent": recent, "last_rejection": last,
             **{f"rejected[{k}]": v for k, v in reasons.items()}}, "rotor_blade")
        estimate = outputs.status(f"{NODE_NAME}: estimate", level, message, values, "rotor_blade")
        self._publish(self.pub_diag, M.diagnostic_array([inputs, estimate], self.get_clock().now().to_msg()))

    def destroy_node(self):
        with self._lock:
            self._stop = True
            self._wake.notify_all()
        self._modal_worker.shutdown()
        for t in self._workers:
            t.join(timeout=5.0)
        if self.recorder is not None:
            self.recorder.close()
            counts = self.recorder.counts
            msg = (f"recording closed: {self.recorder.path}: "
                   + ", ".join(f"{k} {v}" for k, v in counts.items()))
            if self.recorder.writer.error:
                msg += f" (incomplete: {self.recorder.writer.error})"
            sys.stderr.write(msg + "\n")
        return super().destroy_node()


def main(args=None):
    """Entry point of ``ros2 run rotor_pendulum_ros estimator``; exit status 0 on SIGINT/SIGTERM.

    The node handles the two signals itself: they only end the spin loop, which then
    stops the workers, closes the recording and shuts rclpy down in that order (rclpy's own
    handlers would invalidate the context under a running spin).
    """
    import signal
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        node = EstimatorNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        sys.stderr.write(f"{NODE_NAME}: error: {exc}\n")
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s_, h in old.items():
            signal.signal(s_, h)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
