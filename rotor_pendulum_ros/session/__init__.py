"""The estimator's session, shared by the node and replay (no ROS here).

``session.inputs``: the input rules; ``session.session``: :class:`Session`, the state and
the rules (schedules, rejections, status records); ``session.live``:
:class:`LiveSession`, the node's threads around a session.
"""

from .session import Session, Status

__all__ = ["Session", "Status"]
