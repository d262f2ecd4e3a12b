"""ros2msg schema text and type hashes of the message types the project records.

From the ``rosbags`` type store of ROS 2 Jazzy (pure Python; no ROS installation and no
``share/*/msg`` files needed): ``generate_msgdef`` gives the root definition followed by each
dependency once, each after a line of 80 ``=`` and ``MSG: pkg/Type`` -- the layout rosbag2
stores in an MCAP schema (encoding ``ros2msg``) -- and ``hash_rihs01`` the
``type_description_hash`` rosbag2 writes to ``metadata.yaml``.
"""

from __future__ import annotations

import functools

from ..core.errors import RotorPendulumError

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"


class MessageTypeError(RotorPendulumError):
    """A message type the type store does not know."""


@functools.lru_cache(maxsize=1)
def _store():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MessageTypeError(
            "the Python package 'rosbags' is needed for message definitions "
            "(pip install rosbags)"
        ) from None
    return get_typestore(Stores.ROS2_JAZZY)


@functools.lru_cache(maxsize=None)
def message_definition(msgtype):
    """The ros2msg schema text of ``pkg/msg/Type`` as rosbag2 stores it."""
    try:
        text, _ = _store().generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # rosbags raises its own error types for unknown names
        raise MessageTypeError(
            f"no message definition for {msgtype!r} in the ROS 2 Jazzy type store "
            f"({type(exc).__name__})"
        ) from None
    return text


@functools.lru_cache(maxsize=None)
def type_hash(msgtype):
    """The RIHS01 type-description hash of ``pkg/msg/Type`` (metadata.yaml)."""
    try:
        return _store().hash_rihs01(msgtype)
    except Exception:
        return ""
