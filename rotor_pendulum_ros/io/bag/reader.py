"""Reading bags past damage: :class:`BagReader` (see the package docstring)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import heapq
import io
import os
import stat
import struct
import zlib
from typing import Iterable, Iterator

from .errors import BagError
from .metadata import listed_files

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = range(1, 8)
OP_DATA_END = 0x0F
#: opcodes of the MCAP specification (0x01-0x0F) and its private range (0x80-0xFF)
VALID_OPCODES = frozenset(range(0x01, 0x10)) | frozenset(range(0x80, 0x100))
COMPRESSIONS = ("", "zstd", "lz4")
#: a chunk larger than this (uncompressed) is not decompressed: skipped and reported (a
#: recorder's chunks are a few MB; a larger one is damage or a compression bomb)
MAX_CHUNK_BYTES = 64 * 1024 * 1024
#: a message on a selected topic larger than this is skipped and counted (the topics read
#: carry a few hundred bytes: a JointState of one joint, a WrenchStamped)
MAX_MESSAGE_BYTES = 1024 * 1024
#: decoded messages held at once to put chunks that overlap in time into log-time order;
#: beyond it the earliest are released first and the order is the best this allows
MAX_HELD_BYTES = 64 * 1024 * 1024
#: messages of one log time kept to find duplicates among them (a bag whose log times are
#: all equal would keep every message)
MAX_SAME_TIME = 100_000
_REC = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_FOOTER = struct.Struct("<BQQQI")
_INDEX_HEAD = struct.Struct("<BQHI")
_U64, _U32 = struct.Struct("<Q"), struct.Struct("<I")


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
    """
    One message as recorded.

    Times [ns], sequence, topic, type, encoding and bytes, with the ``mcap`` library's Channel and
    Schema records it came with (for a faithful copy).
    """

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
    size: int = 0  # uncompressed bytes the chunk's header declares


class _FileView:
    """Bytes of a file read on demand by ``os.pread``: what ``mmap`` gave, without its
    SIGBUS when the file shrinks while it is read (a short read instead, which the reader
    reports as the file having changed)."""

    def __init__(self, fd, size):
        self.fd = fd
        self.size = size

    def __len__(self):
        return self.size

    def __getitem__(self, key):
        if isinstance(key, slice):
            start, stop, _ = key.indices(self.size)
            return os.pread(self.fd, max(stop - start, 0), start) if stop > start else b""
        data = os.pread(self.fd, 1, key if key >= 0 else self.size + key)
        if not data:
            raise IndexError(key)
        return data[0]

    def unpack(self, st, offset):
        """``st`` (a struct.Struct) unpacked at ``offset``; BagError if the file has shrunk."""
        data = self[offset: offset + st.size]
        if len(data) < st.size:
            raise BagError(f"the file shrank while it was read (at byte {offset})")
        return st.unpack(data)

    def find(self, sub, start=0, block=1 << 20):
        """The first offset >= ``start`` of ``sub``, or -1 (read a block at a time)."""
        while start < self.size:
            data = self[start: start + block + len(sub) - 1]
            i = data.find(sub)
            if i >= 0:
                return start + i
            if len(data) < block:
                return -1
            start += block
        return -1

    def close(self):
        os.close(self.fd)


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


def _decompress(chunk):
    """A chunk's records, decompressed to at most the size its header declares (which
    MAX_CHUNK_BYTES bounds): a header that understates it is damage, never a bomb.  (The
    mcap library bounds zstd by that size but decompresses lz4 whole.)"""
    size = int(chunk.uncompressed_size)
    if size > MAX_CHUNK_BYTES:
        raise BagError(f"a chunk of {size} bytes uncompressed (more than {MAX_CHUNK_BYTES})")
    if chunk.compression == "zstd":
        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data))
        parts, got = [], 0
        while got <= size:  # a bounded read: never more than size + 1 bytes
            block = reader.read(size + 1 - got)
            if not block:
                break
            parts.append(block)
            got += len(block)
        out = b"".join(parts)
    elif chunk.compression == "lz4":
        import lz4.frame

        d = lz4.frame.LZ4FrameDecompressor()
        out = d.decompress(chunk.data, max_length=size + 1)
    elif chunk.compression == "":
        out = bytes(chunk.data)
    else:
        raise BagError(f"unknown compression {chunk.compression!r}")
    if len(out) != size:
        raise BagError(
            f"the chunk decompresses to {'more' if len(out) > size else len(out)} bytes, "
            f"not the {size} its header declares"
        )
    return out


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


def bag_files(path: str | os.PathLike, warnings: list) -> list:
    """
    Return the MCAP files of a bag: a folder (metadata.yaml's order, else ``*.mcap``) or a file.

    Files listed twice are read once; missing ones are warnings.
    """
    path = os.fspath(path)
    if not os.path.lexists(path):
        raise BagError(f"{path}: no such file or folder")
    if not os.path.isdir(path):
        return [path]
    meta = os.path.join(path, "metadata.yaml")
    listed = []
    if os.path.lexists(meta):
        listed = listed_files(meta)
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


class BagReader:
    """
    Read the messages of a bag (folder or file) in log-time order; see the module docstring.

    ``topics``: names (leading slash optional) to yield, None for all.

    After (or during) :meth:`messages`: ``counts`` (messages yielded per topic),
    ``skipped`` (:class:`Skipped` ranges), ``duplicates``, ``warnings`` (text lines, the
    skipped ranges among them) and ``files`` (the files read).
    """

    def __init__(self, path: str | os.PathLike, topics: Iterable[str] | None = None) -> None:
        self.path = os.fspath(path)
        self.warnings = []
        self.skipped = []
        self.duplicates = 0
        self.oversized = {}  # topic -> messages larger than MAX_MESSAGE_BYTES, skipped
        self._overlap_warned = False
        self._same_time_warned = False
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

    def scan(self) -> BagReader:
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
                f.size = st.st_size
                fd = os.open(path, os.O_RDONLY)
                f.mm = _FileView(fd, f.size) if f.size else None
                if f.mm is None:
                    os.close(fd)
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

    def message_estimate(self) -> int:
        """
        About how many messages the bag holds (all topics).

        Counted from the summaries' message indexes where the files have them, else a file's bytes
        / 64. For decisions only (replay's parallelism), never for a result.
        """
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
            op, ln, s_start, so_start, crc = mm.unpack(_FOOTER, foot)
        except (struct.error, BagError):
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
                op, _, _, nbytes = f.mm.unpack(_INDEX_HEAD, idx)
                if op != OP_MESSAGE_INDEX:
                    return None
                total += nbytes // 16
        return total

    def _chunk_ref(self, f, p, ln):
        """A _ChunkRef for the chunk record at ``p`` if its header adds up, else None."""
        mm = f.mm
        if ln < _CHUNK_HEAD.size + 8 or p + 9 + ln > f.size:
            return None
        t0, t1, usize, _, clen = mm.unpack(_CHUNK_HEAD, p + 9)
        if t0 > t1 or clen > 8:
            return None
        q = p + 9 + _CHUNK_HEAD.size
        comp = bytes(mm[q: q + clen])
        try:
            if comp.decode("ascii") not in COMPRESSIONS:
                return None
        except UnicodeDecodeError:
            return None
        (rlen,) = mm.unpack(_U64, q + clen)
        if _CHUNK_HEAD.size + clen + 8 + rlen != ln:
            return None
        ref = _ChunkRef(f.index, p, p + 9 + ln, t0, t1)
        ref.size = int(usize)
        return ref

    def _chunk_valid(self, f, ref):
        """Decompress and check the CRC of a chunk found by resynchronisation."""
        try:
            from mcap.stream_reader import breakup_chunk

            chunk = _first_record(bytes(f.mm[ref.start: ref.end]))
            if chunk.uncompressed_size > MAX_CHUNK_BYTES:
                return False
            breakup_chunk(
                dataclasses.replace(chunk, compression="", data=_decompress(chunk)),
                validate_crc=True,
            )
            return True
        except Exception:
            return False

    def _resync(self, f, after):
        """Offset of the next chunk after ``after``: the summary's next indexed chunk, else
        the next offset holding a plausible chunk whose CRC checks; None if there is none."""
        for off in f.summary_chunks:
            if off >= after and off + 9 <= f.size:
                op, ln = f.mm.unpack(_REC, off)
                if op == OP_CHUNK and self._chunk_ref(f, off, ln) is not None:
                    return off
        q = after
        while True:
            q = f.mm.find(b"\x06", q)
            if q < 0 or q + 9 > f.size:
                return None
            _, ln = f.mm.unpack(_REC, q)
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
            op, ln = mm.unpack(_REC, p)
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
                elif ref.size > MAX_CHUNK_BYTES:
                    self._skip(
                        f, p, end, f"a chunk of {ref.size} bytes uncompressed, more than the "
                        f"reader decompresses ({MAX_CHUNK_BYTES}): not read", ref.messages
                    )
                    p = end
                    last_chunk = None
                    continue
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
                    (nbytes,) = mm.unpack(_U32, p + 9 + 2)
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
                f.mm.unpack(_U64, a + 9 + 2 + 4)[0]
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
    def channels(self) -> dict:
        """
        {topic: (message type, message encoding)} known from the files' channel records.

        From the summary, the top-level records and, failing those, the first chunks.
        """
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

            chunk = _first_record(bytes(f.mm[ref.start: ref.end]))
            plain = _decompress(chunk)
            return breakup_chunk(
                dataclasses.replace(chunk, compression="", data=plain), validate_crc=True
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
        if len(rec.data) > MAX_MESSAGE_BYTES:
            self.oversized[ch.topic] = self.oversized.get(ch.topic, 0) + 1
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

    def messages(self) -> Iterator[BagMessage]:
        """
        Every readable message on the selected topics, in log-time order, duplicates once.

        See ``skipped``, ``duplicates`` and ``warnings`` afterwards.
        """
        self.scan()
        refs = self._refs
        files = {f.index: f for f in self._files}
        seen_t, seen = None, set()
        for m in self._ordered(refs, files):
            t = m.log_time
            key = (m.topic, m.publish_time, m.sequence, m.data)
            if t != seen_t:
                seen_t, seen = t, set()
            elif len(seen) >= MAX_SAME_TIME:
                if not self._same_time_warned:
                    self._same_time_warned = True
                    self._warn(
                        f"more than {MAX_SAME_TIME} messages share one log time: duplicates "
                        "among them are looked for only within each run of that many"
                    )
                seen = set()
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
        for topic, n in sorted(self.oversized.items()):
            self._warn(
                f"{n} message(s) on {topic} larger than {MAX_MESSAGE_BYTES} bytes were skipped "
                "(the topics read carry a few hundred bytes)"
            )

    def _ordered(self, refs, files):
        """The chunks' messages in log-time order: a chunk that no later chunk overlaps
        goes out as it is; overlapping ones through a heap that holds at most
        MAX_HELD_BYTES of messages (beyond it the earliest are released, and the order
        is the best that allows: said once in ``warnings``)."""
        heap = []
        counter = 0
        held = 0
        i = 0
        while i < len(refs) or heap:
            if not heap:
                batch = sorted(
                    self._decode(files[refs[i].file], refs[i]), key=lambda m: m.log_time
                )
                i += 1
                if batch and (i == len(refs) or refs[i].t0 > batch[-1].log_time):
                    yield from batch
                    continue
                for m in batch:
                    heapq.heappush(heap, (m.log_time, counter, m))
                    counter += 1
                    held += len(m.data)
            while i < len(refs) and (not heap or refs[i].t0 <= heap[0][0]):
                if held > MAX_HELD_BYTES:
                    if not self._overlap_warned:
                        self._overlap_warned = True
                        self._warn(
                            f"chunks overlap in time beyond the {MAX_HELD_BYTES >> 20} MB the "
                            "reader holds to sort them: messages are released earliest "
                            "first, and some may come after later ones"
                        )
                    break
                for m in self._decode(files[refs[i].file], refs[i]):
                    heapq.heappush(heap, (m.log_time, counter, m))
                    counter += 1
                    held += len(m.data)
                i += 1
            if not heap:
                continue
            _, _, m = heapq.heappop(heap)
            held -= len(m.data)
            yield m

    def close(self) -> None:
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
