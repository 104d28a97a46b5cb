"""Argument checks shared by the Python wrappers of the compiled kernels."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["as_vector"]


def as_vector(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` as a contiguous float64 ``(n,)`` array; ValueError naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains a non-finite number: {arr.tolist()}")
    return np.ascontiguousarray(arr)
