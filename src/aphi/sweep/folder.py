"""A sweep's output folder: written in place (finished chunks are kept for ``--resume``), owned
through its manifest and used by one process at a time.

Unlike a run's folder, a sweep's folder grows while it works, so its ``manifest.json`` is kept
current: a file is listed (with the SHA-256 of the bytes about to be written) *before* it is
written, so a kill between the two leaves a listed file that is missing or damaged (recomputed
on ``--resume``), never an unlisted one. Everything in the folder that the manifest does not
list, hidden entries included, makes aphi refuse the folder before any work; so does a listed
file other than a chunk that changed since aphi wrote it. A chunk whose bytes do not match its
checksum is named and recomputed on ``--resume``. The folder is locked
(:class:`aphi.report.outputs.FolderLock`) for the whole sweep.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import time
from pathlib import Path
from typing import Any

from aphi.config.loader import ConfigError
from aphi.report.outputs import (
    MANIFEST,
    FolderLock,
    OutputError,
    atomic_write_bytes,
    check_destination,
    foreign_entries,
    pid_alive,
    read_manifest,
    sha256_file,
)

__all__ = ["DesignFolder", "SweepFolder"]

_TMP = re.compile(r"^(?:chunks/)?\.[^/]+\.tmp-(\d+)-[0-9a-f]{6}$")
_CHUNK = re.compile(r"^chunks/chunk_\d{5,}\.parquet$")


class SweepFolder:
    """The output folder ``out`` of the sweep ``name``.

    Parameters
    ----------
    out : Path
        The folder (created if missing).
    name : str
        The sweep's name (recorded in the manifest).
    """

    KIND = "sweep"
    WORK: re.Pattern[str] = _CHUNK
    """The files that hold finished work (continued with ``--resume``)."""
    SUBDIRS: tuple[str, ...] = ("chunks",)

    def __init__(self, out: Path, name: str) -> None:
        self.out = Path(out)
        self.name = name
        self.lock = FolderLock(self.out)
        self.manifest: dict[str, Any] = {"kind": self.KIND, "name": name,
                                         "status": "running", "files": {}}

    # -- before the work ------------------------------------------------------------------
    def open(self, resume: bool, spec_json: str) -> None:
        """Check the folder and take its lock (:class:`ConfigError` naming the problem); a
        folder refused is left as it was (one this call created is removed again)."""
        try:
            self.out = check_destination(self.out, "--out")
        except OutputError as exc:
            raise ConfigError(str(exc)) from None
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create {self.out.parent}: {exc.strerror}") from None
        try:
            self.lock.acquire()
        except OutputError as exc:
            raise ConfigError(str(exc)) from None
        existed = self.out.exists()
        try:
            if existed:
                self._check(resume, spec_json)
            self.out.mkdir(exist_ok=True)
            probe = self.out / f".write-probe-{os.getpid()}-{time.time_ns()}"
            probe.write_bytes(b"")
            probe.unlink()
            for sub in self.SUBDIRS:
                (self.out / sub).mkdir(exist_ok=True)
        except BaseException as exc:
            if not existed:
                for d in (*(self.out / sub for sub in self.SUBDIRS), self.out):
                    with contextlib.suppress(OSError):
                        d.rmdir()
            self.close()
            if isinstance(exc, OSError):
                raise ConfigError(f"cannot write into {self.out}: {exc.strerror}") from None
            raise

    def _check(self, resume: bool, spec_json: str) -> None:
        out = self.out
        man = read_manifest(out)
        if man is None:
            entries = sorted(p.name for p in out.iterdir())
            if entries:
                raise ConfigError(
                    f"{out} is not empty and holds no {self.KIND} of this aphi (no {MANIFEST}; it "
                    f"holds {', '.join(entries[:8])}); aphi writes only into folders it owns: "
                    "choose a new or empty folder for --out")
            return
        if man.get("kind") != self.KIND:
            raise ConfigError(f"{out} holds the {man.get('kind')} output of "
                              f"{man.get('name')!r}, not a {self.KIND}; choose another --out")
        files = man["files"]
        pending = {k: v for k, v in files.items() if v is None or self.WORK.match(k)}
        checked = {k: v for k, v in files.items() if k not in pending}
        foreign = foreign_entries(out, checked)
        foreign = [f for f in foreign if f not in pending and f.rstrip("/") not in self.SUBDIRS]
        foreign = [f for f in foreign if not self._stale_tmp(f)]
        if foreign:
            raise ConfigError(f"{out} holds entries that aphi did not write: "
                              f"{', '.join(foreign[:8])}; move them out or choose another "
                              "--out (aphi writes only into folders it owns)")
        has_chunks = any(self.WORK.match(k) and (out / k).is_file() for k in files)
        if has_chunks and not resume:
            raise ConfigError(f"{out} already holds a {self.KIND}; pass --resume to continue "
                              "it or choose another --out")
        try:
            old = json.loads((out / "spec.json").read_text("utf-8"))
        except (OSError, ValueError):
            old = None
        if resume and has_chunks and self._as_now(old) != json.loads(spec_json):
            raise ConfigError(f"{out} holds a different {self.KIND} spec; cannot resume it "
                              "with this one (choose another --out)")
        self.manifest = {**man, "status": "running"}

    def _as_now(self, old: Any) -> Any:
        """The stored spec ``old`` as this version of aphi reads it (a sweep's: as stored)."""
        return old

    def _stale_tmp(self, rel: str) -> bool:
        """A temporary file of an atomic write by a process that is gone: removed."""
        m = _TMP.match(rel)
        if m is None or pid_alive(int(m.group(1))):
            return False
        with contextlib.suppress(OSError):
            (self.out / rel).unlink()
        return True

    # -- the work -------------------------------------------------------------------------
    def _save_manifest(self) -> None:
        atomic_write_bytes(self.out / MANIFEST,
                           json.dumps(self.manifest, indent=2).encode("utf-8"))

    def write(self, rel: str, data: bytes) -> None:
        """List ``rel`` with the checksum of ``data``, then write it atomically."""
        self.manifest["files"][rel] = {"bytes": len(data),
                                       "sha256": hashlib.sha256(data).hexdigest()}
        self._save_manifest()
        atomic_write_bytes(self.out / rel, data)

    def will_write(self, rel: str) -> None:
        """List ``rel`` before another function writes it (its checksum follows with
        :meth:`wrote`)."""
        self.manifest["files"][rel] = None
        self._save_manifest()

    def wrote(self, rel: str) -> None:
        """Record the checksum of ``rel``, written since :meth:`will_write`."""
        p = self.out / rel
        self.manifest["files"][rel] = {"bytes": p.stat().st_size, "sha256": sha256_file(p)}
        self._save_manifest()

    def remove(self, rel: str) -> None:
        """Delete an aphi file of the folder and forget it."""
        if rel in self.manifest["files"]:
            (self.out / rel).unlink(missing_ok=True)
            del self.manifest["files"][rel]
            self._save_manifest()

    def intact(self, rel: str) -> bool:
        """Whether ``rel`` exists and its bytes match the checksum listed for it."""
        info = self.manifest["files"].get(rel)
        p = self.out / rel
        if not isinstance(info, dict) or not p.is_file():
            return False
        return p.stat().st_size == info["bytes"] and sha256_file(p) == info["sha256"]

    def has(self, rel: str) -> bool:
        return rel in self.manifest["files"] and (self.out / rel).is_file()

    def complete(self) -> None:
        """Mark the sweep complete (after the summary)."""
        self.manifest["status"] = "complete"
        self._save_manifest()

    def close(self) -> None:
        """Release the folder's lock."""
        self.lock.release()


class DesignFolder(SweepFolder):
    """The output folder ``out`` of the design study ``name`` (``aphi design``): as a sweep's,
    with the study's SQLite database (``study.db`` and its rollback journal, which changes
    while the study runs) as the work ``--resume`` continues.

    Parameters
    ----------
    out : Path
        The folder (created if missing).
    name : str
        The study's name (recorded in the manifest).
    """

    KIND = "design"
    WORK = re.compile(r"^study\.db(?:-journal)?$")
    SUBDIRS = ()

    def _as_now(self, old: Any) -> Any:
        """The stored spec with the entries added since it was written at their defaults
        (each default leaves the search as it was before the entry existed), so a study started
        by an earlier aphi resumes; one that does not validate is returned as stored (and
        differs)."""
        from aphi.design.spec import spec_as_now

        return spec_as_now(old)
