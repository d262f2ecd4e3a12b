"""rosbag2 bags: a folder with MCAP files and ``metadata.yaml`` (ROS 2 Jazzy, version 9).

Writing (:class:`BagWriter`, used by the node's recorder, replay and reindex) goes through
``mcap.writer.Writer``: profile ``ros2``, channels with message encoding ``cdr`` and the
``offered_qos_profiles`` the publishers offer, schemas ``pkg/msg/Type`` with encoding
``ros2msg`` (text and type hash from :mod:`.msgdefs`), zstd chunks, the summary with
statistics and a ``rosbag2`` metadata record; ``metadata.yaml`` is written when the file
is finished.  A background flush finishes the chunk in progress every ``flush_period``
seconds, so a process killed without warning loses at most the messages of the last period.

Reading (:class:`BagReader`, used by replay, reindex and the campaign) takes every file of
the bag and yields its messages in log-time order, reading past damage:

* the records are located by their 9-byte headers (opcode, length) and parsed by the
  ``mcap`` library (``StreamReader`` on the record's bytes; chunks decompressed and their
  CRCs checked by ``mcap.stream_reader.breakup_chunk``);
* a record that cannot be valid (opcode 0 -- a zero-filled region -- or a reserved opcode,
  a length running past the file, a chunk whose header does not add up or whose CRC fails)
  is skipped: the reader resynchronises on the next chunk the summary's chunk index lists,
  else on the next chunk that is plausible and whose CRC checks, and records what it
  skipped (file, byte range, the messages lost where the chunk's message index tells);
* identical messages (same topic, log and publish time, sequence and bytes: a duplicated
  chunk, a file listed twice) are yielded once and counted;
* anything unreadable is a warning, never the end of the other files.

Memory is bounded by the chunks that overlap in time (one or two), not by the bag's length.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import io
import mmap
import os
import stat
import struct
import threading
import time
import zlib

import yaml

from ..core.errors import RotorPendulumError
from .msgdefs import message_definition, type_hash

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = range(1, 8)
OP_DATA_END = 0x0F
#: opcodes of the MCAP specification (0x01-0x0F) and its private range (0x80-0xFF)
VALID_OPCODES = frozenset(range(0x01, 0x10)) | frozenset(range(0x80, 0x100))
COMPRESSIONS = ("", "zstd", "lz4")
#: a chunk larger than this (uncompressed) is taken for damage, not decompressed
MAX_CHUNK_BYTES = 256 * 1024 * 1024
#: metadata.yaml larger than this is refused (a rosbag2 metadata file is a few KiB)
MAX_METADATA_BYTES = 4 * 1024 * 1024
_REC = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


class BagError(RotorPendulumError):
    """A bag cannot be written, or nothing of it can be read."""


# -- metadata -------------------------------------------------------------------------------
def dump_yaml(obj):
    """YAML text (libyaml's emitter when PyYAML has it), keys in order."""
    return yaml.dump(obj, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False)


def qos_profiles(profiles):
    """rosbag2 v9 ``offered_qos_profiles`` (a list of dicts) of profile dicts with
    history, depth, reliability and durability (``ros.qos``), through rosbags."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2.metadata import dump_qos_v9

    zero = QosTime(sec=0, nsec=0)
    qos = [
        Qos(
            history=QosHistory[p["history"].upper()],
            depth=int(p["depth"]),
            reliability=QosReliability[p["reliability"].upper()],
            durability=QosDurability[p["durability"].upper()],
            deadline=zero,
            lifespan=zero,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=zero,
            avoid_ros_namespace_conventions=False,
        )
        for p in profiles
    ]
    return dump_qos_v9(qos)


def rosbag2_metadata(files, topics):
    """``rosbag2_bagfile_information`` (version 9) of a bag.

    ``files``: (relative path, first log time, last log time, message count) per file;
    ``topics``: (name, type, offered QoS list, message count, type hash) per topic.
    """
    t0 = min((f[1] for f in files if f[3]), default=0)
    t1 = max((f[2] for f in files if f[3]), default=t0)
    total = sum(f[3] for f in files)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, t1 - t0)},
        "starting_time": {"nanoseconds_since_epoch": t0},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": mt,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                    "type_description_hash": h,
                },
                "message_count": count,
            }
            for name, mt, qos, count, h in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f[0] for f in files],
        "files": [
            {
                "path": f[0],
                "starting_time": {"nanoseconds_since_epoch": f[1] if f[3] else t0},
                "duration": {"nanoseconds": max(0, f[2] - f[1]) if f[3] else 0},
                "message_count": f[3],
            }
            for f in files
        ],
        "custom_data": None,
        "ros_distro": "jazzy",
    }


def write_metadata(directory, info):
    """Write ``metadata.yaml`` atomically (a temporary file replaced)."""
    path = os.path.join(directory, "metadata.yaml")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(dump_yaml({"rosbag2_bagfile_information": info}))
    os.replace(tmp, path)
    return path


# -- writing --------------------------------------------------------------------------------
class McapFileWriter:
    """One MCAP file written through ``mcap.writer.Writer`` (never over an existing file).
    Thread-safe; ``close()`` is idempotent.

    ``flush_period`` [s]: a background thread finishes the chunk in progress and flushes
    the file at this period (None: only when a chunk is full), so that a SIGKILL loses at
    most the messages of the last period.
    """

    def __init__(self, path, compression="zstd", chunk_size=256 * 1024, flush_period=1.0):
        from mcap.writer import CompressionType, Writer

        self.path = os.fspath(path)
        try:
            self._fh = open(self.path, "xb")
        except OSError as exc:
            raise BagError(f"cannot write {self.path}: {exc.strerror}") from None
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
            compression, CompressionType.NONE
        )
        try:
            self._writer = Writer(self._fh, chunk_size=chunk_size, compression=comp)
            self._writer.start(profile="ros2", library="rotor_pendulum_ros")
            self._fh.flush()
        except Exception as exc:
            self._fh.close()
            raise BagError(f"cannot write {self.path}: {exc}") from None
        self.error = None
        self._lock = threading.Lock()
        self._schemas = {}
        self._channels = {}  # topic -> (id, type, qos list)
        self._counts = {}
        self._t0 = None
        self._t1 = None
        self._dirty = False
        self.closed = False
        self._stop = threading.Event()
        if flush_period:
            threading.Thread(
                target=self._flush_loop, args=(float(flush_period),), name="bag-flush", daemon=True
            ).start()

    def add_topic(self, topic, msgtype, qos, schema=None, message_encoding="cdr", metadata=None):
        """Register ``topic`` of type ``pkg/msg/Type`` offered with ``qos`` (a profile dict
        or a list of them); returns its channel id.  ``schema`` = (encoding, bytes) and
        ``metadata`` copy another file's records (reindex); by default the ros2msg text
        comes from the type store and the metadata holds ``offered_qos_profiles``."""
        with self._lock:
            if topic in self._channels:
                return self._channels[topic][0]
            key = (msgtype,) + (tuple(schema) if schema else ())
            if key not in self._schemas:
                enc, data = (
                    schema if schema else ("ros2msg", message_definition(msgtype).encode("utf-8"))
                )
                self._schemas[key] = self._writer.register_schema(
                    name=msgtype, encoding=enc, data=data
                )
            if metadata is None:
                qos_list = qos_profiles(qos if isinstance(qos, (list, tuple)) else [qos])
                metadata = {"offered_qos_profiles": dump_yaml(qos_list)}
            else:
                qos_list = _qos_of_metadata(metadata)
            cid = self._writer.register_channel(
                topic=topic,
                message_encoding=message_encoding,
                schema_id=self._schemas[key],
                metadata=dict(metadata),
            )
            self._channels[topic] = (cid, msgtype, qos_list)
            self._counts[topic] = 0
            return cid

    def has_topic(self, topic):
        return topic in self._channels

    def write(self, topic, data, log_time_ns=None, publish_time_ns=None, sequence=None):
        """Append the serialised (CDR) message ``data`` on ``topic``; False once the
        writer failed (a full disk) or was closed."""
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            if self.closed or self.error is not None:
                return False
            cid = self._channels[topic][0]
            seq = self._counts[topic] if sequence is None else sequence
            try:
                self._writer.add_message(
                    channel_id=cid,
                    log_time=t,
                    data=bytes(data),
                    publish_time=t if publish_time_ns is None else int(publish_time_ns),
                    sequence=seq & 0xFFFFFFFF,
                )
            except OSError as exc:  # disk full: stop recording, keep the caller alive
                self.error = f"writing {self.path} failed: {exc.strerror}"
                return False
            self._counts[topic] += 1
            self._dirty = True
            if self._t0 is None or t < self._t0:
                self._t0 = t
            if self._t1 is None or t > self._t1:
                self._t1 = t
        return True

    def write_rows(self, topics, payloads, log_times):
        """Many messages at once (replay): for each row j, ``payloads[i][j]`` (bytes or a
        uint8 row) on ``topics[i]`` at ``log_times[j]``, in row order; one lock, the
        ``mcap`` writer called directly."""
        ids = [self._channels[t][0] for t in topics]
        times = [int(t) for t in log_times]
        if not times:
            return True
        with self._lock:
            if self.closed or self.error is not None:
                return False
            add = self._writer.add_message
            seqs = [self._counts[t] for t in topics]
            try:
                for j, t in enumerate(times):
                    for i, cid in enumerate(ids):
                        add(
                            channel_id=cid,
                            log_time=t,
                            data=bytes(payloads[i][j]),
                            publish_time=t,
                            sequence=(seqs[i] + j) & 0xFFFFFFFF,
                        )
            except OSError as exc:
                self.error = f"writing {self.path} failed: {exc.strerror}"
                return False
            for t in topics:
                self._counts[t] += len(times)
            self._dirty = True
            lo, hi = min(times), max(times)
            self._t0 = lo if self._t0 is None else min(self._t0, lo)
            self._t1 = hi if self._t1 is None else max(self._t1, hi)
        return True

    def _flush_loop(self, period):
        while not self._stop.wait(period):
            self.flush()

    def flush(self):
        """Finish the chunk in progress and hand the file's bytes to the OS."""
        with self._lock:
            if self.closed or self.error is not None or not self._dirty:
                return
            try:
                self._writer.flush()
                self._fh.flush()
                self._dirty = False
            except OSError as exc:
                self.error = f"writing {self.path} failed: {exc.strerror}"

    @property
    def counts(self):
        return dict(self._counts)

    def file_info(self):
        """(basename, first log time, last log time, messages) for rosbag2 metadata."""
        t0 = self._t0 or 0
        return (
            os.path.basename(self.path),
            t0,
            self._t1 if self._t1 is not None else t0,
            sum(self._counts.values()),
        )

    def topic_info(self):
        """(topic, type, offered QoS, messages, type hash) per topic, for rosbag2 metadata."""
        return [
            (topic, mt, qos, self._counts[topic], type_hash(mt))
            for topic, (_, mt, qos) in self._channels.items()
        ]

    def close(self, info=None):
        """Finish the file (summary, statistics; ``info``: a rosbag2 metadata record)."""
        self._stop.set()
        with self._lock:
            if self.closed:
                return False
            self.closed = True
            try:
                if info is not None:
                    self._writer.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(info)})
                self._writer.finish()
                self._fh.flush()
                return True
            except OSError as exc:
                self.error = self.error or f"finishing {self.path} failed: {exc.strerror}"
                return False
            finally:
                self._fh.close()


def _qos_of_metadata(metadata):
    """The offered QoS list in a channel's metadata (rosbag2 writes it as YAML text)."""
    text = metadata.get("offered_qos_profiles", "") if isinstance(metadata, dict) else ""
    try:
        v = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) if text else []
    except (yaml.YAMLError, RecursionError, ValueError):
        return []
    return v if isinstance(v, list) else []


class BagWriter(McapFileWriter):
    """A rosbag2 bag folder: ``<name>_0.mcap`` written through the ``mcap`` library and
    ``metadata.yaml`` when it is closed.  The folder must not exist or be empty: a bag is
    never written over anything."""

    def __init__(
        self, directory, name=None, compression="zstd", chunk_size=256 * 1024, flush_period=1.0
    ):
        self.directory = os.fspath(directory)
        if os.path.lexists(self.directory) and (
            not os.path.isdir(self.directory) or os.listdir(self.directory)
        ):
            raise BagError(
                f"bag folder {self.directory} exists and is not empty: a bag is never overwritten"
            )
        try:
            os.makedirs(self.directory, exist_ok=True)
        except OSError as exc:
            raise BagError(f"cannot write a bag at {self.directory}: {exc.strerror}") from None
        base = name or os.path.basename(os.path.normpath(self.directory)) or "bag"
        self.filename = f"{base}_0.mcap"
        super().__init__(
            os.path.join(self.directory, self.filename), compression, chunk_size, flush_period
        )

    def metadata(self):
        return rosbag2_metadata([self.file_info()], self.topic_info())

    def close(self):
        """Finish the MCAP file and write metadata.yaml."""
        if self.closed:
            return
        info = self.metadata()
        if super().close(info):
            try:
                write_metadata(self.directory, info)
            except OSError as exc:
                self.error = (
                    self.error or f"writing {self.directory}/metadata.yaml failed: {exc.strerror}"
                )

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# -- reading --------------------------------------------------------------------------------
@dataclass
class Skipped:
    """A byte range of a file that could not be read."""

    file: str
    start: int
    end: int
    reason: str
    messages: int | None = None  # messages lost, where a message index tells

    def __str__(self):
        lost = "an unknown number of" if self.messages is None else str(self.messages)
        return (f"{self.file}: bytes {self.start}-{self.end} skipped ({self.reason}); {lost} "
                "message(s) lost")


@dataclass
class BagMessage:
    """One message as recorded: times [ns], sequence, topic, type, encoding and bytes, with
    the ``mcap`` library's Channel and Schema records it came with (for a faithful copy)."""

    log_time: int
    publish_time: int
    sequence: int
    topic: str
    msgtype: str
    encoding: str
    data: bytes
    channel: object = field(default=None, repr=False)
    schema: object = field(default=None, repr=False)


@dataclass
class _ChunkRef:
    file: int
    start: int  # offset of the record (its opcode byte)
    end: int  # offset after the record
    t0: int
    t1: int
    messages: int | None = None
    loose: list | None = None  # top-level Message records instead of a chunk: [(start, end)]


class _File:
    def __init__(self, path, index):
        self.path = path
        self.index = index
        self.size = 0
        self.mm = None
        self.schemas = {}
        self.channels = {}
        self.pending = {}  # channel id -> [BagMessage] seen before the channel was defined
        self.complete = False
        self.summary_chunks = []  # chunk start offsets from a valid summary
        self.summary_index = {}  # chunk start offset -> its message index offsets


def _stream_records(raw):
    """The records of ``raw`` (whole records, no magic), parsed by the mcap library."""
    from mcap.stream_reader import StreamReader

    return StreamReader(
        io.BytesIO(raw),
        skip_magic=True,
        emit_chunks=True,
        record_size_limit=MAX_CHUNK_BYTES + 1024,
    ).records


def _first_record(raw):
    return next(iter(_stream_records(raw)))


def bag_files(path, warnings):
    """The MCAP files of a bag: a folder (its metadata.yaml order, else every ``*.mcap``)
    or one file.  Files listed twice are read once; missing ones are warnings."""
    path = os.fspath(path)
    if not os.path.lexists(path):
        raise BagError(f"{path}: no such file or folder")
    if not os.path.isdir(path):
        return [path]
    meta = os.path.join(path, "metadata.yaml")
    listed = []
    if os.path.lexists(meta):
        listed = _listed_files(meta)
    files, seen = [], set()
    for rel in listed:
        full = os.path.join(path, rel)
        real = os.path.realpath(full)
        if real in seen:
            warnings.append(f"{meta}: {rel} is listed more than once; read once")
            continue
        seen.add(real)
        if not os.path.lexists(full):
            warnings.append(f"{meta}: lists {rel}, which is not in the folder")
            continue
        files.append(full)
    if not files:
        files = sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith(".mcap"))
    if not files:
        raise BagError(f"{path}: no MCAP file in the bag folder")
    return files


def _listed_files(meta):
    """relative_file_paths of a rosbag2 metadata.yaml (hostile input: bounded, one-line errors)."""
    try:
        st = os.stat(meta)
        if not stat.S_ISREG(st.st_mode):
            raise BagError(f"{meta}: not a regular file")
        if st.st_size > MAX_METADATA_BYTES:
            raise BagError(
                f"{meta}: {st.st_size} bytes is too large for rosbag2 metadata "
                f"(limit {MAX_METADATA_BYTES})"
            )
        with open(meta, "rb") as fh:
            text = fh.read().decode("utf-8")
        for ev in yaml.parse(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
            if isinstance(ev, yaml.AliasEvent):
                raise BagError(f"{meta}: YAML aliases are not allowed in rosbag2 metadata")
        info = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except BagError:
        raise
    except UnicodeDecodeError as exc:
        raise BagError(f"{meta}: not UTF-8 text (byte {exc.start})") from None
    except (yaml.YAMLError, RecursionError, OSError, ValueError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise BagError(
            f"{meta}: cannot be read as rosbag2 metadata ({type(exc).__name__}{where})"
        ) from None
    rel = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    rel = rel.get("relative_file_paths") if isinstance(rel, dict) else None
    if not isinstance(rel, list) or not all(
        isinstance(r, str) and r and "\0" not in r for r in rel
    ):
        raise BagError(
            f"{meta}: has no list of strings 'rosbag2_bagfile_information.relative_file_paths'"
        )
    out = []
    for r in rel:
        if os.path.isabs(r) or ".." in r.replace("\\", "/").split("/"):
            raise BagError(f"{meta}: file path {r[:80]!r} leaves the bag folder")
        out.append(r)
    return out


class BagReader:
    """Read the messages of a bag (folder or file) in log-time order; see the module
    docstring.  ``topics``: names (leading slash optional) to yield, None for all.

    After (or during) :meth:`messages`: ``counts`` (messages yielded per topic),
    ``skipped`` (:class:`Skipped` ranges), ``duplicates``, ``warnings`` (text lines, the
    skipped ranges among them) and ``files`` (the files read).
    """

    def __init__(self, path, topics=None):
        self.path = os.fspath(path)
        self.warnings = []
        self.skipped = []
        self.duplicates = 0
        self.counts = {}
        self.topics = None if topics is None else {t.lstrip("/") for t in topics}
        self.files = bag_files(self.path, self.warnings)
        self._files = []
        self._refs = []
        self._scanned = False
        self.readable = 0  # files whose magic was right
        self.indexed = {}  # path -> True if the file is finished with a valid summary

    # -- scanning ---------------------------------------------------------------------------
    def _warn(self, text):
        self.warnings.append(text)

    def _skip(self, f, start, end, reason, messages=None):
        s = Skipped(f.path, int(start), int(end), reason, messages)
        self.skipped.append(s)
        self.warnings.append(str(s))

    def scan(self):
        """Open every file and locate its chunks (idempotent)."""
        if self._scanned:
            return self
        self._scanned = True
        for i, path in enumerate(self.files):
            f = _File(path, i)
            try:
                st = os.stat(path)
                if not stat.S_ISREG(st.st_mode):
                    self._warn(f"{path}: not a regular file (a FIFO, device or socket): not read")
                    continue
                with open(path, "rb") as fh:
                    f.size = st.st_size
                    f.mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) if f.size else None
            except OSError as exc:
                self._warn(f"{path}: cannot be opened ({exc.strerror})")
                continue
            if f.mm is None or f.size < 8 or f.mm[:8] != MAGIC:
                head = bytes(f.mm[:8]) if f.mm is not None else b""
                self._skip(f, 0, f.size, f"not an MCAP file (magic {head!r})")
                continue
            self.readable += 1
            self._files.append(f)
            self._read_summary(f)
            self._frame(f)
            self.indexed[path] = bool(f.complete and f.summary_chunks)
        self._refs.sort(key=lambda r: (r.t0, r.file, r.start))
        return self

    def message_estimate(self):
        """About how many messages the bag holds (all topics): counted from the summaries'
        message indexes where the files have them, else a file's bytes / 64.  For
        decisions only (replay's parallelism), never for a result."""
        self.scan()
        total = 0
        for f in self._files:
            n = self._lost_in(f, 0, f.size)
            total += n if n is not None else f.size // 64
        return total

    def _read_summary(self, f):
        """Chunk offsets and channels of a valid summary (footer, magic and CRC intact)."""
        mm, n = f.mm, f.size
        foot = n - 8 - 29
        if foot < 8 or mm[n - 8:] != MAGIC or mm[foot] != OP_FOOTER:
            return
        try:
            op, ln, s_start, so_start, crc = struct.unpack_from("<BQQQI", mm, foot)
        except struct.error:
            return
        if ln != 20 or s_start == 0 or not 8 <= s_start < foot:
            return
        if crc and zlib.crc32(mm[s_start: foot + 1 + 8 + 16]) != crc:
            self._warn(f"{f.path}: the summary's CRC does not match: its index is not used")
            return
        try:
            from mcap.records import Channel, ChunkIndex, Schema

            for rec in _stream_records(bytes(mm[s_start:n])):
                if isinstance(rec, ChunkIndex):
                    f.summary_chunks.append(int(rec.chunk_start_offset))
                    f.summary_index[int(rec.chunk_start_offset)] = list(
                        rec.message_index_offsets.values()
                    )
                elif isinstance(rec, Schema):
                    f.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    f.channels[rec.id] = rec
        except Exception as exc:
            self._warn(
                f"{f.path}: the summary cannot be parsed ({type(exc).__name__}): its index is "
                "not used"
            )
            f.summary_chunks = []
            f.summary_index = {}
        f.summary_chunks.sort()

    def _lost_in(self, f, start, end):
        """Messages of the summary's chunks starting in [start, end), counted from their
        message index records; None without a summary or with a damaged index."""
        if not f.summary_chunks:
            return None
        total = 0
        for off in f.summary_chunks:
            if not start <= off < end:
                continue
            for idx in f.summary_index.get(off, []):
                if idx + 15 > f.size:
                    return None
                op, _, _, nbytes = struct.unpack_from("<BQHI", f.mm, idx)
                if op != OP_MESSAGE_INDEX:
                    return None
                total += nbytes // 16
        return total

    def _chunk_ref(self, f, p, ln):
        """A _ChunkRef for the chunk record at ``p`` if its header adds up, else None."""
        mm = f.mm
        if ln < _CHUNK_HEAD.size + 8 or p + 9 + ln > f.size:
            return None
        t0, t1, usize, _, clen = _CHUNK_HEAD.unpack_from(mm, p + 9)
        if t0 > t1 or usize > MAX_CHUNK_BYTES or clen > 8:
            return None
        q = p + 9 + _CHUNK_HEAD.size
        comp = bytes(mm[q: q + clen])
        try:
            if comp.decode("ascii") not in COMPRESSIONS:
                return None
        except UnicodeDecodeError:
            return None
        (rlen,) = struct.unpack_from("<Q", mm, q + clen)
        if _CHUNK_HEAD.size + clen + 8 + rlen != ln:
            return None
        return _ChunkRef(f.index, p, p + 9 + ln, t0, t1)

    def _chunk_valid(self, f, ref):
        """Decompress and check the CRC of a chunk found by resynchronisation."""
        try:
            from mcap.stream_reader import breakup_chunk

            breakup_chunk(_first_record(bytes(f.mm[ref.start: ref.end])), validate_crc=True)
            return True
        except Exception:
            return False

    def _resync(self, f, after):
        """Offset of the next chunk after ``after``: the summary's next indexed chunk, else
        the next offset holding a plausible chunk whose CRC checks; None if there is none."""
        for off in f.summary_chunks:
            if off >= after and off + 9 <= f.size:
                op, ln = _REC.unpack_from(f.mm, off)
                if op == OP_CHUNK and self._chunk_ref(f, off, ln) is not None:
                    return off
        q = after
        while True:
            q = f.mm.find(b"\x06", q)
            if q < 0 or q + 9 > f.size:
                return None
            _, ln = _REC.unpack_from(f.mm, q)
            ref = self._chunk_ref(f, q, ln)
            if ref is not None and self._chunk_valid(f, ref):
                return q
            q += 1

    def _frame(self, f):
        """Walk the file's records by their headers; chunks become refs, damage is skipped."""
        mm, n = f.mm, f.size
        p = 8
        last_chunk = None
        data_end = False
        loose = []
        while p < n:
            if n - p < 9:
                self._skip(
                    f, p, n, "the file ends inside a record header (a recording cut short?)"
                )
                break
            op, ln = _REC.unpack_from(mm, p)
            end = p + 9 + ln
            ref = None
            bad = None
            if op not in VALID_OPCODES:
                bad = f"opcode 0x{op:02x} is not an MCAP record" + (
                    " (zero-filled bytes)" if op == 0 else ""
                )
            elif end > n:
                bad = (f"a record (opcode 0x{op:02x}) of {ln} bytes runs past the end of the "
                       f"file ({n} bytes)")
            elif op == OP_CHUNK:
                ref = self._chunk_ref(f, p, ln)
                if ref is None:
                    bad = "a chunk whose header does not add up"
            if bad is not None:
                q = self._resync(f, p + 1)
                stop = q if q is not None else n
                lost = 0 if data_end else self._lost_in(f, p, stop)
                self._skip(f, p, stop, bad, lost)
                last_chunk = None
                if q is None:
                    break
                p = q
                continue
            if op == OP_CHUNK:
                self._refs.append(ref)
                last_chunk = ref
            elif op == OP_MESSAGE_INDEX:
                if last_chunk is not None and ln >= 6:
                    (nbytes,) = struct.unpack_from("<I", mm, p + 9 + 2)
                    last_chunk.messages = (last_chunk.messages or 0) + nbytes // 16
            else:
                last_chunk = None
                if op in (OP_SCHEMA, OP_CHANNEL):
                    self._define(f, p, end)
                elif op == OP_MESSAGE:
                    loose.append((p, end))
                elif op == OP_DATA_END:
                    data_end = True
                elif op == OP_FOOTER:
                    f.complete = True
                    if bytes(mm[end: end + 8]) != MAGIC:
                        self._warn(f"{f.path}: no closing magic after the footer")
                    break
            p = end
        if not f.complete and not any(s.file == f.path for s in self.skipped):
            self._warn(
                f"{f.path}: the file ends without a footer (a recording cut short): "
                "every complete chunk is read"
            )
        if loose:
            self._loose_refs(f, loose)

    def _loose_refs(self, f, loose):
        """Top-level Message records (an unchunked file), as refs of up to 4096 records."""
        for k in range(0, len(loose), 4096):
            part = loose[k: k + 4096]
            times = [
                struct.unpack_from("<Q", f.mm, a + 9 + 2 + 4)[0]
                for a, _ in part
                if _ - a >= 9 + 22
            ]
            self._refs.append(
                _ChunkRef(
                    f.index,
                    part[0][0],
                    part[-1][1],
                    min(times, default=0),
                    max(times, default=0),
                    len(part),
                    loose=part,
                )
            )

    def _define(self, f, p, end):
        from mcap.records import Channel, Schema

        try:
            rec = _first_record(bytes(f.mm[p:end]))
        except Exception as exc:
            self._skip(
                f,
                p,
                end,
                f"a schema or channel record that cannot be parsed ({type(exc).__name__})",
            )
            return
        if isinstance(rec, Schema):
            f.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            f.channels[rec.id] = rec

    # -- channels ---------------------------------------------------------------------------
    def channels(self):
        """{topic: (message type, message encoding)} known from the files' channel records
        (summary, top-level records and, failing those, the first chunks)."""
        self.scan()
        out = {}
        for f in self._files:
            for ch in f.channels.values():
                out[ch.topic] = (self._type_of(f, ch), ch.message_encoding)
        if not out:
            from mcap.records import Channel, Schema

            files = {f.index: f for f in self._files}
            for ref in self._refs[:8]:
                f = files[ref.file]
                for rec in self._records(f, ref, quiet=True):
                    if isinstance(rec, Schema):
                        f.schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, Channel):
                        f.channels.setdefault(rec.id, rec)
                        out[rec.topic] = (self._type_of(f, rec), rec.message_encoding)
        return out

    @staticmethod
    def _type_of(f, ch):
        s = f.schemas.get(ch.schema_id)
        return s.name if s is not None else ""

    # -- messages ---------------------------------------------------------------------------
    def _records(self, f, ref, quiet=False):
        """Records of one chunk (or run of loose messages); damage is recorded, not raised."""
        try:
            if ref.loose is not None:
                return [_first_record(bytes(f.mm[a:b])) for a, b in ref.loose]
            from mcap.stream_reader import breakup_chunk

            return breakup_chunk(
                _first_record(bytes(f.mm[ref.start: ref.end])), validate_crc=True
            )
        except Exception as exc:
            if not quiet:
                reason = str(exc) if "crc" in str(exc).lower() else f"{type(exc).__name__}: {exc}"
                self._skip(
                    f, ref.start, ref.end, f"chunk cannot be read: {reason[:200]}", ref.messages
                )
            return []

    def _decode(self, f, ref):
        from mcap.records import Channel, Message, Schema

        out = []
        for rec in self._records(f, ref):
            if isinstance(rec, Message):
                ch = f.channels.get(rec.channel_id)
                if ch is None:
                    f.pending.setdefault(rec.channel_id, []).append(rec)
                    continue
                m = self._message(f, ch, rec)
                if m is not None:
                    out.append(m)
            elif isinstance(rec, Channel):
                f.channels.setdefault(rec.id, rec)
                for early in f.pending.pop(rec.id, []):
                    m = self._message(f, rec, early)
                    if m is not None:
                        out.append(m)
            elif isinstance(rec, Schema):
                f.schemas.setdefault(rec.id, rec)
        return out

    def _message(self, f, ch, rec):
        if self.topics is not None and ch.topic.lstrip("/") not in self.topics:
            return None
        schema = f.schemas.get(ch.schema_id)
        return BagMessage(
            int(rec.log_time),
            int(rec.publish_time),
            int(rec.sequence),
            ch.topic,
            schema.name if schema is not None else "",
            ch.message_encoding,
            bytes(rec.data),
            ch,
            schema,
        )

    def messages(self):
        """Every readable message on the selected topics, in log-time order, duplicates
        once; see ``skipped``, ``duplicates`` and ``warnings`` afterwards."""
        self.scan()
        refs = self._refs
        files = {f.index: f for f in self._files}
        heap = []
        counter = 0
        i = 0
        seen_t, seen = None, set()
        while i < len(refs) or heap:
            if not heap:
                # the usual case: a chunk that no later chunk overlaps goes out in order directly
                batch = sorted(
                    self._decode(files[refs[i].file], refs[i]), key=lambda m: m.log_time
                )
                i += 1
                if batch and (i == len(refs) or refs[i].t0 > batch[-1].log_time):
                    for m in batch:
                        t = m.log_time
                        key = (m.topic, m.publish_time, m.sequence, m.data)
                        if t != seen_t:
                            seen_t, seen = t, set()
                        if key in seen:
                            self.duplicates += 1
                            continue
                        seen.add(key)
                        self.counts[m.topic] = self.counts.get(m.topic, 0) + 1
                        yield m
                    continue
                for m in batch:
                    heapq.heappush(heap, (m.log_time, counter, m))
                    counter += 1
            while i < len(refs) and (not heap or refs[i].t0 <= heap[0][0]):
                for m in self._decode(files[refs[i].file], refs[i]):
                    heapq.heappush(heap, (m.log_time, counter, m))
                    counter += 1
                i += 1
            if not heap:
                continue
            t, _, m = heapq.heappop(heap)
            key = (m.topic, m.publish_time, m.sequence, m.data)
            if t != seen_t:
                seen_t, seen = t, set()
            if key in seen:
                self.duplicates += 1
                continue
            seen.add(key)
            self.counts[m.topic] = self.counts.get(m.topic, 0) + 1
            yield m
        for f in self._files:
            for cid, early in f.pending.items():
                self._warn(
                    f"{f.path}: {len(early)} message(s) on channel {cid}, whose definition "
                    "was not "
                    "found (in a damaged region?), could not be read"
                )
            f.pending = {}
        if self.duplicates:
            self._warn(
                f"{self.duplicates} duplicate message(s) (same topic, times, sequence and bytes) "
                "were read once"
            )

    def close(self):
        for f in self._files:
            if f.mm is not None:
                try:
                    f.mm.close()
                except BufferError:
                    pass
                f.mm = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
