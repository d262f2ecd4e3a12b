"""``rotor-pendulum reindex BAG_DIR``: make a cut or damaged recording readable by every tool.

The counterpart of ``ros2 bag reindex`` for MCAP files that a killed recorder left without
a summary (no chunk index, no statistics) or that are damaged: every readable message of
such a file (:class:`~rotor_pendulum_ros.io.bag.reader.BagReader`: every complete chunk, past
damaged records) is rewritten, with its schema, channel metadata, times and sequence
number, into a finalised file ``<stem>.recovered.mcap`` beside it, and ``metadata.yaml``
is written for the bag, listing the recovered files and the intact ones as they are.

Nothing of the user's is deleted or overwritten: the damaged files stay as they were; an
existing ``metadata.yaml`` is replaced only with ``force``, and then kept as
``metadata.yaml.orig``.
"""

from __future__ import annotations

import os

from ..msgdefs import type_hash
from ..safe import Manifest
from .errors import BagError
from .metadata import qos_of_metadata, rosbag2_metadata, write_metadata
from .reader import BagReader, bag_files
from .writer import McapFileWriter

RECOVERED = ".recovered.mcap"


def _folder_and_files(path):
    path = os.fspath(path)
    if os.path.isdir(path):
        folder = path
        meta = os.path.join(folder, "metadata.yaml")
        if os.path.lexists(meta):
            files = bag_files(folder, [])
        else:
            files = sorted(
                os.path.join(folder, f)
                for f in os.listdir(folder)
                if f.endswith(".mcap") and not f.endswith(RECOVERED)
            )
    elif os.path.isfile(path):
        folder, files = os.path.dirname(os.path.abspath(path)), [path]
    else:
        raise BagError(f"{path}: no such file or folder")
    if not files:
        raise BagError(f"{path}: no MCAP file to reindex")
    return folder, files


def reindex(path: str | os.PathLike, force: bool = False) -> dict:
    """
    Reindex the bag at ``path`` (a folder, or one MCAP file whose folder is the bag).

    Returns a report dict (files, what was recovered, warnings, the metadata written).
    """
    folder, files = _folder_and_files(path)
    meta = os.path.join(folder, "metadata.yaml")
    if os.path.lexists(meta):
        if not force:
            raise BagError(
                f"{meta} exists: the bag is indexed already; --force writes a new one "
                "(the old one kept as metadata.yaml.orig)"
            )
        if os.path.lexists(meta + ".orig"):
            raise BagError(f"{meta}.orig exists: move it away first (reindex never overwrites it)")
    report = {"bag": folder, "files": [], "warnings": [], "metadata": meta, "messages": 0}
    manifest = Manifest(folder, "reindex")
    if manifest.foreign:
        raise BagError(f"{manifest.path} is not a manifest of this package: not written over")
    written = []  # what this run writes, relative to the bag folder
    listed, topics = [], {}
    for path_in in files:
        reader = BagReader(path_in)
        reader.scan()
        damaged = bool(reader.skipped) or not reader.indexed.get(path_in, False)
        entry = {
            "input": path_in,
            "intact": not damaged,
            "written": None,
            "messages": 0,
            "skipped": [str(s) for s in reader.skipped],
        }
        if reader.readable == 0:
            report["warnings"].extend(reader.warnings)
            entry["intact"] = False
            report["files"].append(entry)
            reader.close()
            continue
        writer = None
        if damaged:
            stem = path_in[:-5] if path_in.endswith(".mcap") else path_in
            target = stem + RECOVERED
            rel = os.path.relpath(target, folder)
            if os.path.lexists(target):
                if not force:
                    reader.close()
                    raise BagError(
                        f"{target} exists: --force replaces it (reindex wrote it before)"
                    )
                if not manifest.owns(rel):
                    reader.close()
                    raise BagError(
                        f"{target} is not a file reindex wrote (or it has changed since): not "
                        "replaced even with --force"
                    )
                manifest.remove(rel, "reindex")
            manifest.pending([rel])  # partial until it is finished
            try:
                writer = McapFileWriter(target, flush_period=None)
            except BagError:
                reader.close()
                raise
            written.append(rel)
            entry["written"] = target
        t0 = t1 = None
        count = 0
        try:
            for m in reader.messages():
                if writer is not None:
                    if not writer.has_topic(m.topic):
                        sch = m.schema
                        writer.add_topic(
                            m.topic,
                            m.msgtype,
                            None,
                            schema=(sch.encoding, sch.data) if sch is not None else ("", b""),
                            message_encoding=m.encoding,
                            metadata=dict(m.channel.metadata),
                        )
                    writer.write(m.topic, m.data, m.log_time, m.publish_time, m.sequence)
                t = topics.setdefault(
                    m.topic, [m.msgtype, qos_of_metadata(m.channel.metadata), 0]
                )
                t[2] += 1
                count += 1
                t0 = m.log_time if t0 is None else min(t0, m.log_time)
                t1 = m.log_time if t1 is None else max(t1, m.log_time)
        except OSError as exc:  # a full disk, a file-size limit: what this run made goes
            reader.close()
            if writer is not None:
                writer.close()
                _discard(folder, manifest, written)
            raise BagError(f"{folder}: reindex stopped: {exc.strerror or exc}") from None
        finally:
            reader.close()
            if writer is not None and not writer.closed:
                try:
                    writer.close()
                except OSError as exc:
                    writer.error = writer.error or f"{target}: {exc.strerror or exc}"
                if writer.error:
                    _discard(folder, manifest, written)
                    raise BagError(f"reindex stopped, nothing of it kept: {writer.error}")
        report["warnings"].extend(reader.warnings)
        entry["messages"] = count
        report["messages"] += count
        report["files"].append(entry)
        out = entry["written"] or path_in
        listed.append((os.path.relpath(out, folder), t0 or 0, t1 or 0, count))
    if not listed:
        raise BagError(f"{folder}: nothing could be read ({'; '.join(report['warnings'][:2])})")
    info = rosbag2_metadata(
        listed,
        [(name, mt, qos, n, type_hash(mt) if mt else "") for name, (mt, qos, n) in topics.items()],
    )
    if os.path.lexists(meta):
        os.rename(meta, meta + ".orig")
    write_metadata(folder, info)
    manifest.record(written + ["metadata.yaml"])
    return report


def _discard(folder, manifest, written):
    """Remove the files this run wrote (a failed reindex leaves nothing half made)."""
    for rel in written:
        full = os.path.join(folder, rel)
        if os.path.lexists(full) and not os.path.islink(full):
            os.remove(full)
    manifest.forget(written)
