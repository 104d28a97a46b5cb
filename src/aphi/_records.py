"""Records of the compiled loop: one small named tuple per component, defined next to its
kernels (``Body`` in :mod:`aphi.model.plant`, ``Rotors`` in :mod:`aphi.model.rotors`, ...).

A component's record for one vehicle holds numbers and small arrays; the batch of a run holds
the same record with a leading vehicle axis on every field (:func:`stack`). The same class
serves both: the kernels that take vehicle ``i``'s record out of a batch (views, made once
per call of the loop, not per step) are generated from the field lists into
:mod:`aphi.sim.views` (``python -m aphi._codegen``; a test fails when it is stale), so each
field list is written once, in its class. Adding a parameter touches its config model, its
record and the record's builder only.

Arrays whose shape and dtype the loop allocates (the state, the step's scratch) say so in
their annotation, ``Annotated[np.ndarray, Field(shape, dtype)]``: :func:`allocate` builds a
batch of them from that one declaration.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar, cast, get_args, get_type_hints

import numpy as np

__all__ = ["Field", "allocate", "array_fields", "from_config", "stack"]

T = TypeVar("T")


def _stack_field(values: Sequence[Any]) -> Any:
    first = values[0]
    if hasattr(first, "_fields"):               # a record of records (SimParams.laws)
        return stack(values)
    if isinstance(first, bool | np.bool_ | int | np.integer):
        return np.ascontiguousarray(np.array(values, dtype=np.int64))
    if all(v is first for v in values):         # one record repeated (a benchmark's batch)
        a = np.asarray(first, dtype=np.float64)
        if all(a.shape):
            return np.repeat(a[None], len(values), axis=0)      # a writable copy
    arrays = [np.asarray(v, dtype=np.float64) for v in values]
    if all(a.shape == arrays[0].shape for a in arrays) and all(arrays[0].shape):
        return np.stack(arrays)                 # one shape, none empty: a contiguous copy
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


@functools.cache
def _hints(cls: type) -> tuple[tuple[str, Any], ...]:
    """``cls``'s resolved field types, once per class (resolving them costs some 100 us a
    vehicle, a tenth of building a batch's records)."""
    return tuple(get_type_hints(cls).items())


def from_config(cls: type[T], cfg: Any, scenario: Any) -> T:
    """One vehicle's record of records ``cls`` (:class:`~aphi.sim.params.SimParams`): each
    field's record built by its class's own ``from_config(cfg, scenario)``, which lives next
    to the component's kernels, in the order ``cls`` declares them.

    Parameters
    ----------
    cls : type
        A ``NamedTuple`` whose fields are component records, each with a ``from_config``
        class method.
    cfg : AphiConfig
        The vehicle's validated configuration.
    scenario : Scenario
        What it flies (reference, scheduled wrenches, ceiling, logging interval).
    """
    records = []
    for name, rec in _hints(cast(type, cls)):
        build = getattr(rec, "from_config", None)
        if build is None:
            raise TypeError(f"{cls.__name__}.{name}: {rec.__name__} has no from_config")
        records.append(build(cfg, scenario))
    return cls(*records)


@dataclass(frozen=True)
class Field:
    """Shape and dtype of one vehicle's array in a record the loop allocates.

    Parameters
    ----------
    shape : tuple of int or str
        The vehicle's shape; ``()`` is a scalar, held as an ``(n,)`` array in the batch and as
        a ``(1,)`` view for one vehicle (so kernels can write it). A string names a size the
        batch decides (for example ``"B"``, the estimator's delay line).
    dtype : str
        numpy dtype.
    holds : tuple of (str, tuple of str), optional
        For a state that holds parameters the loop changes (the scheduled gains): the
        parameter record (a field of :class:`~aphi.sim.params.SimParams`) and its fields,
        one per leading row of ``shape``. One vehicle's record then views these rows instead
        of the parameters (so nothing in the loop writes a parameter), and the state starts
        at the parameters' values.
    """

    shape: tuple[int | str, ...] = ()
    dtype: str = "f8"
    holds: tuple[str, tuple[str, ...]] | None = None

    @property
    def scalar(self) -> bool:
        """Whether one vehicle holds a single number (a ``(1,)`` view)."""
        return self.shape == ()


def array_fields(cls: type) -> dict[str, Field]:
    """Each field of the named tuple ``cls`` and its :class:`Field` (every field must have
    one)."""
    return dict(_array_fields(cls))


@functools.cache
def _array_fields(cls: type) -> tuple[tuple[str, Field], ...]:
    """:func:`array_fields`, resolved once per class (the simulator asks at every call)."""
    hints = get_type_hints(cls, include_extras=True)
    out: list[tuple[str, Field]] = []
    for name in cls._fields:  # type: ignore[attr-defined]
        meta = [a for a in get_args(hints[name])[1:] if isinstance(a, Field)]
        if len(meta) != 1:
            raise TypeError(f"{cls.__name__}.{name} needs an Annotated[..., Field(...)] type")
        out.append((name, meta[0]))
    return tuple(out)


def allocate(cls: type[T], n: int, sizes: Mapping[str, int] | None = None,
             **given: np.ndarray) -> T:
    """A batch of ``n`` vehicles of the record ``cls``: the arrays in ``given`` (checked
    against their declared shape and dtype) and zeros for every other field.

    Parameters
    ----------
    cls : type
        A named tuple whose fields are annotated with :class:`Field`.
    n : int
        Number of vehicles.
    sizes : mapping of str to int, optional
        The sizes the fields name by a string.
    **given : ndarray
        Initial values of fields that do not start at zero.
    """
    sizes = dict(sizes or {})
    spec = array_fields(cls)
    unknown = set(given) - set(spec)
    if unknown:
        raise TypeError(f"{cls.__name__} has no field {sorted(unknown)}")
    values = []
    for name, f in spec.items():
        shape = (n, *[sizes[d] if isinstance(d, str) else d for d in f.shape])
        if name in given:
            a = np.ascontiguousarray(given[name])
            if a.shape != shape or a.dtype != np.dtype(f.dtype):
                raise ValueError(f"{cls.__name__}.{name}: {a.dtype}{a.shape}, declared "
                                 f"{np.dtype(f.dtype)}{shape}")
        else:
            a = np.zeros(shape, dtype=f.dtype)
        values.append(a)
    return cls(*values)
