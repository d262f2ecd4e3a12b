"""Record topics to a rosbag2 (MCAP) bag from inside a process: the wire bytes.

``TopicRecorder`` subscribes with ``raw=True`` (the CDR bytes the middleware delivers, not
re-serialised) and appends them to a :class:`rotor_pendulum_ros.io.bag.BagWriter` with the
receive time as log time and the sender's source timestamp as publish time.

* Names are recorded as they are on the graph: each topic is resolved by the node
  (``Node.resolve_topic_name``: its namespace and the remapping rules of the command line),
  exactly as the node's own publishers and subscriptions are.
* ``offered_qos_profiles`` are what the publishers on the graph offer
  (``get_publishers_info_by_topic`` when the topic's first message arrives): the recording
  node's own publishers exactly as they were made (the contract's, ``contract.ROLES``,
  with the params file's ``qos_overrides``), other nodes' as the graph reports them
  (reliability, durability; the rmw reports neither history nor queue depth: ``unknown``
  and 0, as rosbag2 records them); a topic that stays silent gets the table's profile.
* The subscription is compatible with every publisher of the table (same reliability and
  durability) with a deep queue, so the recorder does not drop a burst the node takes.
* The callbacks and :meth:`TopicRecorder.record_sent` only queue what they are given; a
  thread of the recorder's own encodes the node's messages and writes them (the MCAP
  writer's packing, its chunk compression and flushes would otherwise hold up the
  executor and the estimate's publisher, and the inputs with them).  The queue holds what
  the thread has not written yet, at most ``QUEUE_LIMIT`` messages (a disk that stalls):
  beyond, messages are counted as dropped and :attr:`TopicRecorder.error` says so.
* The writer finishes a chunk every second (``flush_period``), so a SIGKILL loses at most
  the last second of messages; ``close()`` writes what is queued, finishes the file and is
  also called from an ``atexit`` hook.
"""

from __future__ import annotations

import atexit
import collections
import importlib
import threading
import time

from ..contract import offered
from ..io.bag import BagWriter
from ..io.msgdefs import message_definition, type_hash
from . import qos as Q


#: messages received or sent that the writer thread may be behind by (about 60 MB of
#: the node's messages); more are dropped, counted and reported
QUEUE_LIMIT = 200_000
#: how long closing waits for the writer thread to write what is queued [s]
CLOSE_WAIT = 30.0


def message_class(msgtype):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class TopicRecorder:
    """Record ``topics`` ({topic or role: 'pkg/msg/Type'}, relative names resolved by
    ``node``) of ``node``'s graph into the bag folder ``path``.

    ``sent``: topics this process publishes itself; they are not subscribed back (a
    subscription in the publishing process may drop a burst its executor has no time
    for) but recorded whole as they are sent (:meth:`record_sent`).
    ``profiles``: {role: profile} of the recording node's own publishers as they were
    made (``qos_overrides`` applied); the contract's where a role is not given.
    """

    def __init__(self, node, path, topics, flush_period=1.0, sent=(), profiles=None):
        self.node = node
        self._own = dict(profiles or {})
        self.writer = BagWriter(path, flush_period=flush_period)
        self._subs = []
        self._lock = threading.Lock()
        self._pending = {}  # resolved name -> (msgtype, role): not registered yet
        self.names = {}  # role -> resolved name
        # (resolved name, CDR bytes or a message to encode, log time, publish time), in the
        # order received or sent; written by the writer thread
        self._queue: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._closing = False
        self.dropped = 0  # messages not recorded: the queue was full
        # the schemas now, not at each topic's first message in the executor's callback,
        # where loading the type store (about 0.13 s) would hold up the inputs
        for msgtype in set(topics.values()):
            message_definition(msgtype)
            type_hash(msgtype)
        for role, msgtype in topics.items():
            name = node.resolve_topic_name(role)
            self.names[role] = name
            if role in sent:
                self.writer.add_topic(name, msgtype, [self._offered(role)])
                continue
            self._pending[name] = (msgtype, role)
            profile = offered(role.lstrip("/"))
            sub_qos = Q.rclpy_profile(
                profile, depth=10 if profile["durability"] == "transient_local" else 1000
            )
            self._subs.append(
                node.create_subscription(
                    message_class(msgtype), role, self._callback(name), sub_qos, raw=True
                )
            )
        self._thread = threading.Thread(target=self._write_loop, name="bag-write", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    def _write_loop(self):
        q = self._queue
        while True:
            self._wake.wait(0.1)
            self._wake.clear()
            while q:
                name, data, log_ns, pub_ns = q.popleft()
                if not isinstance(data, (bytes, bytearray, memoryview)):
                    data = wire_bytes(data)
                if not self.writer.has_topic(name):
                    self._register(name)
                self.writer.write(name, data, log_time_ns=log_ns, publish_time_ns=pub_ns)
            if self._closing:
                return

    def _register(self, name):
        """Register a topic with the QoS its publishers offer (the table's if none is seen)."""
        with self._lock:
            entry = self._pending.pop(name, None)
        if entry is None:
            return
        msgtype, role = entry
        profiles = []
        me = (self.node.get_name(), self.node.get_namespace())
        try:
            for info in self.node.get_publishers_info_by_topic(name):
                if (info.node_name, info.node_namespace) == me:
                    p = self._offered(role)  # our own publisher: exactly as it was made
                else:
                    p = Q.profile_of_rclpy(info.qos_profile)  # the graph's (depth 0: not reported)
                if p not in profiles:
                    profiles.append(p)
        except Exception:
            profiles = []
        self.writer.add_topic(name, msgtype, profiles or [self._offered(role)])

    def _offered(self, role):
        return self._own.get(role) or offered(role.lstrip("/"))

    def _callback(self, name):
        def cb(data, info):
            if len(self._queue) >= QUEUE_LIMIT:
                self.dropped += 1
                return
            self._queue.append((
                name,
                data,
                info.get("received_timestamp") or None,
                info.get("source_timestamp") or None,
            ))
            self._wake.set()

        return cb

    def record_sent(self, role, msg):
        """Record the message ``msg`` this process has just published on ``role`` (one of
        the recorder's ``sent`` topics; its CDR bytes, or the message, which the writer
        thread encodes with :func:`wire_bytes`: it is not changed after its publication);
        log time = send time."""
        if len(self._queue) >= QUEUE_LIMIT:
            self.dropped += 1
            return
        now = time.time_ns()
        self._queue.append((self.names[role], msg, now, now))
        self._wake.set()

    @property
    def error(self):
        """Why the recording is incomplete (the writer's failure, messages dropped), or None."""
        if self.writer.error:
            return self.writer.error
        if self.dropped:
            return (
                f"the bag's writer fell {QUEUE_LIMIT} messages behind (a stalled disk?): "
                f"{self.dropped} dropped"
            )
        return None

    @property
    def queued(self):
        """Messages received or sent and not written yet."""
        return len(self._queue)

    @property
    def counts(self):
        """Messages recorded per resolved topic name (0 for a topic not heard yet)."""
        return {**{n: 0 for n in self.names.values()}, **self.writer.counts}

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
        self._closing = True
        self._wake.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            # everything queued is written before the file is finished; a disk that does
            # not take it in CLOSE_WAIT is left with what it has (the rest counted dropped)
            self._thread.join(CLOSE_WAIT)
            if self._thread.is_alive():
                self.dropped += len(self._queue)
        if not self.writer.closed:
            for name in list(self._pending):
                self._register(name)
        self.writer.close()


def wire_bytes(msg):
    """The CDR bytes of one of the node's own messages (JointState, WrenchStamped,
    DiagnosticArray) by ``io.cdr``'s encoders, for the recording: rclpy's
    ``serialize_message`` leaves a few bytes past the end of some messages (a JointState
    with empty arrays: 92 bytes for 84), which ``rosbags`` refuses to read."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from ..io import cdr

    h = msg.header
    ns = int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)
    if isinstance(msg, JointState):
        return cdr.encode_joint_state(
            ns, h.frame_id, list(msg.name), list(msg.position), list(msg.velocity),
            list(msg.effort),
        )
    if isinstance(msg, WrenchStamped):
        f, t = msg.wrench.force, msg.wrench.torque
        return cdr.encode_wrench_stamped(ns, h.frame_id, (f.x, f.y, f.z), (t.x, t.y, t.z))
    if isinstance(msg, DiagnosticArray):
        return cdr.encode_diagnostic_array(
            ns,
            [
                {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                 else int(s.level), "name": s.name, "message": s.message,
                 "hardware_id": s.hardware_id, "values": {kv.key: kv.value for kv in s.values}}
                for s in msg.status
            ],
            h.frame_id,
        )
    raise TypeError(f"no CDR encoder for {type(msg).__name__}")
