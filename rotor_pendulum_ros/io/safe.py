"""Writing into a user's folder without harming what is theirs.

Every tool that writes (replay, campaign, reindex, tune, report, the demo) follows three
rules:

* a file is created exclusively and never through a symbolic link (``O_CREAT | O_EXCL |
  O_NOFOLLOW``), in a folder that is not a link either: nothing that exists is written
  over, nothing outside the folder is reached;
* a tool replaces (``--force``) only what it wrote itself, as its manifest in the folder
  (:data:`MANIFEST`) records it: each file with its size and SHA-256 when written (or
  "partial" while a run writes it).  A file that is not in the manifest, that has changed
  since, or that is a link is the user's: the tool refuses with one line naming it;
* a file replaced in place (``metadata.yaml``, the manifest itself) is written under a
  fresh temporary name made by ``tempfile.mkstemp`` beside it and renamed over it.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import tempfile
from typing import IO

from ..core.errors import RotorPendulumError

#: the manifest a tool keeps in each folder it writes
MANIFEST = ".rotor_pendulum_ros.json"
#: a manifest larger than this is not one of ours
MAX_MANIFEST_BYTES = 1 << 20
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)

__all__ = [
    "MANIFEST",
    "Manifest",
    "UnsafeOutput",
    "create",
    "make_folder",
    "publish",
    "publish_text",
    "replace_text",
]


class UnsafeOutput(RotorPendulumError):
    """Writing would harm what is not the tool's: a link, a user's file, a changed file."""


def _is_link(path: str) -> bool:
    return os.path.islink(path)


def make_folder(path: str | os.PathLike) -> str:
    """Make ``path`` (and its missing parents) a folder; UnsafeOutput if it, or one of the
    parents made, is a link or not a folder.  Returns the path."""
    path = os.fspath(path)
    missing = []
    p = os.path.abspath(path)
    while not os.path.lexists(p):
        missing.append(p)
        p = os.path.dirname(p)
    if missing and not os.path.isdir(p):
        raise UnsafeOutput(f"{p} is not a folder: {path} cannot be made in it")
    for p in reversed(missing):
        try:
            os.mkdir(p)
        except FileExistsError:
            pass
        if _is_link(p) or not os.path.isdir(p):
            raise UnsafeOutput(f"{p} is a link or not a folder: not written into")
    return path


def create(path: str | os.PathLike, text: bool = True) -> IO:
    """A new file at ``path`` opened for writing: exclusively (never over anything that
    exists) and never through a link; its folder must not be a link."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if _is_link(folder):
        raise UnsafeOutput(f"{folder} is a link: {os.path.basename(path)} not written into it")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o644)
    except FileExistsError:
        raise UnsafeOutput(f"{path} exists: never written over") from None
    if text:
        return os.fdopen(fd, "w", encoding="utf-8", newline="")
    return os.fdopen(fd, "wb")


def replace_text(path: str | os.PathLike, text: str) -> str:
    """Write ``text`` to ``path`` through a fresh temporary file beside it, renamed over it
    (a link at ``path`` is replaced, never written through).  Returns the path."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if _is_link(folder):
        raise UnsafeOutput(f"{folder} is a link: {os.path.basename(path)} not written into it")
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.lexists(tmp):
            os.remove(tmp)
        raise
    return path


def _digest(path: str) -> tuple:
    """(size, SHA-256) of a regular file, read without following a link."""
    fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    h = hashlib.sha256()
    size = 0
    with os.fdopen(fd, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


class Manifest:
    """What a tool wrote in ``folder``: {relative path: {size, sha256} or "partial"}."""

    def __init__(self, folder: str | os.PathLike, tool: str):
        self.folder = os.fspath(folder)
        self.tool = tool
        self.path = os.path.join(self.folder, MANIFEST)
        self.files: dict = {}
        self.foreign = False  # a file of the manifest's name that is not a manifest
        self._load()

    def _load(self) -> None:
        if not os.path.lexists(self.path):
            return
        self.foreign = True
        st = os.lstat(self.path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_MANIFEST_BYTES:
            return  # not ours: nothing is owned
        try:
            with open(self.path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, ValueError):
            return
        files = data.get("files") if isinstance(data, dict) else None
        if isinstance(files, dict) and isinstance(data.get("tool"), str):
            self.foreign = False
            self.files = {
                k: v for k, v in files.items()
                if isinstance(k, str) and (v == "partial" or isinstance(v, dict))
            }

    def owns(self, rel: str) -> bool:
        """``rel`` is a regular file (no link) the tool wrote and nobody changed since, or
        a partial output of a run of the tool that did not finish."""
        entry = self.files.get(rel)
        full = os.path.join(self.folder, rel)
        if entry is None or not os.path.lexists(full):
            return False
        if _is_link(full) or not os.path.isfile(full):
            return False
        if entry == "partial":
            return True
        try:
            size, sha = _digest(full)
        except OSError:
            return False
        return size == entry.get("size") and sha == entry.get("sha256")

    def remove(self, rel: str, what: str) -> None:
        """Remove ``rel`` if the tool owns it, else UnsafeOutput naming it (``what``: the
        tool's name for the refusal)."""
        full = os.path.join(self.folder, rel)
        if not self.owns(rel):
            raise UnsafeOutput(
                f"{full} is not a file {what} wrote (or it has changed since): not replaced "
                "even with --force"
            )
        os.remove(full)
        self.files.pop(rel, None)

    def pending(self, rels) -> None:
        """Mark ``rels`` partial (a run writes them now) and save."""
        for rel in rels:
            self.files[rel] = "partial"
        self.save()

    def record(self, rels) -> None:
        """Record ``rels`` as written now (their size and hash) and save."""
        for rel in rels:
            full = os.path.join(self.folder, rel)
            if os.path.lexists(full) and not _is_link(full) and os.path.isfile(full):
                size, sha = _digest(full)
                self.files[rel] = {"size": size, "sha256": sha}
            else:
                self.files.pop(rel, None)
        self.save()

    def forget(self, rels) -> None:
        """Drop ``rels`` (removed by the tool) and save."""
        for rel in rels:
            self.files.pop(rel, None)
        self.save()

    def save(self) -> None:
        """Write the manifest (through a temporary file: never through a link); never over
        a file of its name that is not a manifest."""
        if self.foreign:
            raise UnsafeOutput(f"{self.path} exists and is not a manifest of this package: "
                               "not written over")
        if not self.files and not os.path.lexists(self.path):
            return
        replace_text(self.path, json.dumps({"tool": self.tool, "files": self.files}, indent=1))


def publish(folder: str | os.PathLike, staged: dict, tool: str, force: bool) -> list:
    """Move staged files {name: path} into ``folder``, each over nothing or (``force``)
    over the tool's own earlier file unchanged (its manifest); UnsafeOutput naming the
    first that is not, before anything moves.  Returns the destinations."""
    folder = os.fspath(folder)
    manifest = Manifest(folder, tool)
    if manifest.foreign:
        raise UnsafeOutput(f"{manifest.path} is not a manifest of this package: choose "
                           "another folder")
    for name in staged:
        dest = os.path.join(folder, name)
        if not os.path.lexists(dest):
            continue
        if not force:
            raise UnsafeOutput(
                f"{dest} exists: never overwritten; --force replaces {tool}'s own earlier "
                "output (only that)"
            )
        if not manifest.owns(name):
            raise UnsafeOutput(
                f"{dest} is not a file {tool} wrote (or it has changed since): not replaced "
                "even with --force"
            )
    out = []
    for name, path in staged.items():
        os.replace(path, os.path.join(folder, name))
        out.append(os.path.join(folder, name))
    manifest.record(list(staged))
    return out


def publish_text(path: str | os.PathLike, text: str, tool: str, force: bool) -> str:
    """Write ``text`` as the file ``path`` by :func:`publish` (staged beside it)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if _is_link(folder):
        raise UnsafeOutput(f"{folder} is a link: {os.path.basename(path)} not written into it")
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        publish(folder, {os.path.basename(path): tmp}, tool, force)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)
    return path
