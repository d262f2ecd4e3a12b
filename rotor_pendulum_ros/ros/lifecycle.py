"""The managed (lifecycle) estimator ``managed_estimator``: ``rclpy.lifecycle``.

The node starts unconfigured with every parameter declared (blade data settable, so that
it can change between configure cycles without a restart):

* configure: reads and validates the configuration and builds the estimator (a broken
  rule fails the transition with the reason logged; the node stays unconfigured);
* activate: publishers, subscriptions, timers, the recorder and the workers start;
* deactivate: they stop (the estimator and its model stay);
* cleanup: the estimator is released; shutdown: everything is.

Driven through the standard lifecycle services (``<node>/change_state``, ``get_state``), as
``ros2 lifecycle set <node> configure`` calls them.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from ..core.config import NODE_NAME
from ..core.errors import ConfigError, RotorPendulumError
from ..core.estimator import Estimator
from .node import EstimatorCore
from .params import core_params, declare_all, is_live, plain


class ManagedEstimatorNode(EstimatorCore, LifecycleNode):
    """The estimator as a managed node (see the module docstring)."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_state()
        self._refused = False
        self._configured = False
        self._params = declare_all(
            self, live_blade=True
        )  # declared once, settable while unconfigured
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _settable(self, name):
        return is_live(name) or not self._configured

    def _on_set_parameters(self, params):
        if not self._configured:  # unconfigured: take anything the schema has
            for prm in params:
                if prm.name in self._params:
                    self._params[prm.name] = plain(prm.value)
            return EstimatorCore._on_set_parameters(self, [])
        return EstimatorCore._on_set_parameters(self, params)

    def _create_publisher(self, msg, topic):
        from .node import _qos

        return self.create_lifecycle_publisher(msg, topic, _qos(topic))

    # -- transitions ---------------------------------------------------------------------------
    def on_configure(self, state):
        try:
            self._params = {name: plain(self.get_parameter(name).value) for name in self._params}
            self.estimator = Estimator.from_parameters(
                core_params(self._params), source="parameters"
            )
            self._joint = self.get_parameter("rotor_joint").value
            self._frame = self.get_parameter("frame_id").value
            hw = self.get_parameter("hardware_id").value
            ns = self.get_namespace()
            self._hardware_id = (
                hw or (ns.strip("/") if ns != "/" else "") or self.estimator.config.blade.name
            )
            self._fqn = self.get_fully_qualified_name()
            from ..core.inputs import InputState

            self.inputs = InputState(
                self._joint, max_lead_ns=int(self.estimator.settings.max_stamp_lead * 1e9)
            )
            self._schedule = self.estimator.schedule()
        except RotorPendulumError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._configured = True
        self.get_logger().info(
            f"configured: {len(self.estimator.config.absorbers)} absorber(s), "
            f"{self.estimator._model(0).segments.count} segments"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        try:
            self._start_io()
        except ConfigError as exc:
            self.get_logger().error(f"activate failed: {exc}")
            self._stop_io()
            self._destroy_publishers()
            return TransitionCallbackReturn.FAILURE
        return super().on_activate(state)

    def on_deactivate(self, state):
        self._stop_io()
        ret = super().on_deactivate(state)
        self._destroy_publishers()
        return ret

    def on_cleanup(self, state):
        self.estimator = None
        self._configured = False
        self._init_state_keep()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        if self._active:
            self._stop_io()
            self._destroy_publishers()
        self.estimator = None
        self._configured = False
        return TransitionCallbackReturn.SUCCESS

    def _init_state_keep(self):
        """Fresh run-time state for the next configure (the declared parameters stay)."""
        params = self._params
        self._init_state()
        self._params = params

    def destroy_node(self):
        if self._active:
            self._stop_io()
        return super().destroy_node()
