"""Fast whole-file MCAP reading and writing for replay (numpy; no per-message Python objects).

The streaming :class:`~rotor_pendulum_ros.bag.BagWriter` (the node's recorder) writes
message by message through the ``mcap`` library, about 20 us each.  Replay knows all its
outputs at once, so :func:`write_bag` lays the Message records of each topic out as one
numpy array (fixed-size CDR payloads, ``cdr.batch_*``), merges them in log-time order and
cuts chunks and message indexes from offsets -- the structural records (header, schemas,
channels, chunk index, statistics, metadata, summary offsets, footer) still come from the
``mcap`` library's record classes.  The result is the same rosbag2 layout (``ros2``
profile, ros2msg schemas, ``metadata.yaml``) with CRCs.

:func:`read_messages` parses records with ``struct`` straight from the file bytes (chunks
uncompressed, zstd or lz4) and stops at the first broken record, naming its byte offset.
MCAP spec: https://mcap.dev/spec
"""
from __future__ import annotations

import os
import struct
import zlib

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 0x02, 0x03, 0x04, 0x05, 0x06, 0x07
_MSG_HEAD = np.dtype([("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("seq", "<u4"),
                      ("log", "<u8"), ("pub", "<u8")])          # packed: 31 bytes
_REC = struct.Struct("<BQ")


class McapError(ValueError):
    """A record that cannot be parsed; ``offset`` is where it starts in the file."""

    def __init__(self, message, offset):
        super().__init__(message)
        self.offset = offset


# -- reading -----------------------------------------------------------------------------
def _string(buf, p):
    (n,) = struct.unpack_from("<I", buf, p)
    p += 4
    if p + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[p:p + n]).decode("utf-8"), p + n


def _decompress(kind, data, size):
    if kind == "":
        return bytes(data)                      # a copy: no view may outlive the mapping
    if kind == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if kind == "lz4":
        import lz4.frame
        return lz4.frame.decompress(bytes(data))
    raise ValueError(f"unsupported chunk compression {kind!r}")


def read_messages(path, topics, out, counts):
    """Append (log_time, topic, msgtype, data) of the messages on ``topics`` (names
    without the leading slash) in ``path`` to ``out``; count them in ``counts``.
    Raises McapError at the first record that cannot be read."""
    import mmap
    with open(path, "rb") as fh:
        try:                                   # mapped, not read: bags can be large
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:                     # an empty file cannot be mapped
            mm = None
    buf = memoryview(mm) if mm is not None else memoryview(b"")
    try:
        _read(buf, topics, out, counts)
    finally:
        try:
            buf.release()
            if mm is not None:
                mm.close()
        except BufferError:                    # a view still alive (a traceback): leave it to gc
            pass


def _read(buf, topics, out, counts):
    if bytes(buf[:8]) != MAGIC:
        raise McapError(f"not an MCAP file (magic {bytes(buf[:8])!r})", 0)
    schemas, channels = {}, {}

    def records(b, base, top):
        p, n = (8 if top else 0), len(b)
        while p < n:
            start = p
            if p + 9 > n:
                raise McapError("record header cut short", base + start)
            op, ln = _REC.unpack_from(b, p)
            p += 9
            if p + ln > n:
                raise McapError(f"record (opcode 0x{op:02x}) of {ln} bytes runs past the end", base + start)
            yield op, start, p, p + ln
            p += ln
            if top and op == OP_FOOTER:
                if bytes(b[p:p + 8]) != MAGIC:
                    raise McapError("no closing magic after the footer", base + p)
                return
        if top:
            raise McapError("file ends without a footer", base + n)

    def handle(b, op, start, p, end, base):
        try:
            if op == OP_MESSAGE:
                cid, = struct.unpack_from("<H", b, p)
                ch = channels.get(cid)
                if ch is not None and ch[0] in topics:
                    log, = struct.unpack_from("<Q", b, p + 6)
                    out.append((log, ch[0], ch[1], bytes(b[p + 22:end])))
                    counts[ch[0]] = counts.get(ch[0], 0) + 1
            elif op == OP_SCHEMA:
                sid, = struct.unpack_from("<H", b, p)
                name, _ = _string(b, p + 2)
                schemas[sid] = name
            elif op == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", b, p)
                topic, _ = _string(b, p + 4)
                channels[cid] = (topic.lstrip("/"), schemas.get(sid, ""))
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            raise McapError(f"record (opcode 0x{op:02x}) is malformed: {exc}", base + start) from None

    for op, start, p, end in records(buf, 0, True):
        if op == OP_CHUNK:
            try:
                _, _, usize, ucrc = struct.unpack_from("<QQQI", buf, p)
                comp, q = _string(buf, p + 28)
                (clen,) = struct.unpack_from("<Q", buf, q)
                q += 8
                if q + clen > end:
                    raise ValueError("chunk data runs past its record")
                data = _decompress(comp, buf[q:q + clen], usize)
                if len(data) != usize:
                    raise ValueError(f"chunk holds {len(data)} bytes, its header says {usize}")
                if ucrc and zlib.crc32(data) != ucrc:
                    raise ValueError("chunk CRC mismatch")
            except McapError:
                raise
            except Exception as exc:
                raise McapError(f"chunk cannot be read: {type(exc).__name__}: {exc}", start) from None
            inner = memoryview(data)
            for iop, istart, ip, iend in records(inner, start, False):
                handle(inner, iop, istart, ip, iend, start)
        else:
            handle(buf, op, start, p, end, 0)


# -- writing -----------------------------------------------------------------------------
class Topic:
    """One output topic for :func:`write_bag`: ``payloads`` (n, M) uint8 (fixed-size
    messages) or a list of bytes; ``log_times`` (n,) ns."""

    def __init__(self, name, msgtype, qos, log_times, payloads):
        self.name, self.msgtype, self.qos = name, msgtype, qos
        self.log_times = np.asarray(log_times, dtype=np.uint64)
        self.payloads = payloads
        n = len(self.log_times)
        if isinstance(payloads, np.ndarray):
            if payloads.shape[0] != n:
                raise ValueError(f"{name}: {payloads.shape[0]} payloads for {n} times")
            self.sizes = np.full(n, payloads.shape[1], dtype=np.int64)
        else:
            if len(payloads) != n:
                raise ValueError(f"{name}: {len(payloads)} payloads for {n} times")
            self.sizes = np.array([len(b) for b in payloads], dtype=np.int64)


def write_bag(directory, name, topics, chunk_size=1 << 20, compression="zstd"):
    """Write ``topics`` (a list of :class:`Topic`) as a rosbag2 bag folder
    ``directory`` (MCAP + metadata.yaml).  Returns the MCAP path."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                              Schema, Statistics, SummaryOffset)
    from mcap.opcode import Opcode
    from .bag import _qos_yaml, dump_yaml, message_definition, rosbag2_metadata

    os.makedirs(directory, exist_ok=True)
    filename = f"{name}_0.mcap"
    path = os.path.join(directory, filename)
    if compression == "zstd":
        try:
            import zstandard
            zc = zstandard.ZstdCompressor(level=1)
        except ImportError:
            compression, zc = "", None
    else:
        compression, zc = "", None

    # schemas and channels (inside the first chunk, as the mcap writer puts them)
    schema_ids, schema_recs, channel_recs, metas = {}, [], [], []
    for t in topics:
        if t.msgtype not in schema_ids:
            schema_ids[t.msgtype] = len(schema_ids) + 1
            schema_recs.append(Schema(id=schema_ids[t.msgtype], name=t.msgtype, encoding="ros2msg",
                                      data=message_definition(t.msgtype).encode("utf-8")))
    for cid, t in enumerate(topics, 1):
        qos = _qos_yaml([t.qos])
        metas.append(qos)
        channel_recs.append(Channel(id=cid, topic=t.name, message_encoding="cdr", schema_id=schema_ids[t.msgtype],
                                    metadata={"offered_qos_profiles": dump_yaml(qos)}))
    rb = RecordBuilder()
    for r in schema_recs + channel_recs:
        r.write(rb)
    prelude = rb.end()

    # all Message records in log-time order (ties: topic order), laid out with numpy
    times = np.concatenate([t.log_times for t in topics]) if topics else np.zeros(0, np.uint64)
    chan = np.concatenate([np.full(len(t.log_times), i + 1, np.uint16) for i, t in enumerate(topics)]) \
        if topics else np.zeros(0, np.uint16)
    sizes = np.concatenate([t.sizes for t in topics]) if topics else np.zeros(0, np.int64)
    seq = np.concatenate([np.arange(len(t.log_times), dtype=np.uint32) for t in topics]) \
        if topics else np.zeros(0, np.uint32)
    order = np.lexsort((chan, times))
    rec_len = 31 + sizes[order]
    starts = (np.cumsum(rec_len) - rec_len).astype(np.int64) + len(prelude)
    total = len(prelude) + int(rec_len.sum())
    stream = np.empty(total, dtype=np.uint8)
    stream[:len(prelude)] = np.frombuffer(prelude, dtype=np.uint8)
    head = np.empty(order.size, dtype=_MSG_HEAD)
    head["op"] = OP_MESSAGE
    head["len"] = rec_len - 9
    head["channel"] = chan[order]
    head["seq"] = seq[order]
    head["log"] = head["pub"] = times[order]
    hb = head.view(np.uint8).reshape(order.size, 31)
    stream[starts[:, None] + np.arange(31)] = hb
    pos_of = np.empty(order.size, dtype=np.int64)       # message (topic-concatenated index) -> start
    pos_of[order] = starts
    off = 0
    for t in topics:
        n = len(t.log_times)
        st = pos_of[off:off + n] + 31
        if isinstance(t.payloads, np.ndarray):
            if n:
                stream[st[:, None] + np.arange(t.payloads.shape[1])] = t.payloads
        else:
            for s, b in zip(st, t.payloads):
                stream[s:s + len(b)] = np.frombuffer(b, dtype=np.uint8)
        off += n

    # chunks at record boundaries
    bounds = [0]
    if order.size:
        cuts = np.searchsorted(starts, np.arange(chunk_size, total, chunk_size), side="right")
        bounds += sorted(set(int(c) for c in cuts if 0 < c < order.size))
    bounds.append(order.size)
    out = RecordBuilder()
    out.write(MAGIC)
    Header(profile="ros2", library="rotor_pendulum_ros").write(out)
    data_parts = [out.end()]
    offset = len(data_parts[0])
    chunk_indexes = []
    chan_sorted = chan[order]
    times_sorted = times[order]
    for ci in range(len(bounds) - 1):
        a, b = bounds[ci], bounds[ci + 1]
        lo = 0 if ci == 0 else int(starts[a])
        hi = total if b == order.size else int(starts[b])
        raw = stream[lo:hi].tobytes()
        comp = zc.compress(raw) if zc is not None else raw
        t0 = int(times_sorted[a]) if b > a else 0
        t1 = int(times_sorted[b - 1]) if b > a else 0
        Chunk(compression=compression, data=comp, message_start_time=t0, message_end_time=t1,
              uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw)).write(out)
        chunk_bytes = out.end()
        chunk_start = offset
        offset += len(chunk_bytes)
        idx_parts, idx_offsets = [], {}
        rel = starts[a:b] - lo
        for cid in range(1, len(topics) + 1):
            m = chan_sorted[a:b] == cid
            if not np.any(m):
                continue
            pairs = np.empty((int(m.sum()), 2), dtype="<u8")
            pairs[:, 0] = times_sorted[a:b][m]
            pairs[:, 1] = rel[m]
            body = struct.pack("<HI", cid, pairs.nbytes) + pairs.tobytes()
            idx_offsets[cid] = offset + sum(len(x) for x in idx_parts)
            idx_parts.append(_REC.pack(OP_MESSAGE_INDEX, len(body)) + body)
        idx_bytes = b"".join(idx_parts)
        offset += len(idx_bytes)
        data_parts += [chunk_bytes, idx_bytes]
        chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=chunk_start,
            chunk_length=len(chunk_bytes), message_index_offsets=idx_offsets, message_index_length=len(idx_bytes),
            compression=compression, compressed_size=len(comp), uncompressed_size=len(raw)))

    # rosbag2 metadata: a Metadata record, indexed in the summary
    t_all0 = int(times.min()) if times.size else 0
    t_all1 = int(times.max()) if times.size else 0
    info = rosbag2_metadata(filename, [(t.name, t.msgtype, q, len(t.log_times)) for t, q in zip(topics, metas)],
                            t_all0, t_all1)
    Metadata(name="rosbag2", metadata={"serialized_metadata": dump_yaml(info)}).write(out)
    meta_bytes = out.end()
    meta_index = MetadataIndex(offset=offset, length=len(meta_bytes), name="rosbag2")
    offset += len(meta_bytes)
    data_parts.append(meta_bytes)
    crc = 0
    for part in data_parts:
        crc = zlib.crc32(part, crc)
    DataEnd(data_section_crc=crc).write(out)
    data_parts.append(out.end())
    offset += len(data_parts[-1])

    summary_start = offset
    summary = RecordBuilder()
    groups = []

    def group(opcode, recs):
        g0 = summary.count
        for r in recs:
            r.write(summary)
        groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                    group_length=summary.count - g0))
    group(Opcode.SCHEMA, schema_recs)
    group(Opcode.CHANNEL, channel_recs)
    group(Opcode.STATISTICS, [Statistics(
        message_count=int(order.size), schema_count=len(schema_recs), channel_count=len(channel_recs),
        attachment_count=0, metadata_count=1, chunk_count=len(chunk_indexes), message_start_time=t_all0,
        message_end_time=t_all1,
        channel_message_counts={cid: len(t.log_times) for cid, t in enumerate(topics, 1)})])
    group(Opcode.CHUNK_INDEX, chunk_indexes)
    group(Opcode.METADATA_INDEX, [meta_index])
    summary_offset_start = summary_start + summary.count
    for g in groups:
        g.write(summary)
    sbytes = summary.end()
    footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
    scrc = zlib.crc32(footer_head, zlib.crc32(sbytes))
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=scrc).write(summary)
    summary.write(MAGIC)
    tail = summary.end()
    tmp = path + ".part"
    with open(tmp, "wb") as fh:
        for part in data_parts:
            fh.write(part)
        fh.write(sbytes)
        fh.write(tail)
    os.replace(tmp, path)
    with open(os.path.join(directory, "metadata.yaml"), "w", encoding="utf-8") as fh:
        fh.write(dump_yaml({"rosbag2_bagfile_information": info}))
    return path
