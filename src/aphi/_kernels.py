"""Tiny kernels shared by the compiled loop's modules: copies and 3x3 linear algebra that
allocates nothing.

The kernels of the step are compiled without numba's reference counting (``_nrt=False``: they
allocate nothing and work on arrays their callers own). Numba's array-to-array slice
assignment (``a[:] = b``) needs that runtime for its overlap check, so the step copies with
:func:`copy_into` instead.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["copy_into", "inv3", "sym_eig3"]


@njit(cache=True, _nrt=False, inline="always")
def copy_into(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[i] = src[i]`` for the length of ``dst`` (1-D arrays)."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit(cache=True, _nrt=False)
def inv3(A: np.ndarray, out: np.ndarray) -> None:
    """``out = A^-1`` of a 3x3 matrix by the adjugate (``A`` invertible)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    out[0, 0] = c00 / det
    out[1, 0] = c01 / det
    out[2, 0] = c02 / det
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) / det
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) / det
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det


@njit(cache=True, _nrt=False)
def sym_eig3(S: np.ndarray, lam: np.ndarray, V: np.ndarray, W: np.ndarray) -> None:
    """Eigen-decomposition ``S = V diag(lam) V^T`` of a symmetric 3x3 matrix by cyclic Jacobi
    rotations (to round-off; ``W``: a 3x3 scratch that ends as ``diag(lam)``)."""
    for i in range(3):
        for j in range(3):
            W[i, j] = 0.5 * (S[i, j] + S[j, i])
            V[i, j] = 1.0 if i == j else 0.0
    for _ in range(32):
        off = W[0, 1] * W[0, 1] + W[0, 2] * W[0, 2] + W[1, 2] * W[1, 2]
        scale = W[0, 0] * W[0, 0] + W[1, 1] * W[1, 1] + W[2, 2] * W[2, 2]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if W[p, q] == 0.0:
                    continue
                theta = (W[q, q] - W[p, p]) / (2.0 * W[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):               # W <- J^T W J
                    wkp, wkq = W[k, p], W[k, q]
                    W[k, p] = c * wkp - s * wkq
                    W[k, q] = s * wkp + c * wkq
                for k in range(3):
                    wpk, wqk = W[p, k], W[q, k]
                    W[p, k] = c * wpk - s * wqk
                    W[q, k] = s * wpk + c * wqk
                for k in range(3):               # V <- V J
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(3):
        lam[i] = W[i, i]
