"""Output folders that are complete or absent: atomic files and atomic run folders.

A run (``aphi run``, ``aphi reproduce``) writes into a fresh folder beside its destination,
``.NAME.incomplete-PID-TOKEN``, and moves it into place only once everything is written, with
a ``manifest.json`` (what produced it, and the size and SHA-256 of every file) written last.
So at every instant the destination holds either the previous complete output or the new
complete one, never a mix; an interrupted run leaves the destination as it was (a hard kill
leaves a folder whose name says ``incomplete``, removed by the next run into the same place).

Before any work starts, :meth:`OutputFolder.check` refuses a destination that is a file, that
cannot be written or replaced (permissions, an immutable or read-only folder), or that holds
something other than an earlier output of the same kind (another experiment's run, or files
that are not an aphi output): those are never mixed with, or silently replaced by, a new run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

__all__ = ["MANIFEST", "OutputError", "OutputFolder", "atomic_write_bytes",
           "atomic_write_text", "read_manifest", "save_figure", "verify_manifest"]

MANIFEST = "manifest.json"
_INCOMPLETE = "INCOMPLETE"


class OutputError(ValueError):
    """An output folder cannot be used; the message names the folder and the reason."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename:
    ``path`` is either its old content or the complete new one."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(3)}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def save_figure(fig: Any, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically (rendered in memory, then one rename)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    atomic_write_bytes(path, buf.getvalue())


def _sha256(path: Path) -> str:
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
    return data if isinstance(data, dict) else None


def verify_manifest(folder: Path) -> list[str]:
    """Problems of a finished output folder (missing, changed or unlisted files); empty if
    it is complete and unchanged."""
    man = read_manifest(folder)
    if man is None or man.get("status") != "complete":
        return [f"{folder}: no complete {MANIFEST}"]
    problems = []
    files = man.get("files", {})
    for rel, info in files.items():
        p = folder / rel
        if not p.is_file():
            problems.append(f"{rel}: missing")
        elif p.stat().st_size != info["bytes"] or _sha256(p) != info["sha256"]:
            problems.append(f"{rel}: changed since the run")
    for p in folder.rglob("*"):
        rel = p.relative_to(folder).as_posix()
        if p.is_file() and rel != MANIFEST and rel not in files:
            problems.append(f"{rel}: not part of the run")
    return problems


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputFolder:
    """The destination ``out`` of one output of ``kind`` (``"run"`` or ``"reproduce"``) named
    ``name`` (the experiment). Use :meth:`check` before the work, then ``with folder as tmp:``
    around it, writing into ``tmp``.

    ``legacy(folder)`` tells an output of the same kind written before manifests existed
    (e.g. a ``metrics.json`` of the same experiment): such a folder may be replaced too.
    """

    def __init__(self, out: Path, kind: str, name: str,
                 legacy: Callable[[Path], bool] | None = None) -> None:
        self.out = Path(out)
        self.kind = kind
        self.name = name
        self.legacy = legacy
        self.tmp: Path | None = None
        self.info: dict[str, Any] = {}
        """Extra fields for the manifest."""

    # -- checks before the work ---------------------------------------------------------
    def _describe(self) -> str | None:
        """Why ``out`` may not be replaced (None: it may)."""
        out = self.out
        if not out.exists():
            return None
        if not out.is_dir():
            return f"{out} is a file, not a folder"
        entries = [p for p in out.iterdir() if not p.name.startswith(".")]
        if not entries:
            return None
        man = read_manifest(out)
        if man is not None:
            if man.get("kind") == self.kind and man.get("name") == self.name:
                return None
            what = f"the {man.get('kind')} output of {man.get('name')!r}"
            return (f"{out} holds {what} (its {MANIFEST}); choose another --out or remove it "
                    f"first: outputs of different runs are never mixed")
        if self.legacy is not None and self.legacy(out):
            return None
        names = ", ".join(sorted(p.name for p in entries)[:5])
        return (f"{out} is not empty and is not an earlier output of {self.name!r} (it holds "
                f"{names}{', ...' if len(entries) > 5 else ''}); choose a new or empty folder "
                "for --out")

    def _cleanup_stale(self) -> None:
        parent = self.out.parent
        if not parent.is_dir():
            return
        for p in parent.glob(f".{self.out.name}.incomplete-*"):
            try:
                pid = int(p.name.rsplit("incomplete-", 1)[1].split("-")[0])
            except ValueError:
                continue
            if not _pid_alive(pid):
                shutil.rmtree(p, ignore_errors=True)

    def check(self) -> None:
        """Refuse an unusable destination (:class:`OutputError`) and create the temporary
        folder, so that a folder that cannot be written fails now, not after the work."""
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
        self._cleanup_stale()
        tmp = parent / f".{self.out.name}.incomplete-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            tmp.mkdir()
            (tmp / _INCOMPLETE).write_text(
                f"an aphi {self.kind} of {self.name!r} into {self.out} is being written here "
                f"(started {time.strftime('%Y-%m-%dT%H:%M:%S')}, process {os.getpid()}); if "
                "that process is gone, the run was interrupted and this folder is not a "
                "result\n", encoding="utf-8")
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise OutputError(f"cannot write into {parent}: {exc.strerror}") from None
        self.tmp = tmp

    # -- the work -----------------------------------------------------------------------
    def __enter__(self) -> Path:
        if self.tmp is None:
            self.check()
        assert self.tmp is not None
        return self.tmp

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        tmp = self.tmp
        assert tmp is not None
        if exc_type is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            self.tmp = None
            return
        self._finish(tmp)

    def discard(self) -> None:
        """Remove the temporary folder (a check whose work is not started after all)."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None

    def _finish(self, tmp: Path) -> None:
        (tmp / _INCOMPLETE).unlink()
        files = {}
        for p in sorted(tmp.rglob("*")):
            if p.is_file():
                rel = p.relative_to(tmp).as_posix()
                if rel != MANIFEST:
                    files[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        from aphi import __version__

        manifest = {"kind": self.kind, "name": self.name, "status": "complete",
                    "aphi": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
                    **self.info, "files": files}
        atomic_write_text(tmp / MANIFEST, json.dumps(manifest, indent=2))
        out = self.out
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
            raise OutputError(f"the run is complete but could not be moved into {out} "
                              f"({exc.strerror}); it is kept in {tmp}") from None
        self.tmp = None
        shutil.rmtree(old, ignore_errors=True)
