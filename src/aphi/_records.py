"""Records of the compiled loop: one small named tuple per component, defined next to its
kernels (``Body`` in :mod:`aphi.model.plant`, ``Rotors`` in :mod:`aphi.model.rotors`, ...).

A component's record for one vehicle holds numbers and small arrays; the batch of a run holds
the same record with a leading vehicle axis on every field (:func:`stack`), and each
component's ``*_at(batch, i)`` kernel takes vehicle ``i``'s record out of it (views, made once
per call of the loop, not per step). Adding a parameter touches its config model, its record
and the record's builder only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np

__all__ = ["stack"]

T = TypeVar("T")


def _stack_field(values: Sequence[Any]) -> np.ndarray:
    first = values[0]
    if isinstance(first, bool | np.bool_ | int | np.integer):
        return np.ascontiguousarray(np.array(values, dtype=np.int64))
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    shape = tuple(max(1, max(a.shape[d] for a in arrays)) for d in range(arrays[0].ndim))
    out = np.zeros((len(arrays), *shape))
    index: tuple[Any, ...]
    for i, a in enumerate(arrays):
        index = (i, *[slice(0, s) for s in a.shape])
        out[index] = a                          # zero-padded (the records' counts say how far)
    return np.ascontiguousarray(out)


def stack(records: Sequence[T]) -> T:
    """The batch of one component: each field stacked along a new first (vehicle) axis;
    arrays of different lengths are padded with zeros (the records carry their counts)."""
    cls = type(records[0])
    fields = cls._fields  # type: ignore[attr-defined]
    return cls(*[_stack_field([getattr(r, f) for r in records]) for f in fields])
