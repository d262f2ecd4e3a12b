"""Writing bags: one MCAP file through ``mcap.writer.Writer`` (:class:`McapFileWriter`)
and a rosbag2 folder with its ``metadata.yaml`` (:class:`BagWriter`).

A replay writes six or more messages for every one it reads, and the library's
``Writer.add_message`` costs about 40 us each in Python (two thirds of a replay's time
at 1 kHz).  :func:`_append_rows` therefore lays a batch's Message records out itself, in
one numpy array, and hands them to the writer's chunk in the library's own way: the
same bytes, statistics and message indexes as ``add_message`` would make, chunks closed
after the same message (``Writer`` closes one as soon as it holds more than its
``chunk_size``), the chunk's compression, indexes and summary left to the library.  It
reaches into the writer's private chunk builder, so it checks that the writer has the
layout it knows (``mcap`` 1.x) and leaves every other case to ``add_message``; a test
compares the two files byte for byte.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from typing import Sequence

import numpy as np

from ..msgdefs import message_definition, type_hash
from ..safe import UnsafeOutput, create, make_folder
from .errors import BagError
from .metadata import qos_of_metadata, qos_profiles, rosbag2_metadata, write_metadata, dump_yaml


class McapFileWriter:
    """
    One MCAP file written through ``mcap.writer.Writer`` (never over an existing file).

    Thread-safe; ``close()`` is idempotent.

    ``flush_period`` [s]: a background thread finishes the chunk in progress and flushes
    the file at this period (None: only when a chunk is full), so that a SIGKILL loses at
    most the messages of the last period.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        compression: str = "zstd",
        chunk_size: int = 256 * 1024,
        flush_period: float | None = 1.0,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = os.fspath(path)
        try:
            self._fh = create(self.path, text=False)  # never over a file, never through a link
        except UnsafeOutput as exc:
            raise BagError(str(exc)) from None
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

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        qos: dict | list,
        schema: tuple | None = None,
        message_encoding: str = "cdr",
        metadata: dict | None = None,
    ) -> int:
        """
        Register ``topic`` of type ``pkg/msg/Type`` offered with ``qos``; its channel id.

        ``qos``: a profile dict or a list of them. ``schema`` = (encoding, bytes) and ``metadata``
        copy another file's records (reindex); by default the ros2msg text comes from the type
        store and the metadata holds ``offered_qos_profiles``.
        """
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
                qos_list = qos_of_metadata(metadata)
            cid = self._writer.register_channel(
                topic=topic,
                message_encoding=message_encoding,
                schema_id=self._schemas[key],
                metadata=dict(metadata),
            )
            self._channels[topic] = (cid, msgtype, qos_list)
            self._counts[topic] = 0
            return cid

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> bool:
        """
        Append the serialised (CDR) message ``data`` on ``topic``.

        False once the writer failed (a full disk) or was closed.
        """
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

    def write_rows(
        self, topics: Sequence[str], payloads: Sequence, log_times: Sequence[int]
    ) -> bool:
        """
        Many messages at once (replay).

        For each row j, ``payloads[i][j]`` (bytes or a uint8 row) on ``topics[i]`` at
        ``log_times[j]``, in row order; one lock, the ``mcap`` writer called directly.
        """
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
                if not _append_rows(self._writer, ids, seqs, payloads, times):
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

    def flush(self) -> None:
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
    def counts(self) -> dict:
        return dict(self._counts)

    def file_info(self) -> tuple:
        """(basename, first log time, last log time, messages) for rosbag2 metadata."""
        t0 = self._t0 or 0
        return (
            os.path.basename(self.path),
            t0,
            self._t1 if self._t1 is not None else t0,
            sum(self._counts.values()),
        )

    def topic_info(self) -> list:
        """(topic, type, offered QoS, messages, type hash) per topic, for rosbag2 metadata."""
        return [
            (topic, mt, qos, self._counts[topic], type_hash(mt))
            for topic, (_, mt, qos) in self._channels.items()
        ]

    def close(self, info: dict | None = None) -> bool:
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
                try:  # closing flushes what is buffered: a full disk raises here too
                    self._fh.close()
                except OSError as exc:
                    self.error = self.error or f"closing {self.path} failed: {exc.strerror}"


#: a Message record's fixed part (MCAP spec): opcode, record length, channel id, sequence,
#: log time, publish time, little-endian and unpadded (31 bytes)
_MESSAGE_HEAD = np.dtype(
    [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
     ("log_time", "<u8"), ("publish_time", "<u8")]
)
_MESSAGE_OPCODE = 0x05
_MESSAGE_INDEX_OPCODE = 0x07


def _chunk_builder(writer):
    """(chunk builder, statistics, chunk size, the chunk's finish) of ``writer`` if it has
    the layout of ``mcap`` 1.x (a ``Writer`` chunking into a ``ChunkBuilder``), else None."""
    from mcap._chunk_builder import ChunkBuilder
    from mcap.data_stream import RecordBuilder
    from mcap.writer import Writer

    if type(writer) is not Writer:
        return None
    cb = getattr(writer, "_Writer__chunk_builder", None)
    st = getattr(writer, "_Writer__statistics", None)
    size = getattr(writer, "_Writer__chunk_size", None)
    finish = getattr(writer, "_Writer__finalize_chunk", None)
    if (type(cb) is not ChunkBuilder or type(cb.record_writer) is not RecordBuilder
            or not isinstance(size, int) or finish is None
            or not all(hasattr(st, a) for a in ("message_count", "message_start_time",
                                                "message_end_time", "channel_message_counts"))):
        return None
    return cb, st, size, finish


@functools.lru_cache(maxsize=None)
def _message_index_type():
    """``mcap.records.MessageIndex`` whose record is written with one pack (the library's
    writes two integers per message at a time): the same bytes."""
    from mcap.records import MessageIndex

    class PackedMessageIndex(MessageIndex):
        def write(self, stream):
            stream.start_record(_MESSAGE_INDEX_OPCODE)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(np.array(self.records, dtype="<u8").reshape(-1).tobytes())
            stream.finish_record()

    return PackedMessageIndex


def _append_rows(writer, ids, seqs, payloads, times):
    """Row j's message ``payloads[i][j]`` on channel ``ids[i]`` (sequence seqs[i] + j) at
    ``times[j]``, for every row, in row order, as ``Writer.add_message`` would add them one
    by one (see the module docstring).  False, with nothing written, where this does not
    apply: another writer layout, payloads that are not 2-D uint8 arrays of the rows, or a
    time outside uint64 (the library then raises as it does)."""
    state = _chunk_builder(writer)
    n, k = len(times), len(ids)
    if state is None or n == 0 or k == 0:
        return False
    if not all(isinstance(p, np.ndarray) and p.dtype == np.uint8 and p.ndim == 2
               and p.shape[0] == n for p in payloads):
        return False
    if any(not isinstance(t, int) for t in times) or min(times) < 0 or max(times) >= 1 << 64:
        return False
    index_type = _message_index_type()
    cb, st, limit, finish = state
    T = np.array(times, dtype=np.uint64)
    rows = []
    for cid, seq, p in zip(ids, seqs, payloads):
        head = np.empty(n, _MESSAGE_HEAD)
        head["op"] = _MESSAGE_OPCODE
        head["length"] = 22 + p.shape[1]
        head["channel"] = cid
        head["sequence"] = (np.arange(n, dtype=np.int64) + int(seq)) & 0xFFFFFFFF
        head["log_time"] = T
        head["publish_time"] = T
        rows += [head.view(np.uint8).reshape(n, _MESSAGE_HEAD.itemsize), p]
    flat = np.concatenate(rows, axis=1).reshape(-1)  # the records in row order
    sizes = np.tile(np.array([_MESSAGE_HEAD.itemsize + p.shape[1] for p in payloads]), n)
    ends = np.cumsum(sizes)  # each record's end, from the batch's start
    channel = np.tile(np.asarray(ids), n)
    a = 0  # the first message not yet added
    while a < n * k:
        base = cb.record_writer.count - (int(ends[a - 1]) if a else 0)
        # the writer closes the chunk after the first message that takes it past limit
        over = np.flatnonzero(base + ends[a:] > limit)
        b = a + int(over[0]) + 1 if over.size else n * k
        first = int(ends[a - 1]) if a else 0
        offsets = (base + first + np.concatenate([[0], np.cumsum(sizes[a: b - 1])])).tolist()
        t_seg = T[np.arange(a, b) // k]
        t_list = t_seg.tolist()
        ch = channel[a:b]
        # statistics and chunk times as Writer.add_message and ChunkBuilder.add_message
        lo, hi = int(t_seg.min()), int(t_seg.max())
        st.message_start_time = lo if st.message_count == 0 else min(st.message_start_time, lo)
        st.message_end_time = max(st.message_end_time, hi)
        cb.message_start_time = lo if cb.num_messages == 0 else min(cb.message_start_time, lo)
        cb.message_end_time = max(cb.message_end_time, hi)
        order = list(dict.fromkeys(ch[: min(k, b - a)].tolist()))  # first appearance
        for cid in order:
            sel = np.flatnonzero(ch == cid).tolist()
            st.channel_message_counts[cid] += len(sel)
            if not cb.message_indices.get(cid):
                cb.message_indices[cid] = index_type(channel_id=cid, records=[])
            cb.message_indices[cid].records.extend((t_list[j], offsets[j]) for j in sel)
        st.message_count += b - a
        cb.num_messages += b - a
        cb.record_writer.write(flat[first: int(ends[b - 1])].tobytes())
        if cb.record_writer.count > limit:
            finish()
        a = b
    return True


class BagWriter(McapFileWriter):
    """
    A rosbag2 bag folder: ``<name>_0.mcap`` and ``metadata.yaml``.

    The MCAP file is written through the ``mcap`` library, ``metadata.yaml`` when it is closed. The
    folder must not exist or be empty: a bag is never written over anything.
    """

    def __init__(
        self,
        directory: str | os.PathLike,
        name: str | None = None,
        compression: str = "zstd",
        chunk_size: int = 256 * 1024,
        flush_period: float | None = 1.0,
    ) -> None:
        self.directory = os.fspath(directory)
        if os.path.islink(self.directory):
            raise BagError(f"bag folder {self.directory} is a link: a bag is never written there")
        if os.path.lexists(self.directory) and (
            not os.path.isdir(self.directory) or os.listdir(self.directory)
        ):
            raise BagError(
                f"bag folder {self.directory} exists and is not empty: a bag is never overwritten"
            )
        try:
            make_folder(self.directory)
        except UnsafeOutput as exc:
            raise BagError(str(exc)) from None
        except OSError as exc:
            raise BagError(f"cannot write a bag at {self.directory}: {exc.strerror}") from None
        base = name or os.path.basename(os.path.normpath(self.directory)) or "bag"
        self.filename = f"{base}_0.mcap"
        super().__init__(
            os.path.join(self.directory, self.filename), compression, chunk_size, flush_period
        )

    def metadata(self) -> dict:
        return rosbag2_metadata([self.file_info()], self.topic_info())

    def close(self) -> None:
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
