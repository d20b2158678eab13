"""A symmetric positive definite banded system solved by Cholesky factorisation (a kernel: arrays in and out).

The nonlocal fluidity fit solves one system per evaluation of its residual, hundreds of times a fit and a
fit per bootstrap resample, on a few hundred to a few thousand elements whose stencil, ordered by reverse
Cuthill-McKee, has a band of 10 to 60. scipy's banded Cholesky (LAPACK ``pbtrf``) calls a threaded BLAS,
which on a machine whose cores are busy (a simulation beside the analysis) took 100 ms for what one
thread does in 0.15 ms (measured on the paper tall silo's 900 elements); this kernel runs on the calling
thread, deterministic, in time n u^2 (``fastmath``: its inner products may be summed in SIMD lanes).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["band_cholesky_solve"]


@njit(cache=True, nogil=True, fastmath=True)
def band_cholesky_solve(low: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x of A x = rhs, A symmetric positive definite with half-bandwidth u, given as ``low`` (n, u + 1):
    low[i, m] = A[i, i - u + m] (row i's entries from column i - u to the diagonal; entries of columns
    below 0 ignored). Returns an empty array where A is not positive definite (a pivot <= 0)."""
    n, w = low.shape
    u = w - 1
    factor = np.zeros_like(low)  # factor[i, m] = L[i, i - u + m] of A = L L^T
    for i in range(n):
        q0 = max(0, i - u)
        for m in range(max(0, u - i), w):
            k = i - u + m
            s = low[i, m]
            for q in range(q0, k):
                s -= factor[i, q - i + u] * factor[k, q - k + u]
            if k == i:
                if not s > 0.0:
                    return np.empty(0)
                factor[i, u] = math.sqrt(s)
            else:
                factor[i, m] = s / factor[k, u]
    x = rhs.copy()
    for i in range(n):  # L y = rhs
        s = x[i]
        for q in range(max(0, i - u), i):
            s -= factor[i, q - i + u] * x[q]
        x[i] = s / factor[i, u]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = x[i]
        for r in range(i + 1, min(n, i + u + 1)):
            s -= factor[r, i - r + u] * x[r]
        x[i] = s / factor[i, u]
    return x
