"""Output folders that are complete or absent, owned by aphi, and used by one process at a time.

A run (``aphi run``, ``aphi reproduce``, ``aphi export``) writes into a fresh folder beside its
destination, ``.NAME.incomplete-PID-TOKEN``, and moves it into place only once everything is
written, with a ``manifest.json`` (what produced it, and the size and SHA-256 of every file)
written last. So at every instant the destination holds either the previous complete output or
the new complete one, never a mix; an interrupted run leaves the destination as it was.

**Ownership.** aphi replaces or deletes only what its own manifest lists. Before any work,
:meth:`OutputFolder.check` refuses a destination

* that holds anything not listed in its manifest (a dot file such as ``.git`` or ``.env``, a
  user's notes, a nested export), or a listed file that changed since aphi wrote it; the
  message lists the foreign entries;
* that is another kind of output or another experiment's;
* that lies inside another aphi output (it would become a foreign entry of that one);
* that the final step cannot replace: a file, a symbolic link (dangling or not), a mount
  point, the current folder or a folder that contains it, or one that cannot be written.

**Exclusive access.** Every output folder is locked (``fcntl.flock`` on
``PARENT/.NAME.aphi-lock``) from the check to the end of the work; a second process is refused
with the holder's PID. A kept result (a complete output whose final rename failed) is never
deleted; stale incomplete folders are removed only while the lock is held, only when their
process is gone and only when they hold aphi's ``INCOMPLETE`` marker and no manifest.

**Errors of the system** (disk full, quota, read-only file system) during the work raise
:class:`OutputWriteError` naming the path and the free space; the temporary folder is removed,
the destination is left as it was.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from aphi._atomic import atomic_write_bytes, atomic_write_text

__all__ = ["LOCK_SUFFIX", "MANIFEST", "FolderLock", "OutputError", "OutputFolder",
           "OutputWriteError", "atomic_write_bytes", "atomic_write_text", "check_destination",
           "enclosing_output", "foreign_entries", "free_space", "os_error_message",
           "pid_alive", "read_manifest", "remove_listed", "save_figure", "sha256_file",
           "verify_manifest"]

MANIFEST = "manifest.json"
LOCK_SUFFIX = ".aphi-lock"
_INCOMPLETE = "INCOMPLETE"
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


def save_figure(fig: Any, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically (rendered in memory, then one rename)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    atomic_write_bytes(path, buf.getvalue())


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


class FolderLock:
    """Exclusive use of one output destination by one process: ``fcntl.flock`` on
    ``PARENT/.NAME.aphi-lock`` (the file holds the holder's PID; removed on release). A
    second process is refused at once with the holder's PID (nothing waits)."""

    def __init__(self, target: Path) -> None:
        target = Path(os.path.abspath(target))
        self.target = target
        self.path = target.parent / f".{target.name}{LOCK_SUFFIX}"
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock or raise :class:`OutputError` naming the holder."""
        import fcntl

        if self._fd is not None:
            return
        for _ in range(5):   # the holder may remove the file between our open and our lock
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise OutputError(f"cannot lock {self.target} ({self.path}: "
                                  f"{exc.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
                finally:
                    os.close(fd)
                raise OutputError(f"{self.target} is in use by another aphi process (PID "
                                  f"{holder or 'unknown'}, lock {self.path}); wait for it to "
                                  "finish or choose another --out") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self._fd = fd
            return
        raise OutputError(f"cannot lock {self.target}: the lock file {self.path} keeps "
                          "changing")

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def pid_alive(pid: int) -> bool:
    """Whether a process of that PID exists (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputFolder:
    """The destination ``out`` of one output of ``kind`` (``"run"``, ``"reproduce"``,
    ``"rosbag2"``) named ``name`` (the experiment). Use :meth:`check` before the work (it
    takes the folder's lock), then ``with folder as tmp:`` around it, writing into ``tmp``;
    :meth:`discard` gives the folder up without writing.

    Parameters
    ----------
    out : Path
        The destination folder.
    kind : str
        The kind of output, recorded in the manifest.
    name : str
        What produced it (the experiment's name), recorded in the manifest; an existing
        output of another ``kind`` or ``name`` is never replaced.
    """

    def __init__(self, out: Path, kind: str, name: str) -> None:
        self.out = Path(out)
        self.kind = kind
        self.name = name
        self.tmp: Path | None = None
        self.lock: FolderLock | None = None
        self.info: dict[str, Any] = {}
        """Extra fields for the manifest."""

    # -- checks before the work ---------------------------------------------------------
    def _describe(self) -> str | None:
        """Why ``out`` may not be replaced (None: it may)."""
        out = self.out
        if not out.exists():
            return None
        man = read_manifest(out)
        if man is None:
            entries = sorted(rel + ("/" if e.is_dir(follow_symlinks=False) else "")
                             for rel, e in _walk(out) if "/" not in rel)
            if not entries:
                return None
            return (f"{out} is not empty and is not an aphi output (no {MANIFEST}; it holds "
                    f"{_listing(entries)}); aphi replaces only what it wrote: choose a new or "
                    "empty folder for --out")
        if man.get("kind") != self.kind or man.get("name") != self.name:
            what = f"the {man.get('kind')} output of {man.get('name')!r}"
            return (f"{out} holds {what} (its {MANIFEST}); choose another --out or remove it "
                    f"first: outputs of different runs are never mixed")
        foreign = foreign_entries(out, man["files"])
        if foreign:
            return (f"{out} holds entries that aphi did not write: {_listing(foreign)}; aphi "
                    "replaces a folder only when everything in it is listed in its "
                    f"{MANIFEST}: move them out or choose another --out")
        return None

    def _cleanup_stale(self) -> None:
        """Remove incomplete folders of dead processes (only while the lock is held)."""
        parent = self.out.parent
        for p in parent.glob(f".{self.out.name}.incomplete-*"):
            try:
                pid = int(p.name.rsplit("incomplete-", 1)[1].split("-")[0])
            except ValueError:
                continue
            if (pid != os.getpid() and not pid_alive(pid) and (p / _INCOMPLETE).is_file()
                    and not (p / MANIFEST).exists() and not p.is_symlink()):
                shutil.rmtree(p, ignore_errors=True)

    def check(self) -> None:
        """Refuse an unusable destination (:class:`OutputError`), take its lock and create
        the temporary folder, so that a folder that cannot be written fails now, not after
        the work."""
        self.out = check_destination(self.out)
        why = self._describe()
        if why:
            raise OutputError(why)
        parent = self.out.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create {parent}: {exc.strerror}") from None
        if self.out.exists() and not os.access(self.out, os.W_OK | os.X_OK):
            raise OutputError(f"{self.out} cannot be replaced (not writable or immutable)")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"cannot write into {parent} (not writable)")
        self.lock = FolderLock(self.out)
        self.lock.acquire()
        try:
            why = self._describe()          # again, now that no other aphi can change it
            if why:
                raise OutputError(why)
            self._cleanup_stale()
            tmp = parent / f".{self.out.name}.incomplete-{os.getpid()}-{secrets.token_hex(4)}"
            try:
                tmp.mkdir()
                (tmp / _INCOMPLETE).write_text(
                    f"an aphi {self.kind} of {self.name!r} into {self.out} is being written "
                    f"here (started {time.strftime('%Y-%m-%dT%H:%M:%S')}, process "
                    f"{os.getpid()}); if that process is gone, the run was interrupted and "
                    "this folder is not a result\n", encoding="utf-8")
            except OSError as exc:
                shutil.rmtree(tmp, ignore_errors=True)
                raise OutputError(f"cannot write into {parent}: {exc.strerror}") from None
        except BaseException:
            self.lock.release()
            raise
        self.tmp = tmp

    # -- the work -----------------------------------------------------------------------
    def __enter__(self) -> Path:
        if self.tmp is None:
            self.check()
        assert self.tmp is not None
        return self.tmp

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            self.discard()
            if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError):
                raise OutputWriteError(exc.errno or 0, os_error_message(exc, self.out)
                                       ) from exc
            return
        tmp = self.tmp
        assert tmp is not None
        try:
            self._finish(tmp)
        except OSError as e:
            self.discard()
            raise OutputWriteError(e.errno or 0, os_error_message(e, self.out)) from e
        finally:
            if self.lock is not None:
                self.lock.release()

    def discard(self) -> None:
        """Remove the temporary folder and release the lock (a check whose work is not
        started after all, or work that failed)."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        if self.lock is not None:
            self.lock.release()

    def _finish(self, tmp: Path) -> None:
        (tmp / _INCOMPLETE).unlink()
        files = {}
        for p in sorted(tmp.rglob("*")):
            if p.is_file():
                rel = p.relative_to(tmp).as_posix()
                if rel != MANIFEST:
                    files[rel] = {"bytes": p.stat().st_size, "sha256": sha256_file(p)}
        from aphi import __version__

        manifest = {"kind": self.kind, "name": self.name, "status": "complete",
                    "aphi": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
                    **self.info, "files": files}
        atomic_write_text(tmp / MANIFEST, json.dumps(manifest, indent=2))
        out = self.out
        why = self._describe()       # something foreign may have appeared during the work
        if why:
            self.tmp = None
            raise OutputError(f"the result is complete but was not moved into place: {why}; "
                              f"it is kept in {tmp}")
        old_files = (read_manifest(out) or {"files": {}})["files"] if out.exists() else {}
        old = out.parent / f".{out.name}.replaced-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            if out.exists():
                os.rename(out, old)
            try:
                os.rename(tmp, out)
            except OSError:
                if old.exists():
                    os.rename(old, out)
                raise
        except OSError as exc:
            self.tmp = None
            raise OutputError(f"the result is complete but could not be moved into {out} "
                              f"({exc.strerror}); it is kept in {tmp}") from None
        self.tmp = None
        if old.exists():
            left = remove_listed(old, old_files)
            if left:
                raise OutputError(f"{out} was replaced, but {old} (the earlier output) holds "
                                  f"entries aphi did not write ({_listing(left)}): they are "
                                  "kept there")

