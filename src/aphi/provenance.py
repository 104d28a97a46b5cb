"""Where an output came from: the package versions, the git commit of the source (when it is
a checkout), the resolved configuration's hash and the command line.

Written into every ``metrics.json`` (``run.provenance``), every log's Parquet metadata and
every sweep's ``summary.json``, so a number can be traced to the code and the inputs that
produced it.
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

__all__ = ["PACKAGES", "config_sha256", "git_commit", "package_versions", "provenance"]

PACKAGES = ("aphi", "numpy", "scipy", "numba", "llvmlite", "pydantic", "mujoco", "pyarrow",
            "dask", "distributed", "matplotlib", "rosbags")
"""The packages whose versions are recorded (the ones whose behaviour reaches a number)."""


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str | None]:
    """Installed version of each of :data:`PACKAGES` (None where one is not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


@lru_cache(maxsize=1)
def git_commit() -> dict[str, Any] | None:
    """The commit of the source tree aphi was imported from, and whether it had changes
    (``{"commit": ..., "dirty": bool}``); None when it is not a git checkout, git is not
    installed or does not answer within 5 s."""
    src = Path(__file__).resolve().parents[1]
    root = src.parents[1]                  # the checkout holds src/aphi and pyproject.toml
    if src.parent.name != "src" or not (root / "pyproject.toml").is_file():
        return None                        # an installed copy (site-packages), not a checkout
    try:
        top = subprocess.run(["git", "-C", str(root), "rev-parse", "--show-toplevel"],
                             capture_output=True, text=True, timeout=5)
        if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root:
            return None                    # not the checkout's own repository
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no", "--", "src"],
                                capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(),
            "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}


def config_sha256(config: Any) -> str:
    """SHA-256 of a resolved configuration (an :class:`~aphi.config.AphiConfig` or its JSON
    dump) in canonical JSON: equal configurations give equal hashes."""
    data = config.model_dump(mode="json") if hasattr(config, "model_dump") else config
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def provenance(config: Any | None = None) -> dict[str, Any]:
    """The record of :mod:`this module <aphi.provenance>` for one output."""
    out: dict[str, Any] = {"versions": package_versions(), "git": git_commit(),
                           "command": list(sys.argv)}
    if config is not None:
        out["config_sha256"] = config_sha256(config)
    return out
