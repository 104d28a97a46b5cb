"""Keep numba's on-disk kernel cache consistent with the package sources.

numba's ``cache=True`` keys a function's cache on its own file only: a kernel that calls a
kernel of another module keeps its compiled copy of the old callee when only the callee's
file changes. At import we hash every source file of the package that defines kernels and,
when the hash differs from the one stored beside the caches, drop all of the package's
cached kernels.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

_ROOT = Path(__file__).resolve().parent
_STAMP = "aphi-kernels.sha256"
_KERNEL_LINE = re.compile(rb"^(@njit|# aphi-kernel-constants)", re.MULTILINE)
"""A line that makes a module part of the digest: a kernel's decorator, or the comment that
says kernels read the module's constants or record classes (a string that only mentions
``@njit``, as the code generator's templates do, does not count)."""


def sources_digest() -> str:
    """Hash of the modules that define compiled kernels and of those that say (by the
    comment ``aphi-kernel-constants``) that kernels read their module-level constants or
    record classes at compile time."""
    h = hashlib.sha256()
    for path in sorted(_ROOT.rglob("*.py")):
        text = path.read_bytes()
        if _KERNEL_LINE.search(text) is None:
            continue
        h.update(str(path.relative_to(_ROOT)).encode())
        h.update(text)
    return h.hexdigest()


def _cache_root() -> Path:
    """Where the stamps live: the package, or its path mirrored below ``NUMBA_CACHE_DIR``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / str(_ROOT).lstrip(os.sep)
    return _ROOT


def _kernel_cache_dirs() -> list[Path]:
    """The folders numba writes this package's kernels to: beside the sources (``__pycache__``
    of every package folder), or, with ``NUMBA_CACHE_DIR``, one folder per source folder
    directly below it, named by numba's rule (the folder's name and a hash of its path), so
    that only this package's are touched."""
    folders = sorted({p.parent for p in _ROOT.rglob("*.py")})
    if not os.environ.get("NUMBA_CACHE_DIR"):
        return [d / "__pycache__" for d in folders]
    from numba.core.caching import UserProvidedCacheLocator

    base = Path(os.environ["NUMBA_CACHE_DIR"])
    return [base / UserProvidedCacheLocator.get_suitable_cache_subpath(str(d / "_.py"))
            for d in folders]


def cache_stamp_dir() -> Path | None:
    """The folder of the cache's stamps, or None where it cannot be written."""
    d = _cache_root() / "__pycache__"
    return d if d.is_dir() and os.access(d, os.W_OK) else None


def ensure_fresh_kernel_cache() -> None:
    """Delete stale ``*.nbi``/``*.nbc`` files of this package if the sources changed."""
    cache_root = _cache_root()
    try:
        digest = sources_digest()
        stamp = cache_root / "__pycache__" / _STAMP
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        for folder in _kernel_cache_dirs():
            for pattern in ("*.nbi", "*.nbc"):
                for f in folder.glob(pattern):
                    f.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        # read-only install: numba then cannot write caches either; nothing to keep fresh
        return
