"""Eigenvalues and eigenvectors of many symmetric 3 x 3 matrices (numba kernel: arrays in, arrays out).

numpy's ``eigh`` calls LAPACK once per matrix, about 2 us each for a 3 x 3; a grid of 2,000
elements needs four such decompositions per frame. The cyclic Jacobi method here does the same
in a few hundred nanoseconds, to the same accuracy: each rotation is orthogonal to round-off, and
the sweeps stop when the off-diagonal part is below round-off of the diagonal (or exactly zero).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["sym_eigh3", "sym_eigvalsh3"]


@nb.njit(cache=True, nogil=True)
def _eigh_all(A, w, V):
    """Decompose each symmetric A[n] (its upper triangle is read): w[n] ascending, V[n] columns."""
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    for n in range(A.shape[0]):
        # scaled by a power of two near the largest entry (exact), so that the squares below neither
        # overflow nor underflow
        big = 0.0
        for i in range(3):
            for j in range(i, 3):
                big = max(big, abs(A[n, i, j]))
        scale = 1.0
        if big > 0.0 and big < math.inf:
            scale = math.ldexp(1.0, math.frexp(big)[1])
        for i in range(3):
            for j in range(3):
                a[i, j] = A[n, min(i, j), max(i, j)] / scale
                v[i, j] = 1.0 if i == j else 0.0
        for _sweep in range(32):
            off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
            diag = a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]
            if off == 0.0 or off <= 1e-36 * diag:
                break
            for pair in range(3):
                p = 0 if pair < 2 else 1
                q = 1 if pair == 0 else 2
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                # a <- R^T a R with the rotation R in the (p, q) plane that zeroes a[p, q]
                for k in range(3):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(3):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(3):
                    vkp = v[k, p]
                    vkq = v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
        # ascending order; ties keep their diagonal order
        i0, i1, i2 = 0, 1, 2
        if a[i1, i1] < a[i0, i0]:
            i0, i1 = i1, i0
        if a[i2, i2] < a[i1, i1]:
            i1, i2 = i2, i1
            if a[i1, i1] < a[i0, i0]:
                i0, i1 = i1, i0
        for col in range(3):
            src = i0 if col == 0 else (i1 if col == 1 else i2)
            w[n, col] = a[src, src] * scale
            for k in range(3):
                V[n, k, col] = v[k, src]


def sym_eigh3(A):
    """Eigenvalues (ascending, (..., 3)) and unit eigenvectors (columns, (..., 3, 3)) of symmetric A.

    Like ``numpy.linalg.eigh`` for finite (..., 3, 3) input; only the upper triangle is read.
    """
    A = np.ascontiguousarray(A, dtype=np.float64)
    if A.shape[-2:] != (3, 3):
        raise ValueError(f"sym_eigh3: expected (..., 3, 3) matrices, got shape {A.shape}")
    flat = A.reshape(-1, 3, 3)
    w = np.empty((flat.shape[0], 3))
    V = np.empty((flat.shape[0], 3, 3))
    _eigh_all(flat, w, V)
    return w.reshape(A.shape[:-1]), V.reshape(A.shape)


def sym_eigvalsh3(A):
    """Eigenvalues (ascending, (..., 3)) of symmetric A; see :func:`sym_eigh3`."""
    return sym_eigh3(A)[0]
