"""The replay's output folder: what it writes there, and what it never touches.

OUTDIR may not hold the input; replay writes only its own files (``bag/``, the CSVs,
``summary.json``, the plots), never over files that exist unless ``force``, and then only
over its own earlier outputs.
"""

from __future__ import annotations

import os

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


def prepare_output(
    inp: str | os.PathLike, out_dir: str | os.PathLike, force: bool = False
) -> None:
    """
    Check that replay may write its outputs into ``out_dir``.

    With ``force`` remove its own earlier outputs (only those). Raises ReplayError with one line
    otherwise.
    """
    out_dir = os.fspath(out_dir)
    refuse_input_inside(inp, out_dir)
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
