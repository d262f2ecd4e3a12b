"""Replay a bag through the estimator: the node's outputs, a CSV, plots and a summary.

``rotor-pendulum replay IN [--config CONFIG] --out OUTDIR [--topics ...] [--json]``

IN is a rosbag2 folder (metadata.yaml + MCAP files) or a bare ``.mcap`` with
``rotor_speed`` (sensor_msgs/JointState) and ``harmonic_load`` (geometry_msgs/WrenchStamped,
optionally ``harmonic_load/quadrature``) messages from any recorder.  Messages are taken in
bag (log) time and go through the node's input rules (``core.inputs``) and the node's
estimator, one output per accepted input (the live node coalesces bursts; given the same
messages one at a time it publishes the same numbers).  No ROS installation is needed:
MCAP is read and the output bag written whole by ``rotor_pendulum_ros.mcapfile``, CDR by
``rotor_pendulum_ros.cdr`` (batch encoders for the fixed-layout outputs).  All estimates
are computed in one vectorised call (``Estimator.estimate_many``); the natural frequencies
follow the node's rule (recomputed when Omega moved by more than the tolerance), so their
count, not the message count, sets the cost of a run-up.

A truncated or corrupt file is read up to the record where it breaks; everything up to
there is written and the summary names the file and the byte offset.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
import sys
import time

import numpy as np
import yaml

from . import cdr, mcapfile
from .bag import RELIABLE, TRANSIENT_LOCAL
from .core.errors import InputError, RotorPendulumError
from .core.estimator import OK, WARN, Estimator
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


@dataclass
class ReadResult:
    messages: list = field(default_factory=list)     # (log_time, topic, msgtype, data)
    counts: dict = field(default_factory=dict)
    error: str | None = None


def read_messages(path, topics):
    """Messages on ``topics`` of every file of the bag, in log-time order; stops cleanly at
    the first broken record and reports its byte offset (``mcapfile.read_messages``)."""
    res = ReadResult()
    for fname in bag_files(path):
        try:
            mcapfile.read_messages(fname, topics, res.messages, res.counts)
        except OSError as exc:
            raise ReplayError(f"{fname}: cannot be opened ({exc.strerror})") from None
        except mcapfile.McapError as exc:
            res.error = f"{fname}: broken at byte offset {exc.offset} of {os.path.getsize(fname)}: {exc}"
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
    pending = []               # (log_time, W, load, stamp_ns)
    rejections = {}
    n = len(read.messages)
    for i, (t, topic, mt, data) in enumerate(read.messages):
        role = want[topic]
        try:
            if role == "rotor_speed":
                if mt and mt != JOINT_STATE:
                    raise InputError(topic, mt, f"must be {JOINT_STATE}")
                stamp, joints, vel = cdr.joint_state_velocities(data)
                state.on_rotor_speed(joints, vel, stamp or t, estimator)
            else:
                if mt and mt != WRENCH_STAMPED:
                    raise InputError(topic, mt, f"must be {WRENCH_STAMPED}")
                stamp, force, torque = cdr.wrench_values(data)
                state.on_load(force, torque, stamp or t, quadrature=(role == "quadrature"))
        except (InputError, cdr.CdrError) as exc:
            key = str(exc).split(":", 1)[0]
            rejections[key] = rejections.get(key, 0) + 1
            continue
        cur = state.current(estimator)
        if cur is not None:
            pending.append((t, cur[0], cur[1], cur[2]))
        if i % 5000 == 0:
            show(i, n, "decode")
    show(n, n, "decode")
    m = len(pending)
    T = np.array([p[0] for p in pending], dtype=np.int64)
    W = np.array([p[1] for p in pending], dtype=float)
    L = np.array([p[2] for p in pending], dtype=complex).reshape(m, 3)
    NS = np.array([p[3] for p in pending], dtype=np.int64)
    est = estimator.estimate_many(W, L)          # all estimates at once
    valid = est["valid"]
    if np.any(~valid):
        rejections["rotor_speed(at rest)"] = rejections.get("rotor_speed(at rest)", 0) + int(np.sum(~valid))
    # natural frequencies when Omega moved by more than the tolerance (the node's rule)
    modal_at, last = [], None
    for k, Wi in enumerate(W.tolist()):
        if last is None or abs(Wi - last) > tol:
            modal_at.append(k)
            last = Wi
    modal_results = []
    for j, k in enumerate(modal_at):
        mres, _ = estimator.natural_frequencies(float(W[k]), force=True)
        modal_results.append(mres)
        show(j + 1, len(modal_at), "modes")
    # outputs, topic by topic as arrays
    ok = np.where(valid)[0]
    r = {nm: est["root_loads"][nm][ok] for nm in ROOT_NAMES}
    w = est["frequency"][ok]
    constrained = est["constrained"][ok]
    t_ok, ns_ok = T[ok], NS[ok]
    seg = np.searchsorted(np.array(modal_at, dtype=np.int64), ok, side="right") - 1   # modal result per row
    levels = _levels(estimator, modal_results, seg, W[ok], w, constrained)
    torque = lambda part: np.stack([part(r["m_x"]), part(r["m_y"]), part(r["m_z"])], axis=1)
    force = lambda part: np.stack([np.zeros(ok.size), part(r["v_y"]), part(r["v_z"])], axis=1)
    topics_out = [
        mcapfile.Topic("/natural_frequencies", JOINT_STATE, TRANSIENT_LOCAL, T[modal_at] if modal_at else [],
                       [_modal_msg(mres, int(NS[k]), frame_id) for k, mres in zip(modal_at, modal_results)]),
        mcapfile.Topic("/root_loads/real", WRENCH_STAMPED, RELIABLE, t_ok,
                       cdr.batch_wrench_stamped(ns_ok, frame_id, force(np.real), torque(np.real))),
        mcapfile.Topic("/root_loads/imag", WRENCH_STAMPED, RELIABLE, t_ok,
                       cdr.batch_wrench_stamped(ns_ok, frame_id, force(np.imag), torque(np.imag)))]
    angle_names = [(a, nm) for a, d in est.get("pendulum_angles", {}).items() for nm in ("theta1", "theta2")]
    ang = np.stack([est["pendulum_angles"][a][nm][ok] for a, nm in angle_names], axis=1) if angle_names \
        else np.zeros((ok.size, 0), complex)
    if angle_names:
        labels = [f"{a}/{nm}" for a, nm in angle_names]
        topics_out += [
            mcapfile.Topic("/pendulum_deflection/real", JOINT_STATE, RELIABLE, t_ok,
                           cdr.batch_joint_state(ns_ok, frame_id, labels, ang.real)),
            mcapfile.Topic("/pendulum_deflection/imag", JOINT_STATE, RELIABLE, t_ok,
                           cdr.batch_joint_state(ns_ok, frame_id, labels, ang.imag))]
    diag_t, diag_msgs, last_diag_t = [], [], None
    for j, t in enumerate(t_ok.tolist()):          # one diagnostics message a second, as the node
        if last_diag_t is None or t - last_diag_t >= 1_000_000_000:
            mres = modal_results[seg[j]] if seg[j] >= 0 else None
            level, message, values = estimator.status(float(W[ok[j]]), float(w[j]), bool(constrained[j]), mres)
            diag_msgs.append(cdr.encode_diagnostic_array(int(ns_ok[j]), [
                {"level": OK, "name": f"{NODE}: inputs", "message": "replay", "hardware_id": "rotor_blade",
                 "values": {"computed": j + 1}},
                {"level": level, "name": f"{NODE}: estimate", "message": message, "hardware_id": "rotor_blade",
                 "values": {kk: (f"{vv:.6g}" if isinstance(vv, float) else vv) for kk, vv in values.items()}}]))
            diag_t.append(t)
            last_diag_t = t
    topics_out.append(mcapfile.Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", RELIABLE,
                                     diag_t, diag_msgs))
    bag_dir = os.path.join(out_dir, "bag")
    if os.path.isdir(bag_dir) and os.listdir(bag_dir):
        import shutil
        shutil.rmtree(bag_dir)
    mcapfile.write_bag(bag_dir, "replay", topics_out)
    # CSV and summary
    cols = {"time_s": t_ok * 1e-9, "rotor_speed_rad_s": W[ok], "excitation_rad_s": w}
    for nm in ROOT_NAMES:
        cols[f"{nm}_abs"] = np.abs(r[nm])
        cols[f"{nm}_phase_deg"] = np.degrees(np.angle(r[nm]))
    for j, (a, nm) in enumerate(angle_names):
        cols[f"{a}_{nm}_abs_deg"] = np.degrees(np.abs(ang[:, j]))
        cols[f"{a}_{nm}_phase_deg"] = np.degrees(np.angle(ang[:, j]))
    cols["constrained"] = constrained.astype(int)
    cols["level"] = levels
    csv_path = os.path.join(out_dir, "replay.csv")
    _write_csv(csv_path, cols)
    peaks = {}
    for nm in ROOT_NAMES:
        if ok.size:
            j = int(np.argmax(np.abs(r[nm])))
            peaks[nm] = {"abs": float(abs(r[nm][j])), "time_s": float(t_ok[j] * 1e-9)}
        else:
            peaks[nm] = {"abs": 0.0, "time_s": None}
    elapsed = time.perf_counter() - t_start
    files = {"bag": bag_dir, "csv": csv_path}
    t0 = read.messages[0][0] if read.messages else 0
    if plots and ok.size:
        from .plots import campbell_operating_plot, replay_plot
        rows = _rows(cols)
        files["root_loads_png"] = replay_plot(rows, os.path.join(out_dir, "root_loads.png"), t0)
        files["campbell_png"] = campbell_operating_plot(estimator, rows, os.path.join(out_dir, "campbell.png"))
    summary = ReplaySummary(
        input=os.fspath(inp), output=os.fspath(out_dir), messages_read=read.counts, computed=int(ok.size),
        rejected=sum(rejections.values()), rejections=rejections, peak_root_loads=peaks,
        seconds=elapsed, throughput_msgs_per_s=(n / elapsed if elapsed > 0 else 0.0),
        error=read.error, files=files)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as fh:
        json.dump(summary.as_dict(), fh, indent=2)
    return summary


def _levels(estimator, modal_results, seg, W, w, constrained):
    """Diagnostic level of every output row (vectorised ``Estimator.status``)."""
    level = np.zeros(w.size, dtype=int)
    for i, mres in enumerate(modal_results):
        sel = np.where(seg == i)[0]
        if sel.size and mres.modes:
            level[sel[estimator.nearest_modes(mres, w[sel])[1]]] = WARN
    for j in np.where(constrained & (level == OK))[0]:      # at a pendulum frequency (rare)
        mres = modal_results[seg[j]] if seg[j] >= 0 else None
        level[j] = estimator.status(float(W[j]), float(w[j]), True, mres)[0]
    return level


def _write_csv(path, cols):
    names = list(cols)
    ints = {"constrained", "level"}
    fmt = ",".join("%d" if k in ints else "%.12g" for k in names) + "\n"
    data = np.column_stack([np.asarray(cols[k], dtype=float) for k in names]) if names else np.zeros((0, 0))
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(names) + "\n")
        fh.write("".join(fmt % tuple(row) for row in data.tolist()))


def _rows(cols):
    names = list(cols)
    return [dict(zip(names, vals)) for vals in zip(*(np.asarray(cols[k]).tolist() for k in names))]


def _modal_msg(modal, ns, frame_id):
    names, vel, pos = [], [], []
    for k, m in enumerate(modal.modes, 1):
        names.append(f"mode{k}_{m.label}{'_PM' if m.pendulum_mode else ''}")
        vel.append(m.frequency)
        pos.append(m.frequency / modal.rotor_speed if modal.rotor_speed > 0 else 0.0)
    return cdr.encode_joint_state(ns, frame_id, names, pos, vel)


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
