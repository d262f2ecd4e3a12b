"""Plain CDR (XCDR1, little endian) for the few message types the estimator exchanges.

No ROS imports: bags are read and written without rclpy (replay, sample bags).  Encoded
messages are byte-exact ROS 2 CDR: the 4-byte encapsulation header, primitives aligned to
their size from the start of the payload, strings as uint32 length (with the NUL) + bytes
+ NUL, sequences as uint32 count + elements; the total length is padded to a multiple of 4
as the middleware sends it.

Messages are plain dicts: ``{"stamp": ns, "frame_id": str, ...}``.  One decoder per type;
every length and count in the bytes is checked against what is left before it is used, so
hostile bytes give a :class:`CdrError` naming the type and the byte, never a huge
allocation.  The batch encoders (``batch_*``) write many messages of one layout as rows of
a numpy array, byte-equal to the one-message encoders.
"""

from __future__ import annotations

import struct

import numpy as np

HEADER_LE = b"\x00\x01\x00\x00"


class CdrError(ValueError):
    """Bytes that are not a CDR message of the expected type."""


class _Writer:
    def __init__(self):
        self.buf = bytearray()
        self.slots = []  # byte offsets (in the finished message) of every float64

    def align(self, n):
        pad = (-len(self.buf)) % n
        self.buf += b"\x00" * pad

    def u8(self, v):
        self.buf += struct.pack("<B", v)

    def i32(self, v):
        self.align(4)
        self.buf += struct.pack("<i", v)

    def u32(self, v):
        self.align(4)
        self.buf += struct.pack("<I", v)

    def f64(self, v):
        self.align(8)
        self.slots.append(4 + len(self.buf))
        self.buf += struct.pack("<d", v)

    def f64s(self, vals):
        self.u32(len(vals))
        if vals:
            self.align(8)
            self.slots.extend(4 + len(self.buf) + 8 * i for i in range(len(vals)))
            self.buf += struct.pack(f"<{len(vals)}d", *vals)

    def string(self, s):
        b = s.encode("utf-8")
        self.u32(len(b) + 1)
        self.buf += b + b"\x00"

    def strings(self, vals):
        self.u32(len(vals))
        for s in vals:
            self.string(s)

    def header(self, stamp_ns, frame_id):
        stamp_ns = int(stamp_ns)
        self.i32(stamp_ns // 1_000_000_000)
        self.u32(stamp_ns % 1_000_000_000)
        self.string(frame_id)

    def done(self):
        self.align(4)
        return HEADER_LE + bytes(self.buf)


class _Reader:
    """Bounds-checked reads from a CDR payload (offsets from the end of the 4-byte
    encapsulation header, where alignment counts from)."""

    __slots__ = ("d", "p", "n", "what")

    def __init__(self, data, what):
        if len(data) < 4 or data[0] != 0 or data[1] != 1:
            raise CdrError(f"{what}: not little-endian CDR (encapsulation {bytes(data[:4])!r})")
        self.d = memoryview(data)[4:]
        self.n = len(self.d)
        self.p = 0
        self.what = what

    def _need(self, k):
        if self.p + k > self.n:
            raise CdrError(f"{self.what}: truncated at byte {self.p + 4} of {self.n + 4}")

    def _count(self, size):
        """A sequence length, checked against the bytes left (``size`` per element)."""
        n = self.u32()
        if n * size > self.n - self.p:
            raise CdrError(
                f"{self.what}: sequence of {n} elements at byte {self.p + 4} "
                f"does not fit in {self.n + 4} bytes"
            )
        return n

    def u8(self):
        self._need(1)
        v = self.d[self.p]
        self.p += 1
        return v

    def i32(self):
        self.p += (-self.p) % 4
        self._need(4)
        (v,) = _I32.unpack_from(self.d, self.p)
        self.p += 4
        return v

    def u32(self):
        self.p += (-self.p) % 4
        self._need(4)
        (v,) = _U32.unpack_from(self.d, self.p)
        self.p += 4
        return v

    def f64(self):
        self.p += (-self.p) % 8
        self._need(8)
        (v,) = _F64.unpack_from(self.d, self.p)
        self.p += 8
        return v

    def f64s(self):
        n = self._count(8)
        if n == 0:
            return []
        self.p += (-self.p) % 8
        self._need(8 * n)
        vals = list(struct.unpack_from(f"<{n}d", self.d, self.p))
        self.p += 8 * n
        return vals

    def string(self):
        n = self._count(1)
        if n == 0:
            return ""
        if self.d[self.p + n - 1] != 0:
            raise CdrError(f"{self.what}: string at byte {self.p + 4} is not NUL-terminated")
        s = bytes(self.d[self.p: self.p + n - 1]).decode("utf-8", errors="replace")
        self.p += n
        return s

    def strings(self):
        return [self.string() for _ in range(self._count(5))]

    def header(self):
        sec = self.i32()
        nsec = self.u32()
        if nsec >= 1_000_000_000:
            raise CdrError(f"{self.what}: header stamp nanosec {nsec} is not below 1e9")
        return sec * 1_000_000_000 + nsec, self.string()


_I32, _U32, _F64 = struct.Struct("<i"), struct.Struct("<I"), struct.Struct("<d")
_HEAD = struct.Struct("<iII")  # stamp sec, nanosec, frame_id length
_SIX = struct.Struct("<6d")


# -- rosgraph_msgs/msg/Clock ---------------------------------------------------------------
_CLOCK = struct.Struct("<4xiI")


def encode_clock(stamp):
    """A Clock message (sim time ``stamp`` [ns])."""
    w = _Writer()
    w.i32(int(stamp) // 1_000_000_000)
    w.u32(int(stamp) % 1_000_000_000)
    return w.done()


def decode_clock(data):
    """The sim time [ns] of a Clock message."""
    d = bytes(data[:12])
    if len(d) < 12 or d[0] != 0 or d[1] != 1:
        raise CdrError(f"rosgraph_msgs/msg/Clock: not 12 bytes of little-endian CDR ({d!r})")
    sec, nsec = _CLOCK.unpack(d)
    if nsec >= 1_000_000_000:
        raise CdrError(f"rosgraph_msgs/msg/Clock: nanosec {nsec} is not below 1e9")
    return sec * 1_000_000_000 + nsec


# -- sensor_msgs/msg/JointState ------------------------------------------------------------
def encode_joint_state(stamp, frame_id="", name=(), position=(), velocity=(), effort=()):
    w = _Writer()
    w.header(stamp, frame_id)
    w.strings(list(name))
    w.f64s(list(position))
    w.f64s(list(velocity))
    w.f64s(list(effort))
    return w.done()


def decode_joint_state(data):
    """A JointState's fields; every length is checked against the bytes left (the input
    decoder of replay: written out, without the generic reader's calls, for speed)."""
    what = "sensor_msgs/msg/JointState"
    d = memoryview(data)
    if len(d) < 4 or d[0] != 0 or d[1] != 1:
        raise CdrError(f"{what}: not little-endian CDR (encapsulation {bytes(d[:4])!r})")
    end = len(d)
    try:
        sec, nsec, k = _HEAD.unpack_from(d, 4)
        if nsec >= 1_000_000_000:
            raise CdrError(f"{what}: header stamp nanosec {nsec} is not below 1e9")
        p = 16
        if p + k > end or (k and d[p + k - 1] != 0):
            raise CdrError(
                f"{what}: frame_id at byte {p} runs past the end or is not NUL-terminated"
            )
        frame = bytes(d[p: p + k - 1]).decode("utf-8", errors="replace") if k else ""
        p += k
        p += (-(p - 4)) % 4
        (cnt,) = _U32.unpack_from(d, p)
        p += 4
        if cnt * 5 > end - p:
            raise CdrError(f"{what}: {cnt} names at byte {p} do not fit in {end} bytes")
        names = []
        for _ in range(cnt):
            p += (-(p - 4)) % 4
            (k,) = _U32.unpack_from(d, p)
            p += 4
            if p + k > end or (k and d[p + k - 1] != 0):
                raise CdrError(
                    f"{what}: name at byte {p} runs past the end or is not NUL-terminated"
                )
            names.append(bytes(d[p: p + k - 1]).decode("utf-8", errors="replace") if k else "")
            p += k
        arrays = []
        for _ in range(3):
            p += (-(p - 4)) % 4
            (cnt,) = _U32.unpack_from(d, p)
            p += 4
            if cnt:
                p += (-(p - 4)) % 8
                if p + 8 * cnt > end:
                    raise CdrError(f"{what}: {cnt} values at byte {p} do not fit in {end} bytes")
                arrays.append(list(struct.unpack_from(f"<{cnt}d", d, p)))
                p += 8 * cnt
            else:
                arrays.append([])
    except struct.error:
        raise CdrError(f"{what}: truncated ({end} bytes)") from None
    return {
        "stamp": sec * 1_000_000_000 + nsec,
        "frame_id": frame,
        "name": names,
        "position": arrays[0],
        "velocity": arrays[1],
        "effort": arrays[2],
    }


# -- geometry_msgs/msg/WrenchStamped -------------------------------------------------------
def encode_wrench_stamped(stamp, frame_id="", force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0)):
    w = _Writer()
    w.header(stamp, frame_id)
    for v in tuple(force) + tuple(torque):
        w.f64(float(v))
    return w.done()


def decode_wrench_stamped(data):
    what = "geometry_msgs/msg/WrenchStamped"
    d = memoryview(data)
    if len(d) < 4 or d[0] != 0 or d[1] != 1:
        raise CdrError(f"{what}: not little-endian CDR (encapsulation {bytes(d[:4])!r})")
    try:
        sec, nsec, k = _HEAD.unpack_from(d, 4)
        if nsec >= 1_000_000_000:
            raise CdrError(f"{what}: header stamp nanosec {nsec} is not below 1e9")
        p = 16
        if p + k > len(d) or (k and d[p + k - 1] != 0):
            raise CdrError(
                f"{what}: frame_id at byte {p} runs past the end or is not NUL-terminated"
            )
        frame = bytes(d[p: p + k - 1]).decode("utf-8", errors="replace") if k else ""
        p += k
        p += (-(p - 4)) % 8
        v = _SIX.unpack_from(d, p)
    except struct.error:
        raise CdrError(f"{what}: truncated ({len(d)} bytes)") from None
    return {
        "stamp": sec * 1_000_000_000 + nsec,
        "frame_id": frame,
        "force": v[:3],
        "torque": v[3:],
    }


# -- diagnostic_msgs/msg/DiagnosticArray ---------------------------------------------------
def encode_diagnostic_array(stamp, statuses, frame_id=""):
    """``statuses``: dicts with level (int), name, message, hardware_id, values {k: v}."""
    w = _Writer()
    w.header(stamp, frame_id)
    w.u32(len(statuses))
    for s in statuses:
        w.u8(int(s["level"]))
        w.string(s["name"])
        w.string(s["message"])
        w.string(s.get("hardware_id", ""))
        vals = s.get("values", {})
        w.u32(len(vals))
        for k, v in vals.items():
            w.string(str(k))
            w.string(str(v))
    return w.done()


def decode_diagnostic_array(data):
    r = _Reader(data, "diagnostic_msgs/msg/DiagnosticArray")
    stamp, frame = r.header()
    out = []
    for _ in range(r.u32()):
        level = r.u8()
        name, message, hw = r.string(), r.string(), r.string()
        vals = {}
        for _ in range(r.u32()):
            k = r.string()
            vals[k] = r.string()
        out.append(
            {"level": level, "name": name, "message": message, "hardware_id": hw, "values": vals}
        )
    return {"stamp": stamp, "frame_id": frame, "status": out}


# -- many messages of one layout at once (replay) ------------------------------------------
def _batch(template, stamps, values):
    """(n, M) uint8: ``template`` (a finished _Writer) repeated, with the header stamp and
    every float64 slot replaced per row; ``values`` (n, n_slots)."""
    msg = template.done()
    n = len(stamps)
    out = np.empty((n, len(msg)), dtype=np.uint8)
    out[:] = np.frombuffer(msg, dtype=np.uint8)
    fields = {
        "names": ["sec", "nsec"] + [f"v{i}" for i in range(len(template.slots))],
        "formats": ["<i4", "<u4"] + ["<f8"] * len(template.slots),
        "offsets": [4, 8] + list(template.slots),
        "itemsize": len(msg),
    }
    view = out.view(np.dtype(fields)).reshape(n)
    st = np.asarray(stamps, dtype=np.int64)
    view["sec"] = st // 1_000_000_000
    view["nsec"] = st % 1_000_000_000
    vals = np.asarray(values, dtype=float).reshape(n, len(template.slots))
    for i in range(len(template.slots)):
        view[f"v{i}"] = vals[:, i]
    return out


def batch_wrench_stamped(stamps, frame_id, force, torque):
    """n WrenchStamped messages (rows of an (n, M) uint8 array), byte-equal to
    :func:`encode_wrench_stamped`; ``force``, ``torque`` (n, 3)."""
    w = _Writer()
    w.header(0, frame_id)
    for _ in range(6):
        w.f64(0.0)
    return _batch(
        w, stamps, np.concatenate([np.asarray(force, float), np.asarray(torque, float)], axis=1)
    )


def batch_joint_state(stamps, frame_id, names, position, velocity=None):
    """n JointState messages with fixed ``names``, ``position`` (n, len(names)) and
    optionally ``velocity`` (n, len(names)), empty effort; byte-equal to
    :func:`encode_joint_state`."""
    w = _Writer()
    w.header(0, frame_id)
    w.strings(list(names))
    w.f64s([0.0] * len(names))
    w.f64s([] if velocity is None else [0.0] * len(names))
    w.f64s([])
    vals = np.asarray(position, float).reshape(len(stamps), -1)
    if velocity is not None:
        vals = np.concatenate([vals, np.asarray(velocity, float).reshape(len(stamps), -1)], axis=1)
    return _batch(w, stamps, vals)
