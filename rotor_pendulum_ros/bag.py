"""rosbag2-compatible MCAP bags: writing (our recorder, replay output) and message schemas.

Layout as rosbag2 writes it (ROS 2 Jazzy): a folder with ``<name>_0.mcap`` and
``metadata.yaml`` (version 9).  The MCAP file has profile ``ros2``; every channel has
message encoding ``cdr``, a schema named ``pkg/msg/Type`` with encoding ``ros2msg`` whose
data is the type's ``.msg`` text followed by each dependency once, each after a line of 80
``=`` and ``MSG: pkg/Type``; channel metadata ``offered_qos_profiles``; a ``rosbag2``
metadata record; the summary with statistics.  Messages are stored as the CDR bytes the
middleware delivered.

No ROS imports here: the definitions come from the ``share/<pkg>/msg/*.msg`` files of the
installed message packages (the ament index, or the Python prefix of the pip wheels).
"""
from __future__ import annotations

import os
import re
import sys
import threading
import time

import yaml

BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
           "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80

#: QoS profiles as rosbag2 (metadata v9) writes them
RELIABLE = {"history": "keep_last", "depth": 100, "reliability": "reliable", "durability": "volatile"}
BEST_EFFORT = {"history": "keep_last", "depth": 100, "reliability": "best_effort", "durability": "volatile"}
TRANSIENT_LOCAL = {"history": "keep_last", "depth": 1, "reliability": "reliable",
                   "durability": "transient_local"}


class BagError(Exception):
    """A bag cannot be written or read."""


def _search_prefixes():
    out = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(p)
    out.append(sys.prefix)
    return out


def find_msg_file(msgtype):
    """Path of the .msg file of ``pkg/msg/Type`` (or ``pkg/Type``)."""
    pkg, name = _split(msgtype)
    for prefix in _search_prefixes():
        path = os.path.join(prefix, "share", pkg, "msg", f"{name}.msg")
        if os.path.isfile(path):
            return path
    raise BagError(f"no message definition for {pkg}/msg/{name} under {', '.join(_search_prefixes())}")


def _split(msgtype):
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"not a message type: {msgtype!r}")


_FIELD = re.compile(r"^\s*([A-Za-z][\w/]*)(?:<=\d+)?(\[[^\]]*\])?\s+([A-Za-z]\w*)")


def _dependencies(pkg, text):
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if not m:
            continue
        base = m.group(1)
        rest = line[m.end():].lstrip()
        if rest.startswith("="):       # a constant
            continue
        if base in BUILTIN:
            continue
        if base == "Header":
            deps.append(("std_msgs", "Header"))
        elif "/" in base:
            p, n = _split(base)
            deps.append((p, n))
        else:
            deps.append((pkg, base))
    return deps


def message_definition(msgtype):
    """The ros2msg schema text of ``pkg/msg/Type`` as rosbag2 stores it."""
    pkg, name = _split(msgtype)
    with open(find_msg_file(msgtype), encoding="utf-8") as fh:
        root = fh.read()
    seen = set()
    parts = [root.rstrip("\n")]
    stack = list(reversed(_dependencies(pkg, root)))
    order = []
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        with open(find_msg_file(f"{dep[0]}/msg/{dep[1]}"), encoding="utf-8") as fh:
            text = fh.read()
        order.append((dep, text))
        stack.extend(reversed(_dependencies(dep[0], text)))
    for (p, n), text in order:
        parts.append(f"{SEPARATOR}\nMSG: {p}/{n}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


def dump_yaml(obj):
    """YAML text (libyaml's emitter when PyYAML has it: ~10x faster), keys in order."""
    return yaml.dump(obj, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False)


def rosbag2_metadata(filename, topics, t0, t1):
    """The ``rosbag2_bagfile_information`` of a one-file bag; ``topics``: (name, type,
    qos profiles, message count) tuples; t0, t1: first and last log time [ns]."""
    total = sum(t[3] for t in topics)
    return {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": t1 - t0}, "starting_time": {"nanoseconds_since_epoch": t0},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": mt, "serialization_format": "cdr",
                                "offered_qos_profiles": qos, "type_description_hash": ""},
             "message_count": count} for name, mt, qos, count in topics],
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [filename],
        "files": [{"path": filename, "starting_time": {"nanoseconds_since_epoch": t0},
                   "duration": {"nanoseconds": t1 - t0}, "message_count": total}],
        "custom_data": None, "ros_distro": "jazzy"}


def _qos_yaml(profiles):
    full = []
    for p in profiles:
        d = {"history": p["history"], "depth": p["depth"], "reliability": p["reliability"],
             "durability": p["durability"], "deadline": {"sec": 0, "nsec": 0},
             "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "automatic",
             "liveliness_lease_duration": {"sec": 0, "nsec": 0},
             "avoid_ros_namespace_conventions": False}
        full.append(d)
    return full


class BagWriter:
    """Write a rosbag2 bag (MCAP + metadata.yaml).  Thread-safe; ``close()`` is idempotent
    and also runs from ``with`` blocks, so a file is always finished.  Chunks are small
    (32 KiB before compression) so that a file cut short by a crash loses little."""

    def __init__(self, directory, name=None, compression="zstd", chunk_size=32 * 1024):
        from mcap.writer import CompressionType, Writer
        self.directory = os.fspath(directory)
        if os.path.exists(self.directory) and os.listdir(self.directory):
            raise BagError(f"bag folder {self.directory} exists and is not empty")
        try:
            os.makedirs(self.directory, exist_ok=True)
            base = name or os.path.basename(os.path.normpath(self.directory)) or "bag"
            self.filename = f"{base}_0.mcap"
            self.path = os.path.join(self.directory, self.filename)
            self._fh = open(self.path, "wb")
        except OSError as exc:
            raise BagError(f"cannot write a bag at {self.directory}: {exc.strerror}") from None
        comp = CompressionType.NONE
        if compression == "zstd":
            try:
                import zstandard  # noqa: F401  (mcap needs it for zstd chunks)
                comp = CompressionType.ZSTD
            except ImportError:
                comp = CompressionType.NONE
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp)
        try:
            self._writer.start(profile="ros2", library="rotor_pendulum_ros")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            self._fh.close()
            raise BagError(f"cannot write a bag at {self.directory}: {exc.strerror}") from None
        self.error = None
        self._lock = threading.Lock()
        self._schemas = {}
        self._channels = {}          # topic -> (id, type, qos)
        self._counts = {}
        self._t0 = None
        self._t1 = None
        self.closed = False

    def add_topic(self, topic, msgtype, qos=RELIABLE):
        """Register a topic of type ``pkg/msg/Type``; returns its channel id."""
        with self._lock:
            if topic in self._channels:
                return self._channels[topic][0]
            if msgtype not in self._schemas:
                text = message_definition(msgtype)
                self._schemas[msgtype] = self._writer.register_schema(
                    name=msgtype, encoding="ros2msg", data=text.encode("utf-8"))
            qos_list = _qos_yaml([qos])
            cid = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
                metadata={"offered_qos_profiles": dump_yaml(qos_list)})
            self._channels[topic] = (cid, msgtype, qos_list)
            self._counts[topic] = 0
            return cid

    def write(self, topic, data, log_time_ns=None, publish_time_ns=None):
        """Append the serialised (CDR) message ``data`` on ``topic``."""
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            if self.closed or self.error is not None:
                return False
            cid = self._channels[topic][0]
            try:
                self._writer.add_message(channel_id=cid, log_time=t, data=bytes(data),
                                         publish_time=t if publish_time_ns is None else int(publish_time_ns),
                                         sequence=self._counts[topic])
            except OSError as exc:            # disk full: stop recording, keep the caller alive
                self.error = f"writing {self.path} failed: {exc.strerror}"
                return False
            self._counts[topic] += 1
            self._t0 = t if self._t0 is None else min(self._t0, t)
            self._t1 = t if self._t1 is None else max(self._t1, t)
        return True

    @property
    def counts(self):
        return dict(self._counts)

    def metadata(self):
        t0 = self._t0 or 0
        t1 = self._t1 if self._t0 is not None else t0
        return {"rosbag2_bagfile_information": rosbag2_metadata(
            self.filename, [(topic, mt, qos, self._counts[topic]) for topic, (_, mt, qos) in self._channels.items()],
            t0, t1)}

    def close(self):
        """Finish the MCAP file (summary, statistics) and write metadata.yaml."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            meta = self.metadata()
            text = dump_yaml(meta)
            try:
                self._writer.add_metadata("rosbag2", {"serialized_metadata":
                                                      dump_yaml(meta["rosbag2_bagfile_information"])})
                self._writer.finish()
                with open(os.path.join(self.directory, "metadata.yaml"), "w", encoding="utf-8") as fh:
                    fh.write(text)
            except OSError as exc:
                self.error = self.error or f"finishing {self.path} failed: {exc.strerror}"
            finally:
                self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
