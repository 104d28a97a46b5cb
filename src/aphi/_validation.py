"""Argument checks shared by the Python wrappers of the compiled kernels: every public entry
point checks the shape and finiteness of what it is given, and refuses to return a
non-finite result (the kernels themselves never check)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["as_attitude", "as_finite", "as_vector", "number_in", "real_array", "require_finite"]


def real_array(name: str, value: Any, what: str) -> np.ndarray:
    """``value`` as an array of real numbers (no text, booleans, complex numbers or
    objects); ValueError naming ``name`` otherwise."""
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if arr.dtype.kind not in "iuf":
        kind = {"c": "complex numbers", "b": "booleans", "U": "text", "S": "text",
                "O": "objects or ragged lists"}.get(arr.dtype.kind, f"dtype {arr.dtype}")
        raise ValueError(f"{name} must be {what}, got {kind} ({value!r})")
    return arr


def as_vector(name: str, value: Any, n: int, finite: bool = True) -> np.ndarray:
    """``value`` as a contiguous float64 ``(n,)`` array; ValueError naming ``name`` otherwise:
    any other shape (a ``(3, 2)`` or ``(6, 1)`` array is refused, not flattened), text,
    booleans, complex numbers, or a non-finite entry unless ``finite`` is False."""
    arr = real_array(name, value, f"{n} real numbers")
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {arr.shape}")
    arr = arr.astype(np.float64)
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
    arr = real_array(name, value, "a real number")
    if arr.shape != ():
        raise ValueError(f"{name} must be one number, got shape {arr.shape}")
    v = float(arr)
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


def number_in(low: float, high: float, what: str) -> Any:
    """An ``argparse`` type: a finite number in ``[low, high]`` (the examples' arguments),
    refused with a message naming ``what`` otherwise."""
    import argparse

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and low <= v <= high):
            raise argparse.ArgumentTypeError(f"{what} must be in [{low:g}, {high:g}], "
                                             f"got {text}")
        return v

    return parse
