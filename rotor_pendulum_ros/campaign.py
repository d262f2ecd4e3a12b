"""A campaign of bags replayed on Dask distributed: one table and one report over all.

``rotor-pendulum campaign BAG... [--config CONFIG] --out DIR [--workers N | --scheduler
ADDRESS] [--force] [--json]``

Each input (a rosbag2 folder, a bare ``.mcap``, or a folder of bags, which expands to the
bags in it) is one task that runs exactly what ``replay`` runs (``replay.replay``, in the
worker's process: streamed, reading past damage) into ``DIR/<bag>/``; the task also
converts the bag's ``replay.csv`` to ``outputs.parquet`` and measures the time spent near
each natural frequency.  The client holds one small row per bag, never the outputs: at the
end it streams every bag's Parquet, batch by batch, into ``DIR/outputs.parquet`` (one row
per output, the bag's name in column ``bag``) and writes ``DIR/campaign.json`` and the
report (``DIR/campaign.md``, ``peak_root_loads.png``, ``resonance_dwell.png``,
``campbell.png``).

Engine: ``--workers N`` starts a LocalCluster of N single-threaded worker processes
(default: the machine's cores); ``--scheduler ADDRESS`` uses a running scheduler (``dask
scheduler`` and ``dask worker ADDRESS`` on the cluster's machines, each with this package
installed and the bags at the same paths).  Dask reschedules the task of a worker that
dies on another worker (up to its ``allowed-failures``; then the bag's row says so).

Data safety: a task writes into ``DIR/.partial-<run>/<bag>-<token>/`` and moves the
finished outputs into ``DIR/<bag>/`` only when the replay succeeded, so a killed worker
leaves no half-written bag folder (the client removes its run's ``.partial-<run>``).  A
bag whose ``DIR/<bag>/campaign_row.json`` names the same input is done and skipped on a
rerun unless ``--force``; ``--force`` replaces only what a campaign wrote there.  A bad
bag is an error in its row; the other bags go on.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
import uuid

import numpy as np

from .core.errors import RotorPendulumError
from .io.safe import MANIFEST, Manifest, UnsafeOutput, create, make_folder, publish
from .core.response import ROOT_LOADS

#: files a campaign writes in DIR (besides the bag folders and .partial/)
CAMPAIGN_FILES = (
    "campaign.json",
    "outputs.parquet",
    "campaign.md",
    "peak_root_loads.png",
    "resonance_dwell.png",
    "campbell.png",
)
#: files a campaign task writes in DIR/<bag>/ besides replay's own
TASK_FILES = ("outputs.parquet", "campaign_row.json")
#: operating points (Omega, omega) a row keeps for the Campbell diagram
OPERATING_POINTS = 300
INSTALL_HINT = (
    "campaign needs Dask distributed and pyarrow: pip install 'rotor_pendulum_ros[campaign]' "
    "(or pip install -r requirements/campaign.txt)"
)


class CampaignError(RotorPendulumError):
    """The campaign cannot run (no engine, an unsafe output folder, no inputs)."""


# -- inputs --------------------------------------------------------------------------------
def _is_bag_folder(path):
    """A rosbag2 folder (metadata.yaml), or a folder of .mcap files and no sub-folder (a
    recording without metadata)."""
    if os.path.isfile(os.path.join(path, "metadata.yaml")):
        return True
    entries = os.listdir(path)
    return any(f.endswith(".mcap") for f in entries) and not any(
        os.path.isdir(os.path.join(path, f)) for f in entries
    )


def expand_inputs(paths):
    """[(name, path)]: each file and each bag folder as given; a folder given that has no
    metadata.yaml expands to what it holds that is a bag (sub-folders that are bags, .mcap
    files; run ``rotor-pendulum reindex`` first on a split recording without metadata),
    sorted; a path that does not exist stays (its row reports it).  Names are the base
    names (``.mcap`` dropped), made unique with ``-2``, ``-3`` ..., and never one of the
    campaign's own files (``-bag`` added)."""
    items = []
    for p in paths:
        p = os.fspath(p)
        if os.path.isdir(p) and not os.path.isfile(os.path.join(p, "metadata.yaml")):
            found = []
            for child in sorted(os.listdir(p)):
                c = os.path.join(p, child)
                if (os.path.isdir(c) and _is_bag_folder(c)) or (
                    os.path.isfile(c) and child.endswith(".mcap")
                ):
                    found.append(c)
            items.extend(found or [p])
        else:
            items.append(p)
    out, seen = [], {}
    for p in items:
        base = os.path.basename(os.path.normpath(p)) or "bag"
        if base.endswith(".mcap"):
            base = base[: -len(".mcap")]
        base = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in base).lstrip(".")
        base = base or "bag"
        if base in CAMPAIGN_FILES:  # a bag named outputs.parquet.mcap: not the campaign's file
            base += "-bag"
        n = seen.get(base, 0) + 1
        seen[base] = n
        out.append((base if n == 1 else f"{base}-{n}", p))
    return out


# -- the task (runs on a worker) -------------------------------------------------------------
def _csv_to_parquet(csv_path, parquet_path):
    """Stream ``replay.csv`` into Parquet with fixed column types (the stamp and the flags
    integers, everything else float64), batch by batch."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    with open(csv_path, encoding="utf-8") as fh:
        names = fh.readline().strip().split(",")
    types = {
        n: (
            pa.int64()
            if n == "stamp_ns"
            else pa.int8() if n in ("constrained", "level") else pa.float64()
        )
        for n in names
    }
    reader = pcsv.open_csv(
        csv_path,
        read_options=pcsv.ReadOptions(block_size=1 << 22),
        convert_options=pcsv.ConvertOptions(column_types=types),
    )
    rows = 0
    with pq.ParquetWriter(parquet_path, reader.schema) as writer:
        for batch in reader:
            writer.write_batch(batch)
            rows += batch.num_rows
        if rows == 0:
            writer.write_table(reader.schema.empty_table())
    return rows


def _dwell(parquet_path, fan, margin):
    """(time near any mode by the node's rule [s], {mode: s}, operating points): from the
    outputs' time, Omega, omega and level, batch by batch.  A row's time is the interval
    to the next output (0 for the last); it counts for mode k when omega lies within
    ``margin`` of the fan's mode k at that Omega (the nearest mode)."""
    import pyarrow.parquet as pq

    total, by_mode, pts = 0.0, {}, []
    f = pq.ParquetFile(parquet_path)
    n = f.metadata.num_rows
    stride = max(1, n // OPERATING_POINTS)
    cols = ["time_s", "rotor_speed_rad_s", "excitation_rad_s", "level"]
    prev = None  # the previous batch's last row (time, nearest mode, near, level)
    seen = 0
    names = mode_names(fan)
    for batch in f.iter_batches(batch_size=65536, columns=cols):
        t = batch.column(0).to_numpy(zero_copy_only=False)
        W = batch.column(1).to_numpy(zero_copy_only=False)
        w = batch.column(2).to_numpy(zero_copy_only=False)
        lv = batch.column(3).to_numpy(zero_copy_only=False)
        modes = np.full((len(names), t.size), np.nan)
        for k, fk in enumerate(fan.frequencies):
            ok = np.isfinite(fk)
            if ok.sum() >= 2:
                inside = (W >= fan.rotor_speeds[ok].min()) & (W <= fan.rotor_speeds[ok].max())
                modes[k] = np.where(inside, np.interp(W, fan.rotor_speeds[ok], fk[ok]), np.nan)
        gap = np.abs(modes - w[None, :])
        gap = np.where(np.isfinite(gap), gap, np.inf)
        k = np.argmin(gap, axis=0) if len(names) else np.zeros(t.size, int)
        fk = modes[k, np.arange(t.size)] if len(names) else np.full(t.size, np.nan)
        near = np.isfinite(fk) & (np.abs(w - fk) <= margin * np.abs(fk))
        if prev is not None and t.size:  # the previous batch's last row ends here
            dt = t[0] - prev[0]
            total += dt if prev[3] >= 1 else 0.0
            if prev[2]:
                by_mode[names[prev[1]]] = by_mode.get(names[prev[1]], 0.0) + dt
        dt = np.diff(t)
        total += float(np.sum(dt[lv[:-1] >= 1]))
        for j in np.unique(k[:-1][near[:-1]]):
            sel = (k[:-1] == j) & near[:-1]
            by_mode[names[j]] = by_mode.get(names[j], 0.0) + float(np.sum(dt[sel]))
        if t.size:
            prev = (t[-1], int(k[-1]), bool(near[-1]), int(lv[-1]))
        idx = np.arange((-seen) % stride, t.size, stride)
        pts.extend([float(W[i]), float(w[i])] for i in idx)
        seen += t.size
    return total, by_mode, pts[: OPERATING_POINTS + 1]


def mode_names(fan):
    """The fan's tracked modes named as the node names its modes (``mode<k>_<F|C|T>[_PM]``)."""
    return [
        f"mode{k + 1}_{lab}{'_PM' if pm else ''}"
        for k, (lab, pm) in enumerate(zip(fan.labels, fan.pendulum_mode))
    ]


def _worker_address():
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:
        return None


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:500]


def _own_outputs(final):
    """True when ``final`` is a folder a campaign task wrote (its campaign_row.json)."""
    return os.path.isfile(os.path.join(final, "campaign_row.json"))


def check_install(final, inp, force):
    """Raise CampaignError (or ReplayError) when a task's outputs may not go into
    ``final``, changing nothing: the rules of :func:`install`, checked again there.
    Returns the campaign's own files present in ``final``."""
    from .replay import check_output

    if not os.path.lexists(final):
        return []
    if os.path.islink(final) or not os.path.isdir(final):
        raise CampaignError(f"{final} exists and is a link or not a folder: not written into")
    if not force:
        raise CampaignError(
            f"{final} already holds outputs: a campaign never overwrites; --force replaces "
            "a campaign's own earlier outputs"
        )
    old = Manifest(final, "campaign")
    present = [f for f in TASK_FILES if os.path.lexists(os.path.join(final, f))]
    for f in present:
        if not old.owns(f):
            raise CampaignError(
                f"{os.path.join(final, f)} is not a file a campaign wrote (or it has changed "
                "since): not replaced"
            )
    check_output(inp, final, force=True)  # replay's own files only
    return present


def install(partial, final, inp, force):
    """Move a finished task's outputs from ``partial`` into ``final``: a rename when
    ``final`` does not exist; over an earlier campaign's outputs only with ``force``, and
    then only files the manifests record as replay's or the campaign's own, unchanged
    (``io.safe``); never into a link."""
    from .replay import prepare_output

    if not os.path.lexists(final):
        os.rename(partial, final)
        return
    present = check_install(final, inp, force)
    prepare_output(inp, final, force=True)  # replay's own files only
    old = Manifest(final, "campaign")
    for f in present:
        old.remove(f, "a campaign")
    new = Manifest(partial, "campaign")
    for entry in os.listdir(partial):
        if entry == MANIFEST:
            continue
        dest = os.path.join(final, entry)
        if os.path.lexists(dest):
            raise CampaignError(f"{dest} exists: not replaced")
        os.rename(os.path.join(partial, entry), dest)
    old.files.update(new.files)
    old.save()
    os.remove(new.path)
    os.rmdir(partial)


def replay_task(
    name, inp, config, settings, out_dir, force=False, fan=None, plots=True, partial_dir=None,
    time_limit=None,
):
    """One bag of a campaign (runs on a worker): ``replay`` into DIR/.partial/, the
    outputs converted to Parquet, the dwell near the modes, then moved to DIR/<name>/.
    ``time_limit``: the replay's, in seconds (``replay(time_limit=)``).  Returns the
    bag's row; a failure is the row's ``error``, never an exception."""
    from .core.estimator import Estimator
    from .replay import replay

    t0 = time.perf_counter()
    final = os.path.join(out_dir, name)
    row = {
        "input": os.path.abspath(inp),
        "name": name,
        "output": final,
        "computed": 0,
        "rejected": 0,
        "error": None,
        "warnings": [],
        "messages": 0,
        "peak_root_loads": {},
        "resonance_dwell_s": 0.0,
        "dwell_by_mode_s": {},
        "operating_points": [],
        "seconds": 0.0,
        "worker": _worker_address(),
        "skipped": False,
    }
    partial = os.path.join(
        partial_dir or os.path.join(out_dir, ".partial"), f"{name}-{uuid.uuid4().hex[:8]}"
    )
    try:
        from threadpoolctl import threadpool_limits

        # one BLAS thread, as the executables run (rotor_pendulum_ros.blas)
        limits = threadpool_limits(1)
    except ImportError:
        limits = None
    try:
        if not os.path.lexists(inp):
            raise CampaignError(f"{inp}: no such file or folder")
        est = Estimator(config, settings)
        s = replay(
            inp, est, partial, plots=plots, parallel=False, progress=False, fan=fan,
            time_limit=time_limit,
        )
        row.update(
            computed=s.computed,
            rejected=s.rejected,
            messages=int(sum(s.messages_read.values())),
            warnings=list(s.warnings) + ([s.error] if s.error else []),
            peak_root_loads=s.peak_root_loads,
        )
        pq_path = os.path.join(partial, "outputs.parquet")
        _csv_to_parquet(os.path.join(partial, "replay.csv"), pq_path)
        if fan is not None:
            total, by_mode, pts = _dwell(pq_path, fan, est.settings.resonance_margin)
            row.update(resonance_dwell_s=total, dwell_by_mode_s=by_mode, operating_points=pts)
        row["seconds"] = time.perf_counter() - t0
        with create(os.path.join(partial, "campaign_row.json")) as fh:
            json.dump(row, fh, indent=1)
        Manifest(partial, "campaign").record(TASK_FILES)
        install(partial, final, inp, force)
    except Exception as exc:  # a bad bag is its row's error; the campaign goes on
        row["error"] = _one_line(exc)
    finally:
        if os.path.isdir(partial):  # what this task made and did not install
            shutil.rmtree(partial, ignore_errors=True)
        if limits is not None:
            limits.restore_original_limits()
    row["seconds"] = time.perf_counter() - t0
    return row


def _as_completed(futures):
    from distributed import as_completed

    return as_completed(futures)


def _error_row(name, inp, out_dir, exc):
    """The row of a bag that has no outputs: its error in one line."""
    return {
        "input": os.path.abspath(inp),
        "name": name,
        "output": os.path.join(out_dir, name),
        "computed": 0,
        "rejected": 0,
        "error": _one_line(exc),
        "seconds": 0.0,
        "skipped": False,
    }


# -- the client ------------------------------------------------------------------------------
def open_client(workers=None, scheduler=None):
    """(client, engine dict, closer): a LocalCluster of ``workers`` processes (default the
    machine's cores) or a running scheduler at ``scheduler``."""
    try:
        from distributed import Client, LocalCluster
        import pyarrow  # noqa: F401
    except ImportError:
        raise CampaignError(INSTALL_HINT) from None
    import logging

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except Exception as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)})")
        n = len(client.scheduler_info().get("workers", {}))
        return client, {"name": "dask", "scheduler": scheduler, "workers": n}, client.close
    n = int(workers or os.cpu_count() or 1)
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        host="127.0.0.1",
    )
    client = Client(cluster)

    def close():
        client.close()
        cluster.close()

    return client, {"name": "dask", "scheduler": cluster.scheduler_address, "workers": n}, close


def _progress(enabled, total):
    t0 = time.monotonic()

    def show(done, failed, final=False):
        if not enabled:
            return
        sys.stderr.write(
            f"\rcampaign {done:>5}/{total} bags, {failed} failed, {time.monotonic() - t0:6.1f} s"
        )
        if final:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _check_out(out_dir, items, force):
    """The output folder may not hold an input; its campaign files are replaced only with
    ``force`` (only those)."""
    from .replay import inside as _inside

    for _, p in items:
        if os.path.lexists(p) and _inside(p, out_dir):
            raise CampaignError(
                f"--out {out_dir} holds the input {p}: a campaign never writes where its "
                "input is"
            )
    if os.path.lexists(out_dir) and not os.path.isdir(out_dir):
        raise CampaignError(f"--out {out_dir} exists and is not a folder")
    present = [f for f in CAMPAIGN_FILES if os.path.lexists(os.path.join(out_dir, f))]
    manifest = Manifest(out_dir, "a campaign")
    foreign = [f for f in present if not manifest.owns(f)]
    if foreign or manifest.foreign:  # refused before any work, not after all of it
        raise CampaignError(
            f"{out_dir} holds {', '.join(foreign or [MANIFEST])}, which a campaign did not "
            "write (or which changed since): choose another --out"
        )


def merge_parquet(rows, path):
    """Stream every done bag's outputs.parquet into one file with a ``bag`` column, one
    batch in memory at a time; returns the row count."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    writer, total = None, 0
    tmp = path + ".tmp"
    try:
        for r in rows:
            part = os.path.join(r["output"], "outputs.parquet")
            if r["error"] or not os.path.isfile(part):
                continue
            f = pq.ParquetFile(part)
            for batch in f.iter_batches(batch_size=65536):
                table = pa.Table.from_batches([batch])
                table = table.add_column(
                    0, "bag", pa.array([r["name"]] * batch.num_rows, pa.string())
                )
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema)
                elif table.schema != writer.schema:
                    table = table.select(writer.schema.names).cast(writer.schema)
                writer.write_table(table)
                total += batch.num_rows
    finally:
        if writer is not None:
            writer.close()
    if writer is not None:
        os.replace(tmp, path)
    return total


def run_campaign(
    inputs,
    config,
    settings,
    out_dir,
    workers=None,
    scheduler=None,
    force=False,
    progress=False,
    report=True,
    fan_speeds=16,
    time_limit=None,
):
    """Replay ``inputs`` on Dask; write DIR/campaign.json, outputs.parquet and the report.
    ``time_limit``: seconds each bag's replay may take (its row's error beyond them).
    Returns the campaign dict (as written to campaign.json)."""
    t_start = time.perf_counter()
    out_dir = os.path.abspath(os.fspath(out_dir))
    items = expand_inputs(inputs)
    if not items:
        raise CampaignError("no input bags")
    _check_out(out_dir, items, force)
    from .core.fan import fan_diagram

    top = settings.max_rotor_speed
    fan = fan_diagram(
        config.blade, config.absorbers, np.linspace(0.0, top, fan_speeds), config.max_frequency
    )
    rows = {}
    todo = []
    for name, p in items:
        row_file = os.path.join(out_dir, name, "campaign_row.json")
        if not force and os.path.isfile(row_file):
            try:
                with open(row_file, encoding="utf-8") as fh:
                    done = json.load(fh)
            except (OSError, ValueError):
                done = None
            if done and done.get("input") == os.path.abspath(p) and not done.get("error"):
                done["skipped"] = True
                rows[name] = done
                continue
        try:  # a folder its outputs may not go into: refused before any work on it
            check_install(os.path.join(out_dir, name), p, force)
        except RotorPendulumError as exc:
            rows[name] = _error_row(name, p, out_dir, exc)
            continue
        todo.append((name, p))
    failed = sum(1 for r in rows.values() if r.get("error"))
    if todo:
        client, engine, close = open_client(workers, scheduler)
    else:  # nothing to compute: no cluster
        client, close = None, (lambda: None)
        engine = {"name": "dask", "scheduler": scheduler, "workers": 0}
    partial_dir = os.path.join(out_dir, f".partial-{uuid.uuid4().hex[:8]}")  # this run's own
    show = _progress(progress, len(items))
    try:
        make_folder(out_dir)
        os.mkdir(partial_dir)

        # the fan goes with each task (a few kB): data scattered to a worker that dies
        # would take its dependants with it
        def submit(name, p):
            return client.submit(
                replay_task,
                name,
                p,
                config,
                settings,
                out_dir,
                force,
                fan,
                report,
                partial_dir,
                time_limit,
                key=f"replay-{name}-{uuid.uuid4().hex[:8]}",
                pure=False,
            )

        futures = {submit(name, p): (name, p) for name, p in todo}
        attempts = {name: 1 for name, _ in todo}
        show(len(rows), failed)
        pending = _as_completed(futures) if futures else []
        for fut in pending:
            name, p = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # the worker died on it too often (KilledWorker) ...
                fut.release()
                if "Cancelled" in type(exc).__name__ and attempts[name] < 3:
                    # cancelled by the scheduler (the client's connection dropped under
                    # load): the task never ran to its end; submit it again
                    attempts[name] += 1
                    again = submit(name, p)
                    futures[again] = (name, p)
                    pending.add(again)
                    continue
                row = _error_row(name, p, out_dir, exc)
            fut.release()
            rows[name] = row
            failed += bool(row.get("error"))
            show(len(rows), failed)
        show(len(rows), failed, final=True)
        worker_rss = {}
        try:
            worker_rss = client.run(_peak_rss_kb) if client is not None else {}
        except Exception:
            pass
    finally:
        close()
        shutil.rmtree(partial_dir, ignore_errors=True)
    ordered = [rows[name] for name, _ in items]
    stage = tempfile.mkdtemp(prefix=".campaign-", dir=out_dir)  # this run's own
    try:
        return _write_campaign(
            out_dir, stage, ordered, engine, fan, worker_rss, t_start, report
        )
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _write_campaign(out_dir, stage, ordered, engine, fan, worker_rss, t_start, report):
    """campaign.json, outputs.parquet and the report, made in ``stage`` and moved into
    ``out_dir`` over the campaign's own earlier files only (:func:`_publish`)."""
    n_out = merge_parquet(ordered, os.path.join(stage, "outputs.parquet"))
    if not n_out and os.path.lexists(os.path.join(stage, "outputs.parquet")):
        os.remove(os.path.join(stage, "outputs.parquet"))
    elapsed = time.perf_counter() - t_start
    messages = sum(r.get("messages", 0) for r in ordered if not r.get("skipped"))
    campaign = {
        "engine": engine,
        "bags": ordered,
        "outputs_parquet": os.path.join(out_dir, "outputs.parquet") if n_out else None,
        "outputs": n_out,
        "failed": sum(1 for r in ordered if r.get("error")),
        "skipped": sum(1 for r in ordered if r.get("skipped")),
        "seconds": elapsed,
        "messages": messages,
        "messages_per_s": messages / elapsed if elapsed > 0 else 0.0,
        "worker_peak_rss_kb": worker_rss,
        "fan": {
            "rotor_speeds": fan.rotor_speeds.tolist(),
            "modes": mode_names(fan),
        },
    }
    if report:
        from .plots import campaign_plots

        rep = write_report(campaign, fan, stage, campaign_plots)
        campaign["report"] = {
            k: os.path.join(out_dir, os.path.basename(v)) for k, v in rep.items()
        }
    with create(os.path.join(stage, "campaign.json")) as fh:
        json.dump(campaign, fh, indent=1)
    _publish(out_dir, {f: os.path.join(stage, f) for f in os.listdir(stage)})
    return campaign


def _publish(out_dir, staged):
    """Move the staged files {name: path} into ``out_dir``: each over nothing, or over the
    campaign's own earlier file unchanged (a rerun updates them; ``io.safe.publish``)."""
    try:
        publish(out_dir, staged, "a campaign", force=True)
    except UnsafeOutput as exc:
        raise CampaignError(f"{exc}; move it away or choose another --out") from None


def _peak_rss_kb():
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def write_report(campaign, fan, out_dir, plot):
    """DIR/campaign.md with the bags' table and the figures."""
    rows = campaign["bags"]
    figs = plot(rows, fan, out_dir)
    lines = [
        "# Campaign report",
        "",
        f"{len(rows)} bags on {campaign['engine']['name']} "
        f"({campaign['engine']['workers']} workers, scheduler "
        f"{campaign['engine']['scheduler']}): {campaign['outputs']} outputs, "
        f"{campaign['failed']} failed, {campaign['skipped']} skipped (done before), "
        f"{campaign['seconds']:.1f} s.",
        "",
        "| bag | computed | rejected | "
        + " | ".join(f"peak abs {k}" for k in ROOT_LOADS)
        + " | near a mode [s] | error |",
        "|---|---|---|" + "---|" * len(ROOT_LOADS) + "---|---|",
    ]
    for r in rows:
        peaks = r.get("peak_root_loads") or {}
        cells = [
            f"{peaks[k]['abs']:.4g}" if k in peaks and peaks[k].get("time_s") is not None else "-"
            for k in ROOT_LOADS
        ]
        lines.append(
            f"| {r['name']} | {r.get('computed', 0)} | {r.get('rejected', 0)} | "
            + " | ".join(cells)
            + f" | {r.get('resonance_dwell_s', 0.0):.3g} | {r.get('error') or ''} |"
        )
    lines += ["", "Units: m_x, m_z, m_y in N m; v_y, v_z in N.", ""]
    for title, f in figs.items():
        lines += [f"![{title}]({os.path.basename(f)})", ""]
    path = os.path.join(out_dir, "campaign.md")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines))
    return {"markdown": path, **{k: v for k, v in figs.items()}}
