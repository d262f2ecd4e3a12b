"""The replay's output folder: what it writes there, and what it never touches.

OUTDIR may not hold the input; replay writes only its own files (``bag/``, the CSVs,
``summary.json``, the plots), never over files that exist unless ``force``, and then only
over its own earlier outputs.
"""

from __future__ import annotations

import os

from ..io.safe import Manifest
from .errors import ReplayError

#: files replay writes in OUTDIR (and nothing else)
OUTPUT_FILES = (
    "replay.csv",
    "summary.json",
    "root_loads.png",
    "campbell.png",
    "hub_loads.png",
    "sensing.csv",
)
#: what replay writes in OUTDIR/bag
BAG_FILES = ("metadata.yaml", "replay_0.mcap")


def inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    """``path`` is ``folder`` or lies in it (symbolic links resolved)."""
    path, folder = os.path.realpath(path), os.path.realpath(folder)
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def refuse_input_inside(inp, out_dir) -> None:
    """ReplayError if ``out_dir`` holds the input ``inp``."""
    if inside(inp, out_dir):
        raise ReplayError(
            f"--out {os.fspath(out_dir)} holds the input {os.fspath(inp)}: replay never "
            "writes where its input is; choose another folder"
        )


def check_output(
    inp: str | os.PathLike, out_dir: str | os.PathLike, force: bool = False
) -> tuple[Manifest, list]:
    """
    Check that replay may write its outputs into ``out_dir``, changing nothing.

    Returns its manifest there and its own earlier outputs (relative paths) that
    ``force`` would remove; raises ReplayError with one line otherwise.
    """
    out_dir = os.fspath(out_dir)
    refuse_input_inside(inp, out_dir)
    if os.path.lexists(out_dir) and not os.path.isdir(out_dir):
        raise ReplayError(f"--out {out_dir} exists and is not a folder")
    manifest = Manifest(out_dir, "replay")
    if manifest.foreign:
        raise ReplayError(f"{manifest.path} is not replay's manifest: choose another --out")
    bag = os.path.join(out_dir, "bag")
    present = [f for f in OUTPUT_FILES if os.path.lexists(os.path.join(out_dir, f))]
    if os.path.lexists(bag):
        present.append("bag/")
    if not present:
        return manifest, []
    if not force:
        raise ReplayError(
            f"{out_dir} already holds {', '.join(present)}: replay never overwrites; "
            "use --force to replace replay's own earlier outputs, or another --out"
        )
    own = [f for f in OUTPUT_FILES if os.path.lexists(os.path.join(out_dir, f))]
    if os.path.lexists(bag):
        if os.path.islink(bag) or not os.path.isdir(bag):
            raise ReplayError(f"{bag} is a link or not a folder: not replaced even with --force")
        foreign = sorted(set(os.listdir(bag)) - set(BAG_FILES))
        if foreign:
            raise ReplayError(
                f"{bag} holds files replay did not write ({', '.join(foreign[:5])}): "
                "not replaced even with --force"
            )
        own += [f"bag/{f}" for f in BAG_FILES if os.path.lexists(os.path.join(bag, f))]
    for rel in own:
        if not manifest.owns(rel):
            raise ReplayError(
                f"{os.path.join(out_dir, rel)} is not a file replay wrote (or it has changed "
                "since): not replaced even with --force"
            )
    return manifest, own


def prepare_output(
    inp: str | os.PathLike, out_dir: str | os.PathLike, force: bool = False
) -> Manifest:
    """
    Check that replay may write its outputs into ``out_dir``; its manifest there.

    With ``force`` remove its own earlier outputs: only files its manifest records
    unchanged (``io.safe``), never through a link. Raises ReplayError with one line
    otherwise, before anything is removed (:func:`check_output`).
    """
    manifest, own = check_output(inp, out_dir, force)
    bag = os.path.join(os.fspath(out_dir), "bag")
    if not own and not os.path.lexists(bag):
        return manifest
    for rel in own:
        manifest.remove(rel, "replay")
    if os.path.isdir(bag) and not os.listdir(bag):
        os.rmdir(bag)
    manifest.save()
    return manifest


def written_files() -> list:
    """The files a replay may write, relative to OUTDIR."""
    return list(OUTPUT_FILES) + [f"bag/{f}" for f in BAG_FILES]
