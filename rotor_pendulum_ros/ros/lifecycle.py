"""The managed (lifecycle) estimator ``managed_estimator``: ``rclpy.lifecycle``.

The node starts unconfigured with every parameter declared (blade data settable, so that
it can change between configure cycles without a restart):

* configure: reads and validates the configuration and builds the estimator and its
  session (a broken rule fails the transition with the reason logged; the node stays
  unconfigured);
* activate: publishers, subscriptions, timers, the recorder and the live session start;
* deactivate: they stop (the estimator and its session stay);
* cleanup: the session is released; shutdown: everything is.

Driven through the standard lifecycle services (``<node>/change_state``, ``get_state``), as
``ros2 lifecycle set <node> configure`` calls them.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from ..contract import NODE_NAME
from ..core.errors import ConfigError, RotorPendulumError
from . import qos as Q
from .node import EstimatorCore
from .params import declare_all, is_live, plain, type_rule, value_of


class ManagedEstimatorNode(EstimatorCore, LifecycleNode):
    """The estimator as a managed node (see the module docstring)."""

    _READ_ONLY = "read-only while configured: cleanup, set it, then configure"
    _REMAKE = "cleanup and configure again"

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._init_state()
        self._configured = False
        # declared once, settable while unconfigured
        self._params = declare_all(self, live_blade=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _settable(self, name):
        return is_live(name) or not self._configured

    def _on_set_parameters(self, params):
        if not self._configured:  # unconfigured: take anything of the schema's type
            for prm in params:
                broken = prm.name in self._params and type_rule(prm.name, plain(prm.value))
                if broken:
                    return self._refuse(f"{prm.name}: {plain(prm.value)!r} {broken}")
            for prm in params:
                if prm.name in self._params:
                    self._params[prm.name] = plain(prm.value)
            return EstimatorCore._on_set_parameters(self, [])
        return EstimatorCore._on_set_parameters(self, params)

    def _create_publisher(self, msg, topic):
        return self.create_lifecycle_publisher(
            msg, topic, Q.profile(topic), qos_overriding_options=Q.overriding_options()
        )

    # -- transitions ---------------------------------------------------------------------------
    def on_configure(self, state):
        """Validate the parameters and build the estimator and its session."""
        try:
            self._params = {name: value_of(self, name) for name in self._params}
            self._configure()
        except RotorPendulumError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._configured = True
        self.get_logger().info(
            f"configured: {len(self.estimator.config.absorbers)} absorber(s), "
            f"{self.estimator.system(0.0).segments.count} segments"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Start the entities and the live session."""
        try:
            self._start_io()
        except ConfigError as exc:
            self.get_logger().error(f"activate failed: {exc}")
            self._stop_io()
            self._destroy_publishers()
            return TransitionCallbackReturn.FAILURE
        return super().on_activate(state)

    def on_deactivate(self, state):
        """Stop the live session and the entities; the session stays."""
        self._stop_io()
        ret = super().on_deactivate(state)
        self._destroy_publishers()
        return ret

    def on_cleanup(self, state):
        """Release the session (the declared parameters stay)."""
        self._configured = False
        self._init_state()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Release everything."""
        if self._active:
            self._stop_io()
            self._destroy_publishers()
        self._configured = False
        self.session = None
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self):
        """Stop what runs, then rclpy's destroy."""
        if self._active:
            self._stop_io()
        return super().destroy_node()
