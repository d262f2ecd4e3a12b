"""rosbag2's ``metadata.yaml`` (ROS 2 Jazzy, version 9): written from what a writer
recorded, read (its file list, a channel's offered QoS) as hostile input: bounded size,
no aliases, one-line errors."""

from __future__ import annotations

import os
import stat

import yaml
from typing import Sequence

from .errors import BagError

#: metadata.yaml larger than this is refused (a rosbag2 metadata file is a few KiB)
MAX_METADATA_BYTES = 4 * 1024 * 1024


def dump_yaml(obj):
    """YAML text (libyaml's emitter when PyYAML has it), keys in order."""
    return yaml.dump(obj, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False)


def qos_profiles(profiles):
    """rosbag2 v9 ``offered_qos_profiles`` (a list of dicts) of profile dicts with
    history, depth, reliability and durability (``ros.qos``), through rosbags."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2.metadata import dump_qos_v9

    zero = QosTime(sec=0, nsec=0)
    qos = [
        Qos(
            history=QosHistory[p["history"].upper()],
            depth=int(p["depth"]),
            reliability=QosReliability[p["reliability"].upper()],
            durability=QosDurability[p["durability"].upper()],
            deadline=zero,
            lifespan=zero,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=zero,
            avoid_ros_namespace_conventions=False,
        )
        for p in profiles
    ]
    return dump_qos_v9(qos)


def rosbag2_metadata(files: Sequence[tuple], topics: Sequence[tuple]) -> dict:
    """
    ``rosbag2_bagfile_information`` (version 9) of a bag.

    ``files``: (relative path, first log time, last log time, message count) per file;
    ``topics``: (name, type, offered QoS list, message count, type hash) per topic.
    """
    t0 = min((f[1] for f in files if f[3]), default=0)
    t1 = max((f[2] for f in files if f[3]), default=t0)
    total = sum(f[3] for f in files)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, t1 - t0)},
        "starting_time": {"nanoseconds_since_epoch": t0},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": mt,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                    "type_description_hash": h,
                },
                "message_count": count,
            }
            for name, mt, qos, count, h in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f[0] for f in files],
        "files": [
            {
                "path": f[0],
                "starting_time": {"nanoseconds_since_epoch": f[1] if f[3] else t0},
                "duration": {"nanoseconds": max(0, f[2] - f[1]) if f[3] else 0},
                "message_count": f[3],
            }
            for f in files
        ],
        "custom_data": None,
        "ros_distro": "jazzy",
    }


def write_metadata(directory: str | os.PathLike, info: dict) -> str:
    """
    Write ``metadata.yaml`` atomically; its path.

    Through a fresh temporary file beside it (``io.safe.replace_text``), so that nothing of the
    user's is written through.
    """
    from ..safe import replace_text

    return replace_text(os.path.join(directory, "metadata.yaml"),
                        dump_yaml({"rosbag2_bagfile_information": info}))


def qos_of_metadata(metadata):
    """The offered QoS list in a channel's metadata (rosbag2 writes it as YAML text)."""
    text = metadata.get("offered_qos_profiles", "") if isinstance(metadata, dict) else ""
    try:
        v = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) if text else []
    except (yaml.YAMLError, RecursionError, ValueError):
        return []
    return v if isinstance(v, list) else []


def listed_files(meta):
    """relative_file_paths of a rosbag2 metadata.yaml (hostile input: bounded, one-line errors)."""
    try:
        st = os.stat(meta)
        if not stat.S_ISREG(st.st_mode):
            raise BagError(f"{meta}: not a regular file")
        if st.st_size > MAX_METADATA_BYTES:
            raise BagError(
                f"{meta}: {st.st_size} bytes is too large for rosbag2 metadata "
                f"(limit {MAX_METADATA_BYTES})"
            )
        with open(meta, "rb") as fh:
            text = fh.read().decode("utf-8")
        for ev in yaml.parse(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
            if isinstance(ev, yaml.AliasEvent):
                raise BagError(f"{meta}: YAML aliases are not allowed in rosbag2 metadata")
        info = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except BagError:
        raise
    except UnicodeDecodeError as exc:
        raise BagError(f"{meta}: not UTF-8 text (byte {exc.start})") from None
    except (yaml.YAMLError, RecursionError, OSError, ValueError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise BagError(
            f"{meta}: cannot be read as rosbag2 metadata ({type(exc).__name__}{where})"
        ) from None
    rel = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    rel = rel.get("relative_file_paths") if isinstance(rel, dict) else None
    if not isinstance(rel, list) or not all(
        isinstance(r, str) and r and "\0" not in r for r in rel
    ):
        raise BagError(
            f"{meta}: has no list of strings 'rosbag2_bagfile_information.relative_file_paths'"
        )
    out = []
    for r in rel:
        if os.path.isabs(r) or ".." in r.replace("\\", "/").split("/"):
            raise BagError(f"{meta}: file path {r[:80]!r} leaves the bag folder")
        out.append(r)
    return out
