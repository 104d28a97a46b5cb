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
import json
import os
import secrets
import shutil
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from aphi._atomic import atomic_write_bytes, atomic_write_text
from aphi.report.ownership import (
    MANIFEST,
    OutputError,
    OutputWriteError,
    _listing,
    _walk,
    check_destination,
    enclosing_output,
    foreign_entries,
    free_space,
    os_error_message,
    read_manifest,
    remove_listed,
    sha256_file,
    verify_manifest,
)

__all__ = ["LOCK_SUFFIX", "MANIFEST", "FolderLock", "OutputError", "OutputFolder",
           "OutputWriteError", "atomic_write_bytes", "atomic_write_text", "check_destination",
           "enclosing_output", "foreign_entries", "free_space", "os_error_message",
           "pid_alive", "read_manifest", "remove_listed", "save_figure", "sha256_file",
           "verify_manifest"]


LOCK_SUFFIX = ".aphi-lock"


_INCOMPLETE = "INCOMPLETE"


def save_figure(fig: Any, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically (rendered in memory, then one rename)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    atomic_write_bytes(path, buf.getvalue())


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
