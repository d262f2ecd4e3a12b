"""Record topics to a rosbag2 (MCAP) bag from inside a process: the wire bytes.

``TopicRecorder`` subscribes with ``raw=True`` (the CDR bytes the middleware delivers,
not re-serialised) and appends them to a :class:`rotor_pendulum_ros.bag.BagWriter` with
the receive time as log time and the sender's source timestamp as publish time.  It is
used by the node (parameter ``record_path``), the node tests and the sample-bag tools;
``close()`` finishes the file, and it is called on shutdown and from an ``atexit`` hook so
that SIGINT/SIGTERM leave a complete bag.
"""
from __future__ import annotations

import atexit
import importlib

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag import BEST_EFFORT, RELIABLE, TRANSIENT_LOCAL, BagWriter

#: subscription QoS per topic role: inputs are sensor data, outputs reliable
QOS = {
    "best_effort": (QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                               reliability=ReliabilityPolicy.BEST_EFFORT), BEST_EFFORT),
    "reliable": (QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                            reliability=ReliabilityPolicy.RELIABLE), RELIABLE),
    "transient_local": (QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL), TRANSIENT_LOCAL),
}

#: how the estimator's topics are offered
ROLE = {"rotor_speed": "best_effort", "harmonic_load": "best_effort",
        "harmonic_load/quadrature": "best_effort", "natural_frequencies": "transient_local"}


def message_class(msgtype):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class TopicRecorder:
    """Record ``topics`` ({topic: 'pkg/msg/Type'}) of ``node``'s graph into ``path``."""

    def __init__(self, node, path, topics, roles=None):
        self.node = node
        self.writer = BagWriter(path)
        self._subs = []
        roles = dict(ROLE, **(roles or {}))
        ns = node.get_namespace().rstrip("/")
        for topic, msgtype in topics.items():
            role = roles.get(topic.lstrip("/"), "reliable")
            qos, offered = QOS[role]
            name = topic if topic.startswith("/") else f"{ns}/{topic}"
            self.writer.add_topic(name, msgtype, offered)
            self._subs.append(node.create_subscription(
                message_class(msgtype), topic, self._callback(name), qos, raw=True))
        atexit.register(self.close)

    def _callback(self, name):
        def cb(data, info):
            self.writer.write(name, data, log_time_ns=info.get("received_timestamp") or None,
                              publish_time_ns=info.get("source_timestamp") or None)
        return cb

    @property
    def counts(self):
        return self.writer.counts

    @property
    def path(self):
        return self.writer.directory

    def close(self):
        for s in self._subs:
            try:
                self.node.destroy_subscription(s)
            except Exception:
                pass
        self._subs = []
        self.writer.close()
