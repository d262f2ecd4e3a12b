"""Replay a bag through the estimator: the node's outputs, a CSV, plots and a summary.

``rotor-pendulum replay IN [--config CONFIG] --out OUTDIR [--topics ...] [--json]``

IN is a rosbag2 folder (metadata.yaml + MCAP files) or a bare ``.mcap`` with
``rotor_speed`` (sensor_msgs/JointState) and ``harmonic_load`` (geometry_msgs/WrenchStamped,
optionally ``harmonic_load/quadrature``) messages from any recorder.  Messages are taken in
bag (log) time and go through the node's input rules (``core.inputs``) and the node's
estimator, one output per accepted input (the live node coalesces bursts; given the same
messages one at a time it publishes the same numbers).  No ROS installation is needed:
MCAP is read with the ``mcap`` library and CDR with ``rotor_pendulum_ros.cdr``.

A truncated or corrupt file is read up to the record where it breaks; everything up to
there is written and the summary names the file and the byte offset.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import csv
import json
import math
import os
import sys
import time

import numpy as np
import yaml

from . import cdr
from .bag import RELIABLE, TRANSIENT_LOCAL, BagWriter
from .core.errors import InputError, RotorPendulumError
from .core.estimator import OK, Estimator
from .core.inputs import InputState

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DEFAULT_TOPICS = {"rotor_speed": "rotor_speed", "harmonic_load": "harmonic_load",
                  "quadrature": "harmonic_load/quadrature"}
ROOT_NAMES = ("m_x", "m_z", "m_y", "v_y", "v_z")
NODE = "rotor_vibration_estimator"


class ReplayError(RotorPendulumError):
    """Nothing could be read from the input."""


# -- reading ---------------------------------------------------------------------------------
def bag_files(path):
    """MCAP files of a bag folder (metadata.yaml order) or the bare file itself."""
    path = os.fspath(path)
    if os.path.isdir(path):
        meta = os.path.join(path, "metadata.yaml")
        files = []
        if os.path.exists(meta):
            try:
                with open(meta, encoding="utf-8") as fh:
                    info = yaml.safe_load(fh)["rosbag2_bagfile_information"]
                files = [os.path.join(path, f) for f in info.get("relative_file_paths", [])]
            except Exception as exc:
                raise ReplayError(f"{meta}: cannot be read as rosbag2 metadata ({exc})") from None
        if not files:
            files = sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith(".mcap"))
        if not files:
            raise ReplayError(f"{path}: no MCAP file in the bag folder")
        return files
    if not os.path.exists(path):
        raise ReplayError(f"{path}: no such file or folder")
    return [path]


class _Counting:
    def __init__(self, fh):
        self.fh = fh
        self.pos = 0

    def read(self, n=-1):
        b = self.fh.read(n)
        self.pos += len(b)
        return b

    def readinto(self, b):
        n = self.fh.readinto(b)
        self.pos += n or 0
        return n

    def seekable(self):
        return False

    def readable(self):
        return True


@dataclass
class ReadResult:
    messages: list = field(default_factory=list)     # (log_time, topic, msgtype, data)
    counts: dict = field(default_factory=dict)
    error: str | None = None


def read_messages(path, topics):
    """Messages on ``topics`` of every file of the bag, in log-time order; stops cleanly at
    the first broken record and reports where."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    res = ReadResult()
    for fname in bag_files(path):
        try:
            fh = open(fname, "rb")
        except OSError as exc:
            raise ReplayError(f"{fname}: cannot be opened ({exc.strerror})") from None
        with fh:
            cnt = _Counting(fh)
            schemas, channels = {}, {}
            good = 0
            nrec = 0
            try:
                for rec in StreamReader(cnt, record_size_limit=256 * 2 ** 20).records:
                    nrec += 1
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                    elif isinstance(rec, Message):
                        topic, mt = channels.get(rec.channel_id, (None, None))
                        if topic is not None and topic.lstrip("/") in topics:
                            res.messages.append((rec.log_time, topic.lstrip("/"), mt, rec.data))
                            res.counts[topic.lstrip("/")] = res.counts.get(topic.lstrip("/"), 0) + 1
                    good = cnt.pos
            except Exception as exc:
                kind = type(exc).__name__
                detail = str(exc).strip() or "unexpected end of data"
                res.error = (f"{fname}: broken at byte offset {good} of {os.path.getsize(fname)} "
                             f"(after record {nrec}): {kind}: {detail}")
                break
    res.messages.sort(key=lambda m: m[0])
    return res


# -- replay ----------------------------------------------------------------------------------
@dataclass
class ReplaySummary:
    input: str
    output: str
    messages_read: dict
    computed: int
    rejected: int
    rejections: dict
    peak_root_loads: dict
    seconds: float
    throughput_msgs_per_s: float
    error: str | None = None
    files: dict = field(default_factory=dict)

    def as_dict(self):
        return dict(self.__dict__)


def _progress(enabled):
    if not enabled:
        return lambda *a: None
    t0 = time.monotonic()
    state = {"shown": False}

    def show(done, total, what):
        el = time.monotonic() - t0
        if el < 1.0 and done < total:
            return
        frac = done / max(total, 1)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{what:<10} [{bar:<30}] {done}/{total} {el:5.1f}s")
        state["shown"] = True
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def replay(inp, estimator: Estimator, out_dir, topics=None, joint="main_rotor", progress=False,
           plots=True, frame_id="blade_root", modes_tolerance=None):
    """Run a bag through ``estimator``; write OUTDIR/{bag/, replay.csv, *.png, summary.json}.

    Natural frequencies are recomputed, as in the node, whenever Omega has moved by more
    than ``modes_tolerance`` (default: the estimator's ``frequency_tolerance``).
    """
    tol = estimator.settings.frequency_tolerance if modes_tolerance is None else modes_tolerance
    t_start = time.perf_counter()
    names = dict(DEFAULT_TOPICS, **(topics or {}))
    want = {names["rotor_speed"].lstrip("/"): "rotor_speed",
            names["harmonic_load"].lstrip("/"): "harmonic_load",
            names["quadrature"].lstrip("/"): "quadrature"}
    show = _progress(progress)
    read = read_messages(inp, set(want))
    if not read.messages and read.error:
        raise ReplayError(read.error)
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise ReplayError(f"{out_dir}: cannot create the output folder ({exc.strerror})") from None
    state = InputState(joint)
    pending = []               # (log_time, W, load, stamp_ns, input index)
    rejections, rejected_at = {}, []
    n = len(read.messages)
    for i, (t, topic, mt, data) in enumerate(read.messages):
        role = want[topic]
        try:
            if role == "rotor_speed":
                if mt and mt != JOINT_STATE:
                    raise InputError(topic, mt, f"must be {JOINT_STATE}")
                m = cdr.decode_joint_state(data)
                state.on_rotor_speed(m["name"], m["velocity"], m["stamp"] or t, estimator)
            else:
                if mt and mt != WRENCH_STAMPED:
                    raise InputError(topic, mt, f"must be {WRENCH_STAMPED}")
                m = cdr.decode_wrench_stamped(data)
                state.on_load(m["force"], m["torque"], m["stamp"] or t, quadrature=(role == "quadrature"))
        except (InputError, cdr.CdrError) as exc:
            key = str(exc).split(":", 1)[0]
            rejections[key] = rejections.get(key, 0) + 1
            rejected_at.append((t, str(exc)))
            continue
        cur = state.current(estimator)
        if cur is not None:
            pending.append((t, cur[0], cur[1], cur[2], i))
        if i % 2000 == 0:
            show(i, n, "decode")
    show(n, n, "decode")
    # all estimates at once
    if pending:
        W = np.array([p[1] for p in pending])
        L = np.array([p[2] for p in pending], dtype=complex)
        est = estimator.estimate_many(W, L)
    else:
        est = {"valid": np.zeros(0, bool)}
    valid = est["valid"]
    for (t, Wi, _, _, _), ok in zip(pending, valid):
        if not ok:
            rejections["rotor_speed(at rest)"] = rejections.get("rotor_speed(at rest)", 0) + 1
    # natural frequencies when Omega moved by more than the tolerance (the node's rule)
    modal_at = []
    last = None
    for k, (t, Wi, _, ns, _) in enumerate(pending):
        if last is None or abs(Wi - last) > tol:
            modal_at.append((k, t, Wi, ns))
            last = Wi
    modal_results = []
    for j, (k, t, Wi, ns) in enumerate(modal_at):
        m, _ = estimator.natural_frequencies(Wi, force=True)
        modal_results.append((k, t, ns, m))
        show(j + 1, len(modal_at), "modes")
    # outputs
    bag_dir = os.path.join(out_dir, "bag")
    if os.path.isdir(bag_dir) and os.listdir(bag_dir):
        import shutil
        shutil.rmtree(bag_dir)
    writer = BagWriter(bag_dir, name="replay")
    for t in ("/root_loads/real", "/root_loads/imag", "/pendulum_deflection/real", "/pendulum_deflection/imag"):
        writer.add_topic(t, WRENCH_STAMPED if "root" in t else JOINT_STATE, RELIABLE)
    writer.add_topic("/natural_frequencies", JOINT_STATE, TRANSIENT_LOCAL)
    writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", RELIABLE)
    rows = []
    peaks = {k: (0.0, None) for k in ROOT_NAMES}
    mi = 0
    current_modal = None
    last_diag_t = None
    computed = 0
    angle_names = [(a, n) for a, d in est.get("pendulum_angles", {}).items() for n in ("theta1", "theta2")]
    try:
        for k, (t, Wi, load, ns, _) in enumerate(pending):
            while mi < len(modal_results) and modal_results[mi][0] <= k:
                _, tm, nsm, current_modal = modal_results[mi]
                writer.write("/natural_frequencies", _modal_msg(current_modal, nsm, frame_id), tm)
                mi += 1
            if not valid[k]:
                continue
            computed += 1
            r = {nm: est["root_loads"][nm][k] for nm in ROOT_NAMES}
            force = (0.0, r["v_y"].real, r["v_z"].real)
            writer.write("/root_loads/real", cdr.encode_wrench_stamped(
                ns, frame_id, force, (r["m_x"].real, r["m_y"].real, r["m_z"].real)), t)
            writer.write("/root_loads/imag", cdr.encode_wrench_stamped(
                ns, frame_id, (0.0, r["v_y"].imag, r["v_z"].imag), (r["m_x"].imag, r["m_y"].imag, r["m_z"].imag)), t)
            if angle_names:
                vals = [est["pendulum_angles"][a][nm][k] for a, nm in angle_names]
                labels = [f"{a}/{nm}" for a, nm in angle_names]
                writer.write("/pendulum_deflection/real", cdr.encode_joint_state(
                    ns, frame_id, labels, [v.real for v in vals]), t)
                writer.write("/pendulum_deflection/imag", cdr.encode_joint_state(
                    ns, frame_id, labels, [v.imag for v in vals]), t)
            w = float(est["frequency"][k])
            level, message, values = _status(estimator, current_modal, Wi, w, bool(est["constrained"][k]))
            if last_diag_t is None or t - last_diag_t >= 1_000_000_000:
                writer.write("/diagnostics", cdr.encode_diagnostic_array(ns, [
                    {"level": OK, "name": f"{NODE}: inputs", "message": "replay", "hardware_id": "rotor_blade",
                     "values": {"computed": computed}},
                    {"level": level, "name": f"{NODE}: estimate", "message": message, "hardware_id": "rotor_blade",
                     "values": {kk: (f"{vv:.6g}" if isinstance(vv, float) else vv) for kk, vv in values.items()}}]), t)
                last_diag_t = t
            for nm in ROOT_NAMES:
                if abs(r[nm]) > peaks[nm][0]:
                    peaks[nm] = (abs(r[nm]), t)
            row = {"time_s": t * 1e-9, "rotor_speed_rad_s": Wi, "excitation_rad_s": w}
            for nm in ROOT_NAMES:
                row[f"{nm}_abs"] = abs(r[nm])
                row[f"{nm}_phase_deg"] = math.degrees(math.atan2(r[nm].imag, r[nm].real))
            for a, nm in angle_names:
                v = est["pendulum_angles"][a][nm][k]
                row[f"{a}_{nm}_abs_deg"] = math.degrees(abs(v))
                row[f"{a}_{nm}_phase_deg"] = math.degrees(math.atan2(v.imag, v.real))
            row["constrained"] = int(bool(est["constrained"][k]))
            row["level"] = level
            rows.append(row)
    finally:
        writer.close()
    csv_path = os.path.join(out_dir, "replay.csv")
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        if rows:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    elapsed = time.perf_counter() - t_start
    files = {"bag": bag_dir, "csv": csv_path}
    t0 = read.messages[0][0] if read.messages else 0
    if plots and rows:
        from .plots import campbell_operating_plot, replay_plot
        files["root_loads_png"] = replay_plot(rows, os.path.join(out_dir, "root_loads.png"), t0)
        files["campbell_png"] = campbell_operating_plot(estimator, rows, os.path.join(out_dir, "campbell.png"))
    summary = ReplaySummary(
        input=os.fspath(inp), output=os.fspath(out_dir), messages_read=read.counts, computed=computed,
        rejected=sum(rejections.values()), rejections=rejections,
        peak_root_loads={k: {"abs": v[0], "time_s": None if v[1] is None else v[1] * 1e-9} for k, v in peaks.items()},
        seconds=elapsed, throughput_msgs_per_s=(len(read.messages) / elapsed if elapsed > 0 else 0.0),
        error=read.error, files=files)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary.as_dict(), fh, indent=2)
    return summary


def _modal_msg(modal, ns, frame_id):
    names, vel, pos = [], [], []
    for k, m in enumerate(modal.modes, 1):
        names.append(f"mode{k}_{m.label}{'_PM' if m.pendulum_mode else ''}")
        vel.append(m.frequency)
        pos.append(m.frequency / modal.rotor_speed if modal.rotor_speed > 0 else 0.0)
    return cdr.encode_joint_state(ns, frame_id, names, pos, vel)


def _status(estimator, modal, W, w, constrained):
    keep = estimator.modal
    estimator.modal = modal
    try:
        return estimator.status(W, w, constrained, estimator.system(W))
    finally:
        estimator.modal = keep


def print_summary(s, stream=sys.stdout):
    o = stream
    o.write(f"replay of {s.input} -> {s.output}\n")
    o.write(f"  messages read: {', '.join(f'{k} {v}' for k, v in s.messages_read.items()) or 'none'}\n")
    o.write(f"  computed: {s.computed}; rejected: {s.rejected}"
            + (f" ({', '.join(f'{k}: {v}' for k, v in s.rejections.items())})" if s.rejections else "") + "\n")
    for k, v in s.peak_root_loads.items():
        if v["time_s"] is not None:
            unit = "N m" if k.startswith("m") else "N"
            o.write(f"  peak |{k}| = {v['abs']:.1f} {unit} at t = {v['time_s']:.3f} s\n")
    o.write(f"  {s.seconds:.2f} s ({s.throughput_msgs_per_s:.0f} input messages/s)\n")
    if s.error:
        o.write(f"  INCOMPLETE INPUT: {s.error}; the results up to there are written\n")
    for k, v in s.files.items():
        o.write(f"  {k}: {v}\n")
