"""Replay a bag through the estimator: the node's outputs, a CSV, plots and a summary.

``rotor-pendulum replay IN [--config CONFIG] --out OUTDIR [--topics ...] [--force] [--json]``

IN is a rosbag2 folder (metadata.yaml + MCAP files) or a bare ``.mcap`` from any recorder.
Its messages are read in log-time order by :class:`~rotor_pendulum_ros.io.bag.BagReader`
(every file, past damaged records, duplicates once), go through the node's input rules
(``core.inputs``, with the record's log time as the clock) and the node's estimator, one
output per accepted input (the live node coalesces bursts; given the same messages one at a
time it publishes the same numbers).  The natural frequencies follow the node's rule
(recomputed when Omega moved by more than the tolerance).

Streaming: messages are taken in batches (vectorised estimates, ``Estimator.estimate_many``),
and each batch's outputs go to the output bag and the CSV at once; what is kept for the end
is bounded (running peaks, a max-preserving decimation for the plots), so memory does not
grow with the bag's length.

Output safety: OUTDIR may not hold the input; replay writes only its own files (``bag/``,
``replay.csv``, ``summary.json``, ``root_loads.png``, ``campbell.png``), never over files that
exist unless ``force``, and then only over its own earlier outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
import sys
import time

import numpy as np

from . import contract, outputs
from .contract import NODE_FQN, hub_topic_orders, order_topic, role_order
from .core.errors import InputError, RotorPendulumError
from .core.estimator import OK, WARN, Estimator, ModalSchedule
from .core.inputs import InputState
from .core.sensing import measured_root_loads
from .core.response import ROOT_LOADS
from .io import cdr
from .io.bag import BagError, BagReader, BagWriter
from .io.msgdefs import JOINT_STATE, WRENCH_STAMPED
from .worker import ModalChain
from .contract import offered

#: the node name replay's diagnostics carry (the node's default)
NODE = NODE_FQN
#: files replay writes in OUTDIR (and nothing else)
OUTPUT_FILES = (
    "replay.csv",
    "summary.json",
    "root_loads.png",
    "campbell.png",
    "hub_loads.png",
    "sensing.csv",
)
BAG_FILES = ("metadata.yaml", "replay_0.mcap")
#: units of the CSV columns (README)
UNITS = {"m_x": "N_m", "m_z": "N_m", "m_y": "N_m", "v_y": "N", "v_z": "N"}
#: hub-load components (CSV columns hub<n>_<component>_abs_<unit>, summary peak_hub_loads)
HUB_COMPONENTS = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")


def role_type(role):
    """The message type of input role ``role`` (``contract.ROLES``)."""
    return contract.role(role).msgtype


class ReplayError(RotorPendulumError):
    """The replay cannot run (nothing readable, an unsafe output folder, unknown topics)."""


# -- output folder -------------------------------------------------------------------------
def _inside(path, folder):
    path, folder = os.path.realpath(path), os.path.realpath(folder)
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def prepare_output(inp, out_dir, force=False):
    """Check that replay may write its outputs into ``out_dir``; with ``force`` remove its
    own earlier outputs (only those).  Raises ReplayError with one line otherwise."""
    out_dir = os.fspath(out_dir)
    if _inside(inp, out_dir):
        raise ReplayError(
            f"--out {out_dir} holds the input {os.fspath(inp)}: replay never writes where its "
            "input is; choose another folder"
        )
    if os.path.lexists(out_dir) and not os.path.isdir(out_dir):
        raise ReplayError(f"--out {out_dir} exists and is not a folder")
    bag = os.path.join(out_dir, "bag")
    present = [f for f in OUTPUT_FILES if os.path.lexists(os.path.join(out_dir, f))]
    if os.path.lexists(bag):
        present.append("bag/")
    if not present:
        return
    if not force:
        raise ReplayError(
            f"{out_dir} already holds {', '.join(present)}: replay never overwrites; "
            "use --force to replace replay's own earlier outputs, or another --out"
        )
    if os.path.lexists(bag):
        foreign = sorted(set(os.listdir(bag)) - set(BAG_FILES)) if os.path.isdir(bag) else ["bag"]
        if foreign:
            raise ReplayError(
                f"{bag} holds files replay did not write ({', '.join(foreign[:5])}): "
                "not replaced even with --force"
            )
    for f in OUTPUT_FILES:
        p = os.path.join(out_dir, f)
        if os.path.lexists(p) and not os.path.isfile(p):
            raise ReplayError(f"{p} is not a file replay wrote: not replaced even with --force")
    for f in OUTPUT_FILES:
        p = os.path.join(out_dir, f)
        if os.path.lexists(p):
            os.remove(p)
    if os.path.isdir(bag):
        for f in BAG_FILES:
            if os.path.lexists(os.path.join(bag, f)):
                os.remove(os.path.join(bag, f))
        os.rmdir(bag)


# -- topics --------------------------------------------------------------------------------
def resolve_topics(channels, requested=None, orders=()):
    """{role: topic in the bag} for the input roles.  Requested names (``--topics``) are
    taken as given; otherwise the default name, else the one topic of the role's type
    (a further order's load topics, ``orders``: the default name or the one topic ending
    with it, as under a namespace).  Raises ReplayError naming the topics present when a
    role is ambiguous."""
    requested = dict(requested or {})
    present = {t.lstrip("/"): (t, mt) for t, (mt, _) in channels.items()}
    out = {}
    # optional roles found by name (also under a namespace): further orders' loads and
    # virtual sensing's measured root loads
    defaults = contract.input_roles(orders)
    by_name = {r: t for r, t in defaults.items() if "/order_" in r or r == "measured_root_loads"}
    for role, name in by_name.items():
        if role in requested:
            want = requested[role].lstrip("/")
            out[role] = present[want][0] if want in present else requested[role]
            continue
        cands = [t for t in present if t == name or t.endswith("/" + name)]
        if len(cands) == 1:
            out[role] = present[cands[0]][0]
        elif len(cands) > 1:
            raise ReplayError(
                f"the bag has {len(cands)} topics for {role} ({', '.join(sorted(cands))}); "
                f"choose with --topics {role}=TOPIC"
            )
    for role in ("rotor_speed", "harmonic_load", "quadrature"):
        if role in requested:
            want = requested[role].lstrip("/")
            out[role] = present[want][0] if want in present else requested[role]
            continue
        name = defaults[role]
        if name in present:
            out[role] = present[name][0]
            continue
        kind = role_type(role)
        cands = [
            t
            for t, (full, mt) in present.items()
            if mt == kind
            and t not in {v.lstrip("/") for v in out.values()}
            and "/order_" not in t
        ]
        if role == "quadrature":
            cands = [t for t in cands if t.endswith("harmonic_load/quadrature")]
        elif role == "harmonic_load":
            cands = [t for t in cands if not t.endswith("/quadrature")]
        if len(cands) == 1:
            out[role] = present[cands[0]][0]
        elif len(cands) > 1:
            listing = ", ".join(f"{present[t][0]} ({present[t][1]})" for t in sorted(present))
            raise ReplayError(
                f"the bag has {len(cands)} {kind} topics for {role} ({', '.join(sorted(cands))}); "
                f"topics present: {listing}; choose with --topics {role}=TOPIC"
            )
    if "rotor_speed" not in out:
        listing = (
            ", ".join(f"{full} ({mt or '?'})" for full, mt in sorted(present.values())) or "none"
        )
        raise ReplayError(
            f"no rotor-speed topic ({JOINT_STATE}) in the bag; topics present: {listing}; "
            "choose with --topics rotor_speed=TOPIC"
        )
    return out


# -- summary ------------------------------------------------------------------------------
@dataclass
class ReplaySummary:
    input: str
    output: str
    topics: dict
    messages_read: dict
    computed: int
    rejected: int
    rejections: dict
    peak_root_loads: dict
    seconds: float
    throughput_msgs_per_s: float
    duplicates: int = 0
    warnings: list = field(default_factory=list)
    error: str | None = None
    files: dict = field(default_factory=dict)
    #: {order: {load: {"abs", "time_s"}}} of the further blade orders (harmonic_orders)
    peak_root_loads_by_order: dict = field(default_factory=dict)
    #: {fixed-frame order: {F_x ... M_z: {"abs", "time_s"}}} of the hub loads
    peak_hub_loads: dict = field(default_factory=dict)
    #: virtual sensing on measured_root_loads: identifications, inconsistent, min_p_value
    sensing: dict = field(default_factory=dict)

    def as_dict(self):
        return dict(self.__dict__)


def _progress(enabled):
    if not enabled:
        return lambda *a, **k: None
    t0 = time.monotonic()

    def show(done, what, final=False):
        el = time.monotonic() - t0
        if el < 1.0 and not final:
            return
        sys.stderr.write(f"\r{what:<10} {done:>10} messages {el:6.1f}s")
        if final:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


class _Envelope:
    """A bounded, max-preserving record of the rows for the plots: when it holds more than
    ``cap`` rows, neighbouring pairs are merged, keeping each column's larger magnitude."""

    def __init__(self, cap=20000):
        self.cap = cap
        self.cols = None

    def add(self, t, W, w, mags):
        block = np.column_stack([t, W, w, mags])
        self.cols = block if self.cols is None else np.concatenate([self.cols, block])
        while self.cols.shape[0] > 2 * self.cap:
            c = self.cols
            n = c.shape[0] // 2 * 2
            a, b = c[0:n:2], c[1:n:2]
            merged = np.concatenate([a[:, :3], np.maximum(a[:, 3:], b[:, 3:])], axis=1)
            self.cols = np.concatenate([merged, c[n:]])

    def arrays(self):
        c = self.cols if self.cols is not None else np.zeros((0, 8))
        return c[:, 0], c[:, 1], c[:, 2], c[:, 3:]


class _Outputs:
    """The output bag, CSV, peaks and plot record of a replay, written batch by batch:
    the principal order's outputs, each further order's root loads and deflections (bag;
    root loads also in the CSV) and the hub loads of the reached fixed-frame orders."""

    def __init__(
        self, out_dir, estimator, frame_id, angle_names, node, hardware_id, hub_frame_id="hub"
    ):
        self.out_dir = out_dir
        self.frame_id = frame_id
        self.hub_frame_id = hub_frame_id
        self.node = node
        self.hardware_id = hardware_id
        self.extra = list(estimator.orders[1:])
        self.hub_tags = hub_topic_orders(estimator.hub_orders())
        self.bag_dir = os.path.join(out_dir, "bag")
        self.bag = BagWriter(self.bag_dir, name="replay", flush_period=None, chunk_size=1 << 20)
        self.topics = contract.output_topics(
            self.extra, estimator.hub_orders(), pendulums=bool(angle_names)
        )
        for topic, mt in self.topics.items():
            self.bag.add_topic("/" + topic.lstrip("/"), mt, offered(topic))
        self.angle_names = angle_names
        self.csv_path = os.path.join(out_dir, "replay.csv")
        self.csv = open(self.csv_path, "x", encoding="utf-8", newline="")
        cols = ["stamp_ns", "time_s", "rotor_speed_rad_s", "excitation_rad_s"]
        for nm in ROOT_LOADS:
            cols += [f"{nm}_abs_{UNITS[nm]}", f"{nm}_phase_deg"]
        for a, nm in angle_names:
            cols += [f"{a}_{nm}_abs_deg", f"{a}_{nm}_phase_deg"]
        for k in self.extra:
            for nm in ROOT_LOADS:
                cols += [f"order{k}_{nm}_abs_{UNITS[nm]}", f"order{k}_{nm}_phase_deg"]
        for n in self.hub_tags:
            for c in HUB_COMPONENTS:
                unit = "N" if c[0] == "F" else "N_m"
                cols += [f"hub{n}_{c}_abs_{unit}", f"hub{n}_{c}_phase_deg"]
        cols += ["constrained", "level"]
        self.csv.write(",".join(cols) + "\n")
        self.peaks = {nm: {"abs": 0.0, "time_s": None} for nm in ROOT_LOADS}
        self.order_peaks = {
            str(k): {nm: {"abs": 0.0, "time_s": None} for nm in ROOT_LOADS} for k in self.extra
        }
        self.hub_peaks = {
            str(n): {c: {"abs": 0.0, "time_s": None} for c in HUB_COMPONENTS}
            for n in self.hub_tags
        }
        self.envelope = _Envelope()
        self.computed = 0
        self.t0 = None
        self.last_diag = None
        self.sensing_csv = None
        self.identifications = self.inconsistent = 0
        self.min_p = 1.0

    SENSING_COLUMNS = (
        ["stamp_ns", "time_s", "rotor_speed_rad_s"]
        + [f"{u}_{p}_{unit}" for u, unit in (("q", "N_m"), ("l_y", "N"), ("l_z", "N"))
           for p in ("re", "im", "std_re", "std_im")]
        + ["chi2", "dof", "p_value", "consistent"]
    )

    def sensing(self, log_ns, res):
        """One identification of virtual sensing: the bag's estimated_load and a row of
        sensing.csv."""
        ident = res.identification
        if not self.bag.has_topic("/estimated_load/real"):
            for part in ("real", "imag"):
                self.bag.add_topic(f"/estimated_load/{part}", WRENCH_STAMPED,
                                   offered(f"estimated_load/{part}"))
            self.sensing_csv = open(os.path.join(self.out_dir, "sensing.csv"), "x",
                                    encoding="utf-8", newline="")
            self.sensing_csv.write(",".join(self.SENSING_COLUMNS) + "\n")
        for part, tag in ((np.real, "real"), (np.imag, "imag")):
            force, torque = outputs.load_parts(ident.estimate, part)
            self.bag.write(
                f"/estimated_load/{tag}",
                cdr.encode_wrench_stamped(res.stamp_ns, self.frame_id, force[0], torque[0]),
                log_ns,
            )
        t0 = self.t0 if self.t0 is not None else log_ns
        cells = [str(res.stamp_ns), f"{(log_ns - t0) * 1e-9:.9f}", f"{res.rotor_speed:.12g}"]
        for u in ("q", "l_y", "l_z"):
            v = ident.estimate.get(u)
            sd = ident.std.get(u)
            cells += ([f"{v.real:.12g}", f"{v.imag:.12g}", f"{sd[0]:.6g}", f"{sd[1]:.6g}"]
                      if v is not None else ["", "", "", ""])
        cells += [f"{ident.chi2:.6g}", str(ident.dof), f"{ident.p_value:.6g}",
                  str(int(ident.consistent))]
        self.sensing_csv.write(",".join(cells) + "\n")
        self.identifications += 1
        self.inconsistent += int(not ident.consistent)
        self.min_p = min(self.min_p, ident.p_value)

    def modes(self, log_ns, stamp_ns, modal):
        names, pos, vel, eff = outputs.mode_fields(modal)
        self.bag.write(
            "/natural_frequencies",
            cdr.encode_joint_state(stamp_ns, self.frame_id, names, pos, vel, eff),
            log_ns,
        )

    @staticmethod
    def _peak(peaks, mag, ts):
        j = int(np.argmax(mag))
        if mag[j] > peaks["abs"] or peaks["time_s"] is None:
            peaks.update({"abs": float(mag[j]), "time_s": float(ts[j])})

    def rows(self, T, NS, W, w, root, angles, constrained, levels, statuses, extra=None, hub=None):
        """One batch of outputs (arrays over the batch's computed rows); ``extra``: {order:
        (root loads, angles)} of the further orders, ``hub``: [HubHarmonic] of (3, n)."""
        n = T.size
        if n == 0:
            return
        extra, hub = extra or {}, hub or []
        if self.t0 is None:
            self.t0 = int(T[0])
        payload = {}  # in the order written: root loads, deflections, hub loads
        names = [f"{a}/{nm}" for a, nm in self.angle_names]
        parts = ((np.real, "real"), (np.imag, "imag"))
        groups = [(None, root, angles)] + [(k, r, ang) for k, (r, ang) in extra.items()]
        for k, r, _ in groups:
            for part, tag in parts:
                force, torque = outputs.root_load_parts(r, part)
                payload["/" + order_topic("root_loads", tag, k)] = (
                    cdr.batch_wrench_stamped(NS, self.frame_id, force, torque)
                )
        for k, _, ang in groups if self.angle_names else ():
            for part, tag in parts:
                payload["/" + order_topic("pendulum_deflection", tag, k)] = (
                    cdr.batch_joint_state(NS, self.frame_id, names, part(ang))
                )
        for h in hub:
            for part, tag in parts:
                force, torque = outputs.hub_parts(h, part)
                payload["/" + order_topic("hub_loads", tag, self.hub_tags[h.order])] = (
                    cdr.batch_wrench_stamped(NS, self.hub_frame_id, force, torque)
                )
        order = list(payload)
        cuts = [0] + [j for j, _ in statuses] + [n]
        diag = dict(statuses)
        for a, b in zip(cuts[:-1], cuts[1:]):  # the diagnostics in their place among the rows
            if a in diag:
                self.bag.write(
                    "/diagnostics", cdr.encode_diagnostic_array(int(NS[a]), diag[a]), int(T[a])
                )
            if b > a:
                self.bag.write_rows(order, [payload[k][a:b] for k in order], T[a:b])
        # CSV
        ts = (T - self.t0) * 1e-9
        cols = [NS.astype(np.int64), ts, W, w]
        mags = []
        for nm in ROOT_LOADS:
            mag = np.abs(root[nm])
            mags.append(mag)
            cols += [mag, np.degrees(np.angle(root[nm]))]
            self._peak(self.peaks[nm], mag, ts)
        for i in range(len(self.angle_names)):
            cols += [np.degrees(np.abs(angles[:, i])), np.degrees(np.angle(angles[:, i]))]
        for k, (r, _) in extra.items():
            for nm in ROOT_LOADS:
                mag = np.abs(r[nm])
                cols += [mag, np.degrees(np.angle(r[nm]))]
                self._peak(self.order_peaks[str(k)][nm], mag, ts)
        for h in hub:
            for c, v in zip(HUB_COMPONENTS, np.concatenate([h.force, h.moment])):
                mag = np.abs(v)
                mags.append(mag)
                cols += [mag, np.degrees(np.angle(v))]
                self._peak(self.hub_peaks[str(h.order)][c], mag, ts)
        cols += [constrained.astype(int), levels.astype(int)]
        fmt = ",".join(["%d", "%.9f"] + ["%.12g"] * (len(cols) - 4) + ["%d", "%d"]) + "\n"
        self.csv.write("".join(fmt % r for r in zip(*(np.asarray(c).tolist() for c in cols))))
        self.envelope.add(ts, W, w, np.column_stack(mags))
        self.computed += n

    def close(self):
        self.csv.close()
        if self.sensing_csv is not None:
            self.sensing_csv.close()
        self.bag.close()
        if self.bag.error:
            raise ReplayError(self.bag.error)

    def remove(self):
        """Remove what this replay wrote (nothing else)."""
        for p in (
            self.csv_path,
            os.path.join(self.out_dir, "sensing.csv") if self.sensing_csv is not None else "",
            os.path.join(self.bag_dir, "metadata.yaml"),
            self.bag.path,
        ):
            if os.path.lexists(p):
                os.remove(p)
        if os.path.isdir(self.bag_dir) and not os.listdir(self.bag_dir):
            os.rmdir(self.bag_dir)


#: batches of outputs a replay keeps while their natural frequencies are computed in the
#: worker process (about 1 MB each)
QUEUE_BATCHES = 16


def replay(
    inp,
    estimator: Estimator,
    out_dir,
    topics=None,
    joint="main_rotor",
    progress=False,
    plots=True,
    frame_id="blade_root",
    modes_tolerance=None,
    force=False,
    batch=8192,
    node=NODE,
    hardware_id=None,
    parallel="auto",
    hub_frame_id="hub",
):
    """Run a bag through ``estimator``; write OUTDIR/{bag/, replay.csv, *.png, summary.json}.

    Natural frequencies are recomputed by the node's rule (``Estimator.schedule``: Omega
    moved by more than ``modes_tolerance``, default the estimator's
    ``frequency_tolerance``, or held for ``modes_hold``), at the rotor-speed messages, as
    the node does; ``math.inf`` computes them once.  ``parallel``: compute them in a
    second process while this one estimates and writes (``worker.ModalChain``; "auto": on a
    machine with two cores or more, for bags of 20,000 input messages or more).  Returns a
    :class:`ReplaySummary`; raises ReplayError (one line) when nothing can be read or the
    output folder is unsafe.
    """
    hardware_id = hardware_id or estimator.config.blade.name
    t_start = time.perf_counter()
    out_dir = os.fspath(out_dir)
    if os.path.lexists(inp) and _inside(inp, out_dir):
        raise ReplayError(
            f"--out {out_dir} holds the input {os.fspath(inp)}: replay never writes where its "
            "input is; choose another folder"
        )
    try:
        reader = BagReader(inp)
        reader.scan()
    except BagError as exc:
        raise ReplayError(str(exc)) from None
    if reader.readable == 0:
        raise ReplayError("; ".join(reader.warnings) or f"{os.fspath(inp)}: nothing could be read")
    channels = reader.channels()
    if not channels and reader.skipped:
        reader.close()
        raise ReplayError(
            "nothing could be read: " + "; ".join(str(s) for s in reader.skipped[:3])
        )
    extra = list(estimator.orders[1:])
    names = resolve_topics(channels, topics, extra)
    role_of = {t.lstrip("/"): r for r, t in names.items()}
    reader.topics = set(role_of)
    warnings = []
    for t, (mt, enc) in channels.items():
        if t.lstrip("/") in role_of and enc != "cdr":
            warnings.append(
                f"topic {t} has message encoding {enc!r}, not cdr: its messages are rejected"
            )
    prepare_output(inp, out_dir, force)
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise ReplayError(f"{out_dir}: cannot create the output folder ({exc.strerror})") from None
    show = _progress(progress)
    state = InputState(joint)
    rejections = {}
    est_cfg = estimator.config
    angle_names = [
        (a.name, nm) for a in est_cfg.absorbers if a.kind != "mass" for nm in ("theta1", "theta2")
    ]
    out = _Outputs(out_dir, estimator, frame_id, angle_names, node, hardware_id, hub_frame_id)
    orders = list(estimator.orders) or [None]
    sensor = None
    if "measured_root_loads" in names:
        if estimator.orders:
            from .core.sensing import VirtualSensor

            sensor = VirtualSensor(estimator)
        else:
            warnings.append(
                "measured_root_loads not identified: a fixed excitation.frequency has no order"
            )
    schedule = (
        estimator.schedule()
        if modes_tolerance is None
        else ModalSchedule(modes_tolerance, estimator.settings.modes_hold)
    )
    if parallel == "auto":
        parallel = (os.cpu_count() or 1) >= 2 and reader.message_estimate() >= 20000
    chain = ModalChain(estimator, parallel=bool(parallel))
    current = {"modal": None}  # the natural frequencies in force before the batch
    read_count = 0
    pend = {"T": [], "W": [], "L": [], "NS": [], "REQ": []}
    queued = []  # batches whose natural frequencies are being computed

    def reject(key):
        rejections[key] = rejections.get(key, 0) + 1

    def flush():
        """Estimate the pending rows and hand their natural frequencies to the chain; write
        the batch before (its frequencies have been computed meanwhile)."""
        if pend["T"] or pend["REQ"]:
            T = np.array(pend["T"], dtype=np.int64)
            W = np.array(pend["W"], dtype=float)
            L = np.array(pend["L"], dtype=complex).reshape(-1, len(orders), 3)
            NS = np.array(pend["NS"], dtype=np.int64)
            reqs = list(pend["REQ"])
            for v in pend.values():
                v.clear()
            est = (
                estimator.estimate_many_orders(W, {k: L[:, i] for i, k in enumerate(orders)})
                if T.size
                else None
            )
            queued.append((T, W, NS, est, reqs))
        # write what is ready; wait only when the worker is QUEUE_BATCHES behind
        while queued and (len(queued) > QUEUE_BATCHES or all(r[4].done() for r in queued[0][4])):
            finish(*queued.pop(0))

    def finish(T, W, NS, est, reqs):
        results = [r[4].result()[0] for r in reqs]
        for (_, _, t_log, ns, _), mres in zip(reqs, results):
            out.modes(t_log, ns, mres)
        seg_modal = [current["modal"]] + results
        seg_start = np.array([0] + [r[0] for r in reqs])
        if results:
            current["modal"] = results[-1]
        if est is None:
            return
        by_order, hub = est
        est = by_order[orders[0]]
        valid = est["valid"]
        if np.any(~valid):
            rejections["rotor_speed(at rest)"] = rejections.get("rotor_speed(at rest)", 0) + int(
                np.sum(~valid)
            )
        ok = np.where(valid)[0]
        seg = np.searchsorted(seg_start, ok, side="right") - 1
        root = {nm: est["root_loads"][nm][ok] for nm in ROOT_LOADS}
        w = est["frequency"][ok]
        constrained = est["constrained"][ok]
        ang = (
            np.stack([est["pendulum_angles"][a][nm][ok] for a, nm in angle_names], axis=1)
            if angle_names
            else np.zeros((ok.size, 0), complex)
        )
        levels = _levels(estimator, seg_modal, seg, W[ok], w, constrained)
        statuses = []
        for j, t in enumerate(T[ok].tolist()):  # one diagnostics message a second, as the node
            if out.last_diag is None or t - out.last_diag >= 1_000_000_000:
                mres = seg_modal[seg[j]]
                level, message, values = estimator.status(
                    float(W[ok[j]]), float(w[j]), bool(constrained[j]), mres
                )
                statuses.append(
                    (
                        j,
                        [
                            outputs.status(
                                f"{node}: inputs",
                                OK,
                                "replay",
                                {"computed": out.computed + j + 1},
                                hardware_id,
                            ),
                            outputs.status(
                                f"{node}: estimate", level, message, values, hardware_id
                            ),
                        ],
                    )
                )
                out.last_diag = t
        more = {}
        for k in extra:
            e = by_order[k]
            more[k] = (
                {nm: e["root_loads"][nm][ok] for nm in ROOT_LOADS},
                (
                    np.stack([e["pendulum_angles"][a][nm][ok] for a, nm in angle_names], axis=1)
                    if angle_names
                    else np.zeros((ok.size, 0), complex)
                ),
            )
            lv = _levels(
                estimator, seg_modal, seg, W[ok], e["frequency"][ok], e["constrained"][ok]
            )
            levels = np.maximum(levels, lv)
        hub = [type(h)(h.order, h.frequency[ok], h.force[:, ok], h.moment[:, ok]) for h in hub]
        out.rows(T[ok], NS[ok], W[ok], w, root, ang, constrained, levels, statuses, more, hub)

    try:
        for m in reader.messages():
            read_count += 1
            role = role_of.get(m.topic.lstrip("/"))
            t = m.log_time
            try:
                if m.encoding != "cdr":
                    raise InputError(m.topic, m.encoding, "message encoding must be cdr")
                if m.msgtype and m.msgtype != role_type(role):
                    raise InputError(m.topic, m.msgtype, f"must be {role_type(role)}")
                if role == "measured_root_loads":
                    if sensor is None:
                        continue
                    ws = cdr.decode_wrench_stamped(m.data)
                    ns = ws["stamp"] or t
                    if sensor.on_measurement(ns, measured_root_loads(ws["force"], ws["torque"])):
                        try:
                            out.sensing(t, sensor.identify(ns))
                        except RotorPendulumError as exc:
                            reject(f"identification: {str(exc).split(':', 1)[0]}")
                    continue
                if role == "rotor_speed":
                    js = cdr.decode_joint_state(m.data)
                    ns = js["stamp"] or t
                    Wm = state.on_rotor_speed(js["name"], js["velocity"], ns, estimator, now_ns=t)
                    if sensor is not None:
                        names_js = list(js["name"])
                        pos = js["position"]
                        i = names_js.index(joint)
                        sensor.on_rotor_speed(
                            Wm, float(pos[i]) if len(pos) == len(names_js) else None, ns
                        )
                    if schedule.due(Wm, ns):  # the node's rule, at the speed message
                        schedule.done(Wm, ns)
                        pend["REQ"].append((len(pend["T"]), Wm, t, ns, chain.submit([Wm])))
                else:
                    ws = cdr.decode_wrench_stamped(m.data)
                    k, quad = role_order(role)
                    state.on_load(
                        ws["force"], ws["torque"], ws["stamp"] or t, quad, now_ns=t, order=k
                    )
            except (InputError, cdr.CdrError, RotorPendulumError) as exc:
                reject(str(exc).split(":", 1)[0])
                continue
            cur = state.current_orders(estimator)
            if cur is not None:
                pend["T"].append(t)
                pend["W"].append(cur[0])
                pend["L"].append([cur[1].get(k, (0j, 0j, 0j)) for k in orders])
                pend["NS"].append(cur[2])
                if len(pend["T"]) >= batch:
                    flush()
            if read_count % 5000 == 0:
                show(read_count, "replay")
        flush()
        while queued:
            finish(*queued.pop(0))
        show(read_count, "replay", final=True)
    except BaseException:
        out.csv.close()
        out.bag.close()
        raise
    finally:
        chain.close()
        reader.close()
    out.close()
    if read_count == 0 and reader.skipped:
        out.remove()
        raise ReplayError(
            "nothing could be read: " + "; ".join(str(s) for s in reader.skipped[:3])
        )
    warnings = reader.warnings + warnings
    if state.clock_resets:
        warnings.append(
            f"the log time went back {state.clock_resets} time(s): the stamp ordering was "
            "restarted"
        )
    files = {"bag": out.bag_dir, "csv": out.csv_path}
    if plots and out.computed:
        from .plots import campbell_operating_plot, replay_plot

        t, W, w, mags = out.envelope.arrays()
        files["root_loads_png"] = replay_plot(t, W, mags, os.path.join(out_dir, "root_loads.png"))
        files["campbell_png"] = campbell_operating_plot(
            estimator, W, w, os.path.join(out_dir, "campbell.png")
        )
        if out.hub_tags:
            from .plots import hub_replay_plot

            files["hub_loads_png"] = hub_replay_plot(
                t,
                W,
                mags[:, len(ROOT_LOADS):],
                list(out.hub_tags),
                estimator.config.blades,
                os.path.join(out_dir, "hub_loads.png"),
            )
    elapsed = time.perf_counter() - t_start
    summary = ReplaySummary(
        input=os.fspath(inp),
        output=out_dir,
        topics=names,
        messages_read=dict(reader.counts),
        computed=out.computed,
        rejected=sum(rejections.values()),
        rejections=rejections,
        peak_root_loads=out.peaks,
        seconds=elapsed,
        throughput_msgs_per_s=(read_count / elapsed if elapsed > 0 else 0.0),
        duplicates=reader.duplicates,
        warnings=warnings,
        files=files,
        peak_root_loads_by_order=out.order_peaks,
        peak_hub_loads=out.hub_peaks,
        sensing=(
            {
                "identifications": out.identifications,
                "inconsistent": out.inconsistent,
                "min_p_value": out.min_p,
                "csv": os.path.join(out_dir, "sensing.csv"),
            }
            if out.identifications
            else {}
        ),
        error=(
            f"{len(reader.skipped)} damaged byte range(s) skipped, first: {reader.skipped[0]}"
            if reader.skipped
            else None
        ),
    )
    with open(os.path.join(out_dir, "summary.json"), "x", encoding="utf-8") as fh:
        json.dump(summary.as_dict(), fh, indent=2)
    return summary


def _levels(estimator, modal_results, seg, W, w, constrained):
    """Diagnostic level of every output row (vectorised ``Estimator.status``)."""
    level = np.zeros(w.size, dtype=int)
    for i, mres in enumerate(modal_results):
        sel = np.where(seg == i)[0]
        if sel.size and mres is not None and mres.modes:
            level[sel[estimator.nearest_modes(mres, w[sel])[1]]] = WARN
    for j in np.where(constrained & (level == OK))[0]:  # at a pendulum frequency (rare)
        mres = modal_results[seg[j]] if seg[j] >= 0 else None
        level[j] = estimator.status(float(W[j]), float(w[j]), True, mres)[0]
    return level


def print_summary(s, stream=sys.stdout):
    o = stream
    o.write(f"replay of {s.input} -> {s.output}\n")
    o.write(f"  topics: {', '.join(f'{k} = {v}' for k, v in s.topics.items())}\n")
    o.write(
        f"  messages read: {', '.join(f'{k} {v}' for k, v in s.messages_read.items()) or 'none'}\n"
    )
    o.write(
        f"  computed: {s.computed}; rejected: {s.rejected}"
        + (f" ({', '.join(f'{k}: {v}' for k, v in s.rejections.items())})" if s.rejections else "")
        + "\n"
    )
    for k, v in s.peak_root_loads.items():
        if v["time_s"] is not None:
            unit = "N m" if k.startswith("m") else "N"
            o.write(f"  peak |{k}| = {v['abs']:.1f} {unit} at t = {v['time_s']:.3f} s\n")
    for k, peaks in s.peak_root_loads_by_order.items():
        cells = [f"|{nm}| {v['abs']:.1f}" for nm, v in peaks.items() if v["time_s"] is not None]
        if cells:
            o.write(f"  order {k} peaks: {', '.join(cells)} (N m, N)\n")
    for n, peaks in s.peak_hub_loads.items():
        cells = [f"|{c}| {v['abs']:.1f}" for c, v in peaks.items() if v["time_s"] is not None]
        if cells:
            o.write(f"  hub {n}/rev peaks: {', '.join(cells)} (N, N m)\n")
    o.write(f"  {s.seconds:.2f} s ({s.throughput_msgs_per_s:.0f} input messages/s)\n")
    for w in s.warnings:
        o.write(f"  WARNING: {w}\n")
    if s.error:
        o.write(f"  INCOMPLETE INPUT: {s.error}\n")
    for k, v in s.files.items():
        o.write(f"  {k}: {v}\n")
