"""The configuration's building blocks: validated number types (3-vectors, 3x3 and
positive-definite matrices, finite and positive floats) and the strict base model every
section derives from. Shared by every configuration module (:mod:`aphi.config.models`,
:mod:`aphi.config.control`)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    ValidationInfo,
)

__all__ = [
    "FiniteFloat", "Matrix3", "NonNegFloat", "PositiveFloat", "SpdMatrix3", "StateSource",
    "StrictModel", "Vector3", "Vector6", "WrenchSource", "nonnegative_vector",
    "require_rotation", "require_spd",
]


def _as_matrix3(value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise ValueError(f"expected 3 numbers (a diagonal) or a 3x3 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("contains a non-finite number")
    return arr


def _as_vector(value: object, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:                       # a single number: the same on every axis
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"expected {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("contains a non-finite number")
    return arr


def _to_list(a: np.ndarray) -> list:
    return np.asarray(a).tolist()


Matrix3 = Annotated[
    np.ndarray, BeforeValidator(_as_matrix3), PlainSerializer(_to_list, return_type=list)
]


def _spd_field(v: np.ndarray, info: ValidationInfo) -> np.ndarray:
    return require_spd(info.field_name or "matrix", v)


SpdMatrix3 = Annotated[
    np.ndarray,
    BeforeValidator(_as_matrix3),
    AfterValidator(_spd_field),
    PlainSerializer(_to_list, return_type=list),
]
"""A symmetric positive-definite 3x3 matrix (3 numbers: its diagonal)."""
Vector3 = Annotated[
    np.ndarray,
    BeforeValidator(lambda v: _as_vector(v, 3)),
    PlainSerializer(_to_list, return_type=list),
]
Vector6 = Annotated[
    np.ndarray,
    BeforeValidator(lambda v: _as_vector(v, 6)),
    PlainSerializer(_to_list, return_type=list),
]
def _true_name(v: object) -> object:
    """The option named ``"true"`` (the true wrench or state) also from a TOML boolean:
    ``--set sensing.state_source=true`` reads ``true`` as a boolean."""
    return "true" if v is True else v


WrenchSource = Annotated[Literal["true", "ft_sensor", "observer", "momentum_observer"],
                         BeforeValidator(_true_name)]
StateSource = Annotated[Literal["true", "estimated"], BeforeValidator(_true_name)]
PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


def require_spd(name: str, a: np.ndarray) -> np.ndarray:
    """Raise ValueError unless ``a`` is symmetric positive definite."""
    scale = max(1.0, float(np.max(np.abs(a))))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} must be symmetric (got {a.tolist()})")
    eig = np.linalg.eigvalsh(0.5 * (a + a.T))
    if eig[0] <= 0.0:
        raise ValueError(f"{name} must be positive definite (eigenvalues {eig.tolist()})")
    return a


def nonnegative_vector(name: str, v: np.ndarray) -> np.ndarray:
    """Raise ValueError unless every entry of ``v`` is ``>= 0``."""
    if np.any(v < 0.0):
        raise ValueError(f"{name} must be >= 0, got {v.tolist()}")
    return v


def require_rotation(name: str, a: np.ndarray) -> np.ndarray:
    """Raise ValueError unless ``a`` is a proper rotation matrix (orthonormal, det +1)."""
    if not np.allclose(a @ a.T, np.eye(3), atol=1e-6) or np.linalg.det(a) < 0.0:
        raise ValueError(
            f"{name} must be a rotation matrix (orthonormal with determinant +1), "
            f"got det={np.linalg.det(a):.6g}, |R R^T - I|={np.abs(a @ a.T - np.eye(3)).max():.3g}"
        )
    return a


class StrictModel(BaseModel):
    """Base: unknown keys are errors, values are validated on assignment too; each field's
    docstring is its description (the template of ``aphi config init`` is made from it)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False,
                              arbitrary_types_allowed=True, allow_inf_nan=False,
                              use_attribute_docstrings=True)
