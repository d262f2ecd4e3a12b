"""Replay a bag through the estimator's session, in phases: open, stream, finish.

* open: the bag is scanned (``io.bag.BagReader``: every file, past damaged records,
  duplicates once), its topics given their roles (``replay.topics``) and the output folder
  checked (``replay.folder``);
* stream: messages in log-time order go through the node's session
  (``session.Session``, with the record's log time as the clock: the same input rules,
  rejections, modal schedule and virtual sensing as the live node), one output per
  accepted input (the live node coalesces bursts; given the same messages one at a time
  it publishes the same numbers).  Rows are estimated in batches
  (``Estimator.estimate_many_orders``) and each batch's outputs go to the output bag and
  the CSV at once (``replay.writers``); the natural frequencies due at the rotor-speed
  messages are computed in order (``worker.ModalChain``, optionally in a second process
  while this one estimates and writes).  What is kept for the end is bounded (running
  peaks, a max-preserving decimation for the plots), so memory does not grow with the
  bag's length;
* finish: the plots and ``summary.json``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import os
import sys
import time

import numpy as np
from typing import TYPE_CHECKING

from .. import outputs
from ..contract import NODE_FQN, role_order
from ..core.errors import Cancelled, InputError, RotorPendulumError
from ..core.estimator import OK, WARN, BatchOrdersEstimate, Estimator, ModalSchedule
from ..core.response import ROOT_LOADS
from ..io import cdr
from ..io.bag import BagError, BagReader
from ..io.msgdefs import CLOCK
from ..io.safe import MANIFEST, create, make_folder
from ..session.session import Session, Status
from ..worker import ModalChain, background_pool, run_forked
from .errors import ReplayError
from .folder import prepare_output, refuse_input_inside, written_files
from .summary import ReplaySummary
from .topics import resolve_topics, role_type
from .writers import ReplayOutputs

if TYPE_CHECKING:  # annotations only
    from ..core.fan import FanResult

#: the node name replay's diagnostics carry (the node's default)
NODE = NODE_FQN
#: batches of outputs a replay keeps while their natural frequencies are computed in the
#: worker process (about 1 MB each)
QUEUE_BATCHES = 16
#: diagnostics in the output bag, as the node's default diagnostics_period [ns]
DIAGNOSTICS_PERIOD_NS = 1_000_000_000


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


@dataclass
class _Pending:
    """Rows read but not estimated yet, and the natural frequencies they asked for."""

    log_ns: list = field(default_factory=list)
    speeds: list = field(default_factory=list)
    loads: list = field(default_factory=list)
    stamps: list = field(default_factory=list)
    #: (row index, Omega, log time, stamp, future of the modal result)
    modal: list = field(default_factory=list)
    #: (row index, the inputs status at that row's time) once a diagnostics period
    diagnostics: list = field(default_factory=list)

    def __len__(self):
        return len(self.log_ns)

    def empty(self):
        return not (self.log_ns or self.modal)


@dataclass
class _Batch:
    """Estimated rows waiting for their natural frequencies (computed meanwhile)."""

    log_ns: np.ndarray
    speeds: np.ndarray
    stamps: np.ndarray
    estimate: BatchOrdersEstimate | None
    modal: list
    diagnostics: list


class _Stream:
    """The stream phase of one replay: the session, the pending rows and the batches."""

    def __init__(self, estimator, session, out, chain, angle_names, node, hardware_id, batch):
        self.estimator = estimator
        self.session = session
        self.out = out
        self.chain = chain
        self.angle_names = angle_names
        self.node = node
        self.hardware_id = hardware_id
        self.batch = batch
        self.orders = list(estimator.orders) or [None]
        self.pending = _Pending()
        self.queued: list = []
        self.modal = None  # the natural frequencies in force before the queued batches
        self.last_diagnostics = None
        self.clock_ns = None  # the bag's /clock (sim time), once it has one

    # -- messages --------------------------------------------------------------------------
    def message(self, m, role):
        """One message of the bag (its role's rules); rejections go to the session.

        The rules' clock is the bag's ``/clock`` where it has one (sim time, as the node
        with ``use_sim_time`` reads it: a simulation that restarts, its clock going back,
        starts the stamps' ordering afresh), else the record's log time."""
        s, log_t = self.session, m.log_time
        if role is None and m.topic == "/clock":
            try:
                self.clock_ns = cdr.decode_clock(m.data)
            except cdr.CdrError as exc:
                s.reject(str(exc))
            return
        t = self.clock_ns if self.clock_ns is not None else log_t
        try:
            if m.encoding != "cdr":
                raise InputError(m.topic, m.encoding, "message encoding must be cdr")
            if m.msgtype and m.msgtype != role_type(role):
                raise InputError(m.topic, m.msgtype, f"must be {role_type(role)}")
            if role == "measured_root_loads":
                self._measurement(m, t, log_t)
                return
            if role == "rotor_speed":
                js = cdr.decode_joint_state(m.data)
                s.rotor_speed(js["name"], js["velocity"], js["position"], js["stamp"] or t, t)
                due = s.take_modal_due()
                if due is not None:  # the node's rule, at the speed message
                    W, ns = due
                    p = self.pending
                    p.modal.append((len(p), W, log_t, ns, self.chain.submit([W])))
            else:
                ws = cdr.decode_wrench_stamped(m.data)
                k, quad = role_order(role)
                s.load(ws["force"], ws["torque"], ws["stamp"] or t, t, quad, k)
        except (InputError, cdr.CdrError, RotorPendulumError) as exc:
            s.reject(str(exc))
            return
        cur = s.current()
        if cur is not None:
            p = self.pending
            if (
                self.last_diagnostics is None
                or log_t - self.last_diagnostics >= DIAGNOSTICS_PERIOD_NS
            ):
                p.diagnostics.append((len(p), s.input_status(t * 1e-9)))
                self.last_diagnostics = log_t
            p.log_ns.append(log_t)
            p.speeds.append(cur[0])
            p.loads.append([cur[1].get(k, (0j, 0j, 0j)) for k in self.orders])
            p.stamps.append(cur[2])
            if len(p) >= self.batch:
                self.flush()

    def _measurement(self, m, t, log_t):
        s = self.session
        if s.sensor is None:
            return
        ws = cdr.decode_wrench_stamped(m.data)
        ns = ws["stamp"] or t
        if s.measurement(ws["force"], ws["torque"], ns):
            try:
                res = s.sensor.identify(ns)
            except RotorPendulumError as exc:
                s.reject(f"identification: {str(exc).split(':', 1)[0]}")
                return
            s.identified(res)
            self.out.sensing(log_t, res)

    # -- batches ---------------------------------------------------------------------------
    def flush(self):
        """Estimate the pending rows and hand their natural frequencies to the chain; write
        the batches whose frequencies are ready (wait when QUEUE_BATCHES are queued)."""
        p = self.pending
        if not p.empty():
            W = np.array(p.speeds, dtype=float)
            L = np.array(p.loads, dtype=complex).reshape(-1, len(self.orders), 3)
            est = (
                self.estimator.estimate_many_orders(
                    W, {k: L[:, i] for i, k in enumerate(self.orders)}
                )
                if len(p)
                else None
            )
            self.queued.append(_Batch(
                np.array(p.log_ns, dtype=np.int64), W, np.array(p.stamps, dtype=np.int64),
                est, p.modal, p.diagnostics,
            ))
            self.pending = _Pending()
        while self.queued and (
            len(self.queued) > QUEUE_BATCHES or all(r[4].done() for r in self.queued[0].modal)
        ):
            self._write(self.queued.pop(0))

    def drain(self):
        """Estimate and write everything left."""
        self.flush()
        while self.queued:
            self._write(self.queued.pop(0))

    def _write(self, b: _Batch):
        results = [r[4].result()[0] for r in b.modal]
        for (_, _, t_log, ns, _), mres in zip(b.modal, results):
            self.out.modes(t_log, ns, mres)
        seg_modal = [self.modal] + results
        seg_start = np.array([0] + [r[0] for r in b.modal])
        if results:
            self.modal = results[-1]
        if b.estimate is None:
            return
        by_order, hub = b.estimate.by_order, b.estimate.hub
        est = by_order[self.orders[0]]
        valid = est.valid
        if np.any(~valid):
            self.session.reject("rotor_speed(at rest)", int(np.sum(~valid)))
        ok = np.where(valid)[0]
        seg = np.searchsorted(seg_start, ok, side="right") - 1
        root = {nm: est.root_loads[nm][ok] for nm in ROOT_LOADS}
        w = est.frequency[ok]
        constrained = est.constrained[ok]
        W = b.speeds
        levels = _levels(self.estimator, seg_modal, seg, W[ok], w, constrained)
        statuses = self._statuses(b, ok, seg, seg_modal, w, constrained)
        more = {}
        for k in self.orders[1:]:
            e = by_order[k]
            more[k] = ({nm: e.root_loads[nm][ok] for nm in ROOT_LOADS}, self._angles(e, ok))
            lv = _levels(self.estimator, seg_modal, seg, W[ok], e.frequency[ok], e.constrained[ok])
            levels = np.maximum(levels, lv)
        hub = [type(h)(h.order, h.frequency[ok], h.force[:, ok], h.moment[:, ok]) for h in hub]
        self.out.rows(
            b.log_ns[ok], b.stamps[ok], W[ok], w, root, self._angles(est, ok), constrained,
            levels, statuses, more, hub,
        )

    def _angles(self, e, ok):
        if not self.angle_names:
            return np.zeros((ok.size, 0), complex)
        return np.stack([e.pendulum_angles[a][nm][ok] for a, nm in self.angle_names], axis=1)

    def _statuses(self, b, ok, seg, seg_modal, w, constrained):
        """[(row among the written, [status dicts])]: the diagnostics of the batch, at the
        rows where a diagnostics period began (the session's status records)."""
        out = []
        row_of = {int(i): j for j, i in enumerate(ok.tolist())}
        s, name, hw = self.session, self.node, self.hardware_id
        for i, inputs in b.diagnostics:
            j = row_of.get(i)
            if j is None:  # a row at rest: no estimate there
                continue
            estimate = Status(*self.estimator.status(
                float(b.speeds[i]), float(w[j]), bool(constrained[j]), seg_modal[seg[j]]
            ))
            records = {"inputs": inputs, "estimate": estimate,
                       "node": s.node_status(OK, "replay")}
            if s.sensor is not None:
                records["sensing"] = s.sensing_status()
            out.append((j, [
                outputs.status(f"{name}: {k}", r.level, r.message, r.values, hw)
                for k, r in records.items()
            ]))
        return out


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


def _open(inp, topics, orders):
    """(reader, {role: topic}, warnings) of the input bag; ReplayError if unreadable."""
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
    names = resolve_topics(channels, topics, orders)
    role_of = {t.lstrip("/"): r for r, t in names.items()}
    reader.topics = set(role_of)
    if channels.get("/clock", ("",))[0] == CLOCK:  # sim time: the clock of the rules
        reader.topics.add("clock")
    warnings = [
        f"topic {t} has message encoding {enc!r}, not cdr: its messages are rejected"
        for t, (mt, enc) in channels.items()
        if t.lstrip("/") in role_of and enc != "cdr"
    ]
    return reader, names, warnings


def replay(
    inp: str | os.PathLike,
    estimator: Estimator,
    out_dir: str | os.PathLike,
    topics: dict | None = None,
    joint: str = "main_rotor",
    progress: bool = False,
    plots: bool = True,
    frame_id: str = "blade_root",
    modes_tolerance: float | None = None,
    force: bool = False,
    batch: int = 8192,
    node: str = NODE,
    hardware_id: str | None = None,
    parallel: bool | str = "auto",
    hub_frame_id: str = "hub",
    fan: FanResult | None = None,
    time_limit: float | None = None,
) -> ReplaySummary:
    """
    Run a bag through ``estimator``; write OUTDIR/{bag/, replay.csv, *.png, summary.json}.

    ``topics``: {role: topic} chosen by the user (``--topics``); ``joint``: the JointState
    joint carrying Omega; natural frequencies are recomputed by the node's rule
    (``Estimator.schedule``: Omega moved by more than ``modes_tolerance``, default the
    estimator's ``frequency_tolerance``, or held for ``modes_hold``) at the rotor-speed
    messages, as the node does; ``math.inf`` computes them once.  ``parallel``: compute
    them in a second process while this one estimates and writes, and draw the figures
    in another, which imports matplotlib meanwhile ("auto": the figures so on a machine
    with two cores or more, the natural frequencies too for bags of 20,000 input
    messages or more; False: all in this process).  ``frame_id``,
    ``hub_frame_id``, ``node`` and ``hardware_id`` are those of the node's messages.
    ``fan``: a fan diagram of this rotor already made (a campaign's) for campbell.png,
    used when it covers the bag's operating points.  ``time_limit``: seconds after
    which the replay stops with a ReplayError (its outputs marked partial), checked
    between messages and at every march of a natural-frequency computation (then made in
    this process).  Returns a :class:`ReplaySummary`;
    raises ReplayError (one line) when nothing can be read or the output folder is unsafe.
    """
    hardware_id = hardware_id or estimator.config.blade.name
    t_start = time.perf_counter()
    out_dir = os.fspath(out_dir)
    if os.path.lexists(inp):
        refuse_input_inside(inp, out_dir)
    reader, names, warnings = _open(inp, topics, list(estimator.orders[1:]))
    role_of = {t.lstrip("/"): r for r, t in names.items()}
    try:
        make_folder(out_dir)
    except OSError as exc:
        raise ReplayError(f"{out_dir}: cannot create the output folder ({exc.strerror})") from None
    manifest = prepare_output(inp, out_dir, force)
    manifest.pending(written_files())  # partial until the run has finished
    show = _progress(progress)
    angle_names = [
        (a.name, nm)
        for a in estimator.config.absorbers
        if a.kind != "mass"
        for nm in ("theta1", "theta2")
    ]
    out = ReplayOutputs(out_dir, estimator, frame_id, angle_names, node, hardware_id, hub_frame_id)
    schedule = (
        None
        if modes_tolerance is None
        else ModalSchedule(modes_tolerance, estimator.settings.modes_hold)
    )
    session = Session(estimator, joint, schedule=schedule)
    if "measured_root_loads" in names and session.sensor is None:
        warnings.append(
            "measured_root_loads not identified: a fixed excitation.frequency has no order"
        )
    cores = os.cpu_count() or 1
    # the figures' process imports matplotlib while this one replays (on one core it
    # would only take turns with it)
    apart = plots and (cores >= 2 if parallel == "auto" else bool(parallel))
    if parallel == "auto":
        parallel = cores >= 2 and reader.message_estimate() >= 20000
    over = _time_limit(t_start, time_limit)
    if over is not None:
        parallel = False  # the limit reaches into the computations made here
    chain = ModalChain(estimator, parallel=bool(parallel), cancel=over)
    stream = _Stream(estimator, session, out, chain, angle_names, node, hardware_id, batch)
    read_count = 0
    drawer = _drawer() if apart else None
    try:  # the figures' process ends with the replay, however it ends
        try:
            for m in reader.messages():
                read_count += 1
                stream.message(m, role_of.get(m.topic.lstrip("/")))
                if read_count % 5000 == 0:
                    show(read_count, "replay")
                if over is not None and read_count % 64 == 0:
                    over()
            stream.drain()
            show(read_count, "replay", final=True)
            out.close()
        except BaseException as exc:
            out.abort()
            if isinstance(exc, OSError):  # a full disk, a file-size limit
                raise _partial(out_dir, exc) from None
            if isinstance(exc, Cancelled):
                raise ReplayError(
                    f"{os.fspath(inp)}: {exc} after {read_count} messages: what was written "
                    f"is partial, marked so in {MANIFEST}"
                ) from None
            raise
        finally:
            chain.close()
            reader.close()
        if read_count == 0 and reader.skipped:
            out.remove()
            raise ReplayError(
                "nothing could be read: " + "; ".join(str(s) for s in reader.skipped[:3])
            )
        try:
            summary = _finish(inp, out_dir, estimator, reader, session, out, names, warnings,
                              plots, read_count, t_start, fan, drawer)
        except OSError as exc:
            raise _partial(out_dir, exc) from None
    finally:
        if drawer is not None:
            drawer.shutdown(wait=True, cancel_futures=True)
    manifest.record(written_files())
    return summary


def _drawer():
    """The process replay's figures are drawn in (``worker.background_pool``, matplotlib
    imported first), or None where there can be none."""
    from ..plots import warm

    return background_pool(warm)


def _time_limit(t_start, limit):
    """A check raising Cancelled once ``limit`` seconds have passed since ``t_start``
    (perf_counter), or None without a limit."""
    if limit is None:
        return None
    if not (limit > 0.0 and math.isfinite(limit)):
        raise ReplayError(f"time limit {limit!r}: must be a positive number of seconds")
    deadline = t_start + float(limit)

    def over():
        if time.perf_counter() > deadline:
            raise Cancelled(f"stopped at its time limit of {limit:g} s")

    return over


def _partial(out_dir, exc):
    """The one-line error of a replay that could not write its outputs."""
    return ReplayError(
        f"{out_dir}: writing the outputs failed ({exc.strerror or exc}): what was written is "
        f"partial, marked so in {MANIFEST}; make room and run again with --force"
    )


def _finish(inp, out_dir, estimator, reader, session, out, names, warnings, plots, read_count,
            t_start, fan=None, drawer=None):
    """The plots (by ``drawer``, if given: see :func:`_plots`) and ``summary.json`` of a
    streamed replay; its summary."""
    warnings = reader.warnings + warnings
    if session.inputs.clock_resets:
        warnings.append(
            f"the clock (the bag's /clock, else the log time) went back "
            f"{session.inputs.clock_resets} time(s): the stamp ordering was restarted"
        )
    files = {"bag": out.bag_dir, "csv": out.csv_path}
    if plots and out.computed:
        files.update(_plots(estimator, out, out_dir, fan, drawer))
    elapsed = time.perf_counter() - t_start
    summary = ReplaySummary(
        input=os.fspath(inp),
        output=out_dir,
        topics=names,
        messages_read=dict(reader.counts),
        computed=out.computed,
        rejected=sum(session.rejections.values()),
        rejections=dict(session.rejections),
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
    with create(os.path.join(out_dir, "summary.json")) as fh:
        json.dump(summary.as_dict(), fh, indent=2)
    return summary


def _plots(estimator, out, out_dir, fan=None, pool=None):
    """The replay's figures: root loads, the operating line on the fan (the replay's own
    natural frequencies where they cover the bag), the hub loads; drawn by ``pool`` (a
    :func:`~rotor_pendulum_ros.worker.background_pool` that imported matplotlib while the
    replay ran) when given, else here."""
    from .. import plots

    t, W, w, mags = out.envelope.arrays()
    jobs = {
        "root_loads_png": ("root_loads.png", plots.replay_plot, (t, W, mags), {}),
        "campbell_png": ("campbell.png", plots.campbell_operating_plot, (
            estimator.config, W, w), {"fan": fan, "modal": out.modal_record.points()}),
    }
    if out.hub_tags:
        jobs["hub_loads_png"] = ("hub_loads.png", plots.hub_replay_plot, (
            t, W, mags[:, len(ROOT_LOADS):], list(out.hub_tags), estimator.config.blades), {})
    jobs = {key: (os.path.join(out_dir, name), *rest) for key, (name, *rest) in jobs.items()}
    if pool is None:
        return {key: _figure(*job) for key, job in jobs.items()}
    pool.submit(_figures, list(jobs.values()), os.cpu_count() or 1).result()
    return {key: job[0] for key, job in jobs.items()}


def _figures(jobs, cores):
    """In the figures' process: the jobs of :func:`_plots`, ``cores`` at a time
    (``worker.run_forked``: the others in children forked from it, as warm as it is)."""
    run_forked([(_figure, job) for job in jobs], cores)


def _figure(path, draw, args, kwargs):
    """``draw(*args, file, **kwargs)`` into a new file at ``path`` (never over a file,
    never through a link); the path."""
    with create(path, text=False) as fh:
        draw(*args, fh, **kwargs)
    return path
