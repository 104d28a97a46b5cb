"""What an output folder of aphi holds and who owns it: the manifest of the files aphi wrote,
the refusal (before any work) of a destination that holds anything else (hidden files
included) or lies inside another run's folder, the removal of listed files only, and the
errors that name the path and the free space."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"


_MAX_LISTED = 8


class OutputError(ValueError):
    """An output folder cannot be used; the message names the folder and the reason."""


class OutputWriteError(OSError):
    """The system refused a write during the work (disk full, quota, read-only file system);
    the message names the path and the free space."""


def free_space(path: Path) -> str:
    """Free space of the file system that holds ``path`` (or its nearest existing parent), in
    words."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        free = shutil.disk_usage(p).free
    except OSError:
        return "unknown free space"
    return f"{free / 2**20:.1f} MiB free"


def os_error_message(exc: OSError, fallback: Path | None = None) -> str:
    """A one-line message for an OS error: the path, the reason and, for a full disk or quota,
    the free space."""
    path = Path(exc.filename) if exc.filename else fallback
    reason = exc.strerror or str(exc)
    text = f"cannot write {path}: {reason}" if path is not None else f"write failed: {reason}"
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG) and path is not None:
        text += f" ({free_space(path)} on its file system); free some space and run again"
    return text


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The folder's manifest, or None if it has none (or an unreadable one)."""
    try:
        data = json.loads((folder / MANIFEST).read_text("utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("files"), dict) else None


def _walk(folder: Path) -> Iterator[tuple[str, os.DirEntry[str]]]:
    """Every entry under ``folder`` (hidden ones included, links not followed), as
    ``(relative posix path, entry)``; a folder's entries come before the folder itself."""
    stack = [("", folder)]
    while stack:
        prefix, d = stack.pop()
        try:
            with os.scandir(d) as it:
                entries = list(it)
        except OSError:
            continue
        for e in entries:
            rel = f"{prefix}{e.name}"
            if e.is_dir(follow_symlinks=False):
                stack.append((rel + "/", Path(e.path)))
            yield rel, e


def foreign_entries(folder: Path, listed: dict[str, Any], check_content: bool = True
                    ) -> list[str]:
    """What ``folder`` holds that aphi did not write: every entry (hidden ones included) that
    is not a file listed in ``listed`` (relative path -> ``{"bytes", "sha256"}``), nor a
    folder on the way to one, nor the manifest itself; with ``check_content``, also listed
    files whose size or SHA-256 changed. Symbolic links are always foreign."""
    dirs_needed = {"/".join(rel.split("/")[:i]) for rel in listed
                   for i in range(1, rel.count("/") + 1)}
    out: list[str] = []
    for rel, e in _walk(folder):
        if e.is_symlink():
            out.append(f"{rel} (a link)")
        elif e.is_dir(follow_symlinks=False):
            if rel not in dirs_needed:
                out.append(rel + "/")
        elif rel == MANIFEST:
            continue
        elif rel not in listed:
            out.append(rel)
        elif check_content:
            info = listed[rel]
            try:
                changed = (not isinstance(info, dict) or e.stat().st_size != info.get("bytes")
                           or sha256_file(Path(e.path)) != info.get("sha256"))
            except OSError:
                changed = True
            if changed:
                out.append(f"{rel} (changed since aphi wrote it)")
    return sorted(out)


def _listing(entries: list[str]) -> str:
    shown = ", ".join(entries[:_MAX_LISTED])
    more = len(entries) - _MAX_LISTED
    return shown + (f" and {more} more" if more > 0 else "")


def verify_manifest(folder: Path) -> list[str]:
    """Problems of a finished output folder (missing, changed or unlisted files); empty if
    it is complete and unchanged."""
    man = read_manifest(folder)
    if man is None or man.get("status") != "complete":
        return [f"{folder}: no complete {MANIFEST}"]
    files = man["files"]
    problems = [f"{rel}: missing" for rel in files if not (folder / rel).is_file()]
    for entry in foreign_entries(folder, files):
        if entry.endswith("(changed since aphi wrote it)"):
            problems.append(entry.split(" (")[0] + ": changed since the run")
        else:
            problems.append(f"{entry}: not part of the run")
    return problems


def remove_listed(folder: Path, listed: dict[str, Any] | list[str]) -> list[str]:
    """Delete the files of ``listed`` (and the manifest) under ``folder``, then the folders
    that became empty, then ``folder`` if empty. Nothing else is touched: what remains (for
    example a file put there while aphi worked) is returned, and the folder is kept."""
    for rel in [*listed, MANIFEST]:
        p = folder / rel
        if p.is_file() and not p.is_symlink():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    for _rel, e in sorted(_walk(folder), key=lambda x: -x[0].count("/")):
        if e.is_dir(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.rmdir(e.path)
    with contextlib.suppress(OSError):
        os.rmdir(folder)
    return [rel for rel, _ in _walk(folder)] if folder.exists() else []


def enclosing_output(path: Path) -> Path | None:
    """The nearest folder above ``path`` that is an aphi output (has an aphi manifest), or
    None."""
    p = Path(os.path.abspath(path)).parent
    while True:
        man = read_manifest(p)
        if man is not None and "kind" in man:
            return p
        if p == p.parent:
            return None
        p = p.parent


def check_destination(out: Path, what: str = "--out") -> Path:
    """The absolute path of an output destination that the final rename can replace; raises
    :class:`OutputError` for a symbolic link, a mount point, the file system's root, the
    current folder or one containing it, a destination inside another aphi output, or a
    path under a file."""
    raw = Path(out)
    absolute = Path(os.path.abspath(raw))
    if absolute == absolute.parent or not absolute.name:
        raise OutputError(f"{what} {raw} is the root of the file system; give a folder below it")
    if os.path.islink(absolute):
        target = os.readlink(absolute)
        state = "" if absolute.exists() else ", which does not exist"
        raise OutputError(f"{what} {raw} is a symbolic link (to {target}{state}); aphi "
                          "replaces its output folder as a whole and would replace the link, "
                          "not its target: give the folder itself")
    if absolute.exists() and not absolute.is_dir():
        raise OutputError(f"{what} {raw} is a file, not a folder")
    if absolute.is_dir() and os.path.ismount(absolute):
        raise OutputError(f"{what} {raw} is a mount point; an output folder is moved into "
                          "place by a rename, which a mount point cannot take: give a folder "
                          "inside it")
    cwd = Path(os.path.abspath(os.getcwd()))
    if cwd == absolute or absolute in cwd.parents:
        raise OutputError(f"{what} {raw} is the current folder or contains it; aphi replaces "
                          "its output folder as a whole: give a new folder, e.g. "
                          f"{what} runs/NAME")
    for parent in absolute.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"cannot create {absolute.parent}: {parent} is a file")
        if parent.exists():
            break
    outer = enclosing_output(absolute)
    if outer is not None:
        kind = (read_manifest(outer) or {}).get("kind")
        raise OutputError(f"{what} {raw} is inside {outer}, the {kind} output of an earlier "
                          "aphi command: it would become a foreign entry of that output; "
                          "choose a folder outside it")
    return absolute
