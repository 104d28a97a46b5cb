"""Argument checks shared by the Python wrappers of the compiled kernels: every public entry
point checks the shape and finiteness of what it is given, and refuses to return a
non-finite result (the kernels themselves never check)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["as_attitude", "as_finite", "as_vector", "require_finite"]


def as_vector(name: str, value: Any, n: int, finite: bool = True) -> np.ndarray:
    """``value`` as a contiguous float64 ``(n,)`` array; ValueError naming ``name`` otherwise
    (a wrong length, text, or a non-finite entry unless ``finite`` is False)."""
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {np.shape(value)}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains a non-finite number: {arr.tolist()}")
    return np.ascontiguousarray(arr)


def as_attitude(name: str, value: Any) -> np.ndarray:
    """ZYX Euler angles ``[phi, theta, psi]`` (rad): 3 finite numbers away from the
    ``theta = +-pi/2`` singularity (:class:`~aphi.model.frames.SingularAttitudeError`)."""
    from aphi.model.frames import check_attitude

    eta = as_vector(name, value, 3)
    check_attitude(eta, name)
    return eta


def as_finite(name: str, value: Any) -> float:
    """A finite number; ValueError naming ``name`` otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def require_finite(what: str, value: np.ndarray) -> np.ndarray:
    """FloatingPointError if ``value`` holds a non-finite number (inputs too large for
    float64, e.g.): a result that would be NaN or inf is never returned."""
    if not np.all(np.isfinite(value)):
        raise FloatingPointError(f"{what} produced a non-finite result {np.asarray(value).tolist()}"
                                 "; refusing to return it (are the inputs physically "
                                 "plausible?)")
    return value
