"""Entry points of the node executables, written so that a signal at any time after the
interpreter starts ends the process with exit status 0.

The handlers for SIGINT and SIGTERM are the first thing installed, before rclpy, numpy
or the node are imported (the import takes a few hundred milliseconds); a signal that
arrives before the node runs ends it as soon as the imports return, one that arrives
later ends the spin loop, which stops the workers, closes the recording and shuts rclpy
down in that order (rclpy's own handlers would invalidate the context under a running
spin).  A configuration the node refuses (an unknown key, a rule broken) is one FATAL
line and exit status 2; a node of the same name already on the graph, exit status 3.
"""

import signal
import sys
import threading

_STOP = threading.Event()
EXIT_CONFIG, EXIT_DUPLICATE = 2, 3


def _on_signal(signum, frame):
    _STOP.set()


def _install():
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _on_signal)
    from ..blas import single_threaded

    single_threaded()  # one BLAS thread: the node, its modal worker (rotor_pendulum_ros.blas)


def run(node_factory, args=None, lifecycle=False):
    """Create the node with ``node_factory()`` and spin until a signal; exit status."""
    _install()
    if _STOP.is_set():
        return 0
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from ..core.errors import ConfigError

    if _STOP.is_set():
        return 0
    refused = _params_files_refused(sys.argv[1:] if args is None else args)
    if refused:
        sys.stderr.write(
            f"[FATAL] [rotor_vibration_estimator]: invalid configuration: {refused}\n"
        )
        return EXIT_CONFIG
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's own argument errors: one line, not its traceback
        text = " ".join(str(exc).split())[:300]
        sys.stderr.write(f"[FATAL] [rotor_vibration_estimator]: invalid arguments: {text}\n")
        return EXIT_CONFIG
    node = None
    code = 0
    try:
        if _STOP.is_set():
            return 0
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not _STOP.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if node.refused:
                code = EXIT_DUPLICATE
                break
        executor.shutdown(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError:
        code = EXIT_CONFIG  # the node has logged the one FATAL line naming the key
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception as exc:  # a signal during shutdown must not turn into a traceback
                sys.stderr.write(
                    f"rotor_vibration_estimator: shutdown: {type(exc).__name__}: {exc}\n"
                )
        rclpy.try_shutdown()
    return code


def _params_files_refused(argv):
    """The rule a ``--params-file`` of ``argv`` breaks (missing, unreadable, not a ROS 2
    parameters file), or None: rcl would end in a traceback from ``rclpy.init``.  Only the
    file is checked here: which sections apply is the node's business once rcl has resolved
    its name (``-r __ns:=/rotor1 -r __node:=est_a`` and a dump's ``/rotor1/est_a:``)."""
    from ..config.build import check_parameters_file
    from ..core.errors import RotorPendulumError

    files = [b for a, b in zip(argv, argv[1:]) if a == "--params-file"]
    for path in files:
        try:
            check_parameters_file(path)
        except RotorPendulumError as exc:
            return str(exc)
    return None


def estimator(args=None):
    """``ros2 run rotor_pendulum_ros estimator``."""
    _install()
    if _STOP.is_set():
        return 0
    from .node import EstimatorNode

    return run(EstimatorNode, args)


def managed_estimator(args=None):
    """``ros2 run rotor_pendulum_ros managed_estimator`` (lifecycle node, starts unconfigured)."""
    _install()
    if _STOP.is_set():
        return 0
    from .lifecycle import ManagedEstimatorNode

    return run(ManagedEstimatorNode, args, lifecycle=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(estimator())
