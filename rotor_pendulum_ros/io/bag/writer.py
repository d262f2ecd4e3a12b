"""Writing bags: one MCAP file through ``mcap.writer.Writer`` (:class:`McapFileWriter`)
and a rosbag2 folder with its ``metadata.yaml`` (:class:`BagWriter`)."""

from __future__ import annotations

import os
import threading
import time
from typing import Sequence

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
