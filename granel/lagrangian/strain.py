"""Finite strain of Lagrangian granular elements (docs/physics.md, "Lagrangian granular elements").

At t = 0 the particles of each element are labelled. At a later frame their
positions (unwrapped across periodic axes) are fitted by an affine map

    x_p(t) = F X_p + c        (p = labelled particles of the element)

in the least-squares sense, then F is split by the polar decomposition
F = R U and the Hencky (logarithmic) strain is E = log U, |E| = sqrt(E:E).

Everything here is vectorised over a leading batch axis of elements E (and
over a padded particle axis P where particles are involved); arrays in, arrays
out, no I/O. Lengths are in units of d. Invalid elements (too few particles,
degenerate reference cloud, det F <= 0) come out as NaN rather than raising, so
that a whole batch can be processed at once.

Public functions
----------------
fit_deformation(X0, X, weights_mask) -> F (E,3,3), c (E,3), residual (E,), n (E,)
polar_decomposition(F) -> R (E,3,3), U (E,3,3)
hencky_strain(U) -> E (E,3,3)
strain_norm(E) -> (E,)
unwrap_positions(x, ids, reference_x, reference_ids, period, periodic) -> (M,3), (M,) bool
unwrap_step(x_prev_unwrapped, x_now_wrapped, period, periodic) -> (M,3)
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = [
    "MIN_PARTICLES",
    "DEGENERATE_RATIO",
    "fit_deformation",
    "polar_decomposition",
    "hencky_strain",
    "strain_norm",
    "unwrap_positions",
    "unwrap_step",
]

#: Fewest present particles for which an element's F is fitted (F has 9 + c 3 unknowns;
#: 4 non-coplanar points determine them exactly).
MIN_PARTICLES = 4
#: An element is degenerate (coplanar / collinear reference cloud) when the smallest
#: eigenvalue of C_XX is below this fraction of the largest.
DEGENERATE_RATIO = 1e-10


def _swapT(A):
    return np.swapaxes(A, -1, -2)


def fit_deformation(X0, X, weights_mask):
    """Least-squares affine fit x = F X0 + c over the present particles of each element.

    With m_p the mask, n = sum_p m_p, masked means
        Xbar = sum_p m_p X0_p / n,        xbar = sum_p m_p x_p / n,
    centred coordinates  dX_p = X0_p - Xbar,  dx_p = x_p - xbar,  and covariances
        C_XX = sum_p m_p dX_p dX_p^T / n,   C_xX = sum_p m_p dx_p dX_p^T / n,
    the minimiser of sum_p m_p |x_p - F X0_p - c|^2 is
        F = C_xX C_XX^-1,    c = xbar - F Xbar,
    and the residual is the rms misfit distance
        residual = sqrt( sum_p m_p |x_p - F X0_p - c|^2 / n )   (units d).

    Parameters
    ----------
    X0 : (E, P, 3) reference positions (t = 0), padded along P.
    X : (E, P, 3) positions at the later frame, unwrapped (see `unwrap_positions`);
        the same particle in the same slot as in X0.
    weights_mask : (E, P) bool, True where the particle is present in both frames.
        Values in absent slots are ignored (may be NaN).

    Returns
    -------
    F : (E, 3, 3) deformation gradient; NaN for invalid elements.
    c : (E, 3) translation; NaN for invalid elements.
    residual : (E,) rms fit distance; NaN for invalid elements.
    n : (E,) int, number of present particles.

    An element is invalid when n < 4 (`MIN_PARTICLES`) or its reference cloud is
    degenerate: lambda_min(C_XX) < 1e-10 lambda_max(C_XX) (coplanar, collinear or
    coincident particles), including lambda_max = 0.
    """
    X0 = np.asarray(X0, dtype=float)
    X = np.asarray(X, dtype=float)
    m = np.asarray(weights_mask, dtype=bool)
    if X0.ndim != 3 or X0.shape[-1] != 3 or X.shape != X0.shape or m.shape != X0.shape[:2]:
        raise InputError(f"expected X0, X (E,P,3) and mask (E,P); got {X0.shape}, {X.shape}, {m.shape}")
    n = m.sum(axis=1)
    w = m[..., None]
    X0m = np.where(w, X0, 0.0)
    Xm = np.where(w, X, 0.0)
    nn = np.maximum(n, 1)[:, None].astype(float)
    Xbar = X0m.sum(axis=1) / nn
    xbar = Xm.sum(axis=1) / nn
    dX = np.where(w, X0m - Xbar[:, None, :], 0.0)
    dx = np.where(w, Xm - xbar[:, None, :], 0.0)
    CXX = np.einsum("epi,epj->eij", dX, dX) / nn[..., None]
    CxX = np.einsum("epi,epj->eij", dx, dX) / nn[..., None]

    finite = np.isfinite(CXX).all(axis=(1, 2)) & np.isfinite(CxX).all(axis=(1, 2))
    CXX_safe = np.where(finite[:, None, None], CXX, np.eye(3))
    lam = np.linalg.eigvalsh(CXX_safe)  # ascending
    valid = finite & (n >= MIN_PARTICLES) & (lam[:, -1] > 0) & (lam[:, 0] >= DEGENERATE_RATIO * lam[:, -1])

    CXX_safe = np.where(valid[:, None, None], CXX_safe, np.eye(3))
    CxX_safe = np.where(valid[:, None, None], CxX, 0.0)
    # F C_XX = C_xX  <=>  C_XX F^T = C_xX^T  (C_XX symmetric)
    F = _swapT(np.linalg.solve(CXX_safe, _swapT(CxX_safe)))
    c = xbar - np.einsum("eij,ej->ei", F, Xbar)
    misfit = dx - np.einsum("eij,epj->epi", F, dX)  # = x - F X0 - c on present particles
    residual = np.sqrt(np.einsum("epi,epi->e", misfit, misfit) / nn[:, 0])

    F = np.where(valid[:, None, None], F, np.nan)
    c = np.where(valid[:, None], c, np.nan)
    residual = np.where(valid, residual, np.nan)
    return F, c, residual, n


def polar_decomposition(F):
    """Right polar decomposition F = R U, batched.

    With the eigen-decomposition F^T F = V diag(lambda_i) V^T (lambda_i > 0),
        U = V diag(sqrt lambda_i) V^T       (right stretch: symmetric positive definite),
        R = F U^-1 = F V diag(1/sqrt lambda_i) V^T   (rotation: R^T R = I, det R = +1).

    Parameters
    ----------
    F : (..., 3, 3) deformation gradients, typically (E, 3, 3).

    Returns
    -------
    R, U : (..., 3, 3). NaN where F contains NaN/inf or det F <= 0 (an inversion
    is not a physical deformation).
    """
    F = np.asarray(F, dtype=float)
    if F.shape[-2:] != (3, 3):
        raise InputError(f"expected (...,3,3), got {F.shape}")
    finite = np.isfinite(F).all(axis=(-1, -2))
    Fs = np.where(finite[..., None, None], F, np.eye(3))
    valid = finite & (np.linalg.det(Fs) > 0)
    Fs = np.where(valid[..., None, None], Fs, np.eye(3))
    C = _swapT(Fs) @ Fs
    lam, V = np.linalg.eigh(0.5 * (C + _swapT(C)))
    s = np.sqrt(np.clip(lam, np.finfo(float).tiny, None))
    VT = _swapT(V)
    U = (V * s[..., None, :]) @ VT
    Uinv = (V / s[..., None, :]) @ VT
    R = Fs @ Uinv
    U = 0.5 * (U + _swapT(U))
    nanmask = ~valid[..., None, None]
    return np.where(nanmask, np.nan, R), np.where(nanmask, np.nan, U)


def hencky_strain(U):
    """Hencky (logarithmic) strain E = log U, batched.

    With U = V diag(mu_i) V^T (U symmetric positive definite),
        E = V diag(log mu_i) V^T.
    For F = R U this is the Lagrangian Hencky strain; for coaxial stretches
    log(U1 U2) = log U1 + log U2, and a pure rotation (U = I) gives E = 0.

    Parameters
    ----------
    U : (..., 3, 3) symmetric positive definite stretch tensors (symmetrised here).

    Returns
    -------
    E : (..., 3, 3) symmetric; NaN where U has NaN/inf or a non-positive eigenvalue.
    """
    U = np.asarray(U, dtype=float)
    if U.shape[-2:] != (3, 3):
        raise InputError(f"expected (...,3,3), got {U.shape}")
    finite = np.isfinite(U).all(axis=(-1, -2))
    Us = np.where(finite[..., None, None], U, np.eye(3))
    mu, V = np.linalg.eigh(0.5 * (Us + _swapT(Us)))
    valid = finite & (mu[..., 0] > 0)
    logmu = np.log(np.where(valid[..., None], mu, 1.0))
    E = (V * logmu[..., None, :]) @ _swapT(V)
    E = 0.5 * (E + _swapT(E))
    return np.where(valid[..., None, None], E, np.nan)


def strain_norm(E):
    """Strain magnitude |E| = sqrt(E:E) = sqrt(sum_ij E_ij^2); (..., 3, 3) -> (...). NaN propagates."""
    E = np.asarray(E, dtype=float)
    return np.sqrt(np.einsum("...ij,...ij->...", E, E))


def _period_axes(period, periodic):
    period = np.broadcast_to(np.asarray(period, dtype=float), (3,))
    periodic = np.broadcast_to(np.asarray(periodic, dtype=bool), (3,))
    if np.any(periodic & ~(period > 0)):
        raise InputError("period must be > 0 along periodic axes")
    return np.where(periodic, period, 1.0), periodic


def unwrap_step(x_prev_unwrapped, x_now_wrapped, period, periodic):
    """Pick, along each periodic axis, the image of x_now nearest to x_prev.

        x_unwrapped = x_now + L k,   k = round((x_prev - x_now) / L)   (periodic axes only)

    Valid while each particle moves less than half a period L/2 between the two
    frames; chaining this frame by frame gives unwrapped trajectories for any
    total displacement. Rows must already be matched (same particle in the same
    row); NaN rows stay NaN.

    Parameters
    ----------
    x_prev_unwrapped : (M, 3) (or (..., 3)) unwrapped positions at the previous frame.
    x_now_wrapped : same shape, positions at the current frame (any image).
    period : scalar or (3,) box lengths L (ignored on non-periodic axes).
    periodic : bool or (3,) bool, which axes are periodic.

    Returns
    -------
    (M, 3) unwrapped positions at the current frame.
    """
    prev = np.asarray(x_prev_unwrapped, dtype=float)
    now = np.asarray(x_now_wrapped, dtype=float)
    L, periodic = _period_axes(period, periodic)
    k = np.round((prev - now) / L)
    return np.where(periodic, now + L * k, now)


def unwrap_positions(x, ids, reference_x, reference_ids, period, periodic):
    """Positions of the reference particles at a later frame, matched by id and unwrapped.

    Row i of the output is the particle reference_ids[i]: its position in x (rows of
    x may be in any order), shifted along each periodic axis by the multiple of the
    period that brings it nearest to its own reference position reference_x[i]
    (see `unwrap_step`):

        x_i = x_j + L k,   k = round((reference_x_i - x_j) / L),   ids[j] = reference_ids[i].

    This is valid only while every particle has moved less than half a period
    (L/2) along each periodic axis since the reference. For long times chain from
    the previous frame instead: pass the previous frame's unwrapped positions as
    reference_x (same reference_ids), or, with rows already matched, use
    `unwrap_step`. Note that the reference cloud itself should be contiguous
    (unwrapped) for the fit of F to be meaningful.

    Parameters
    ----------
    x : (N, 3) positions at the frame (wrapped into the box or not).
    ids : (N,) integer particle ids of the rows of x (unique).
    reference_x : (M, 3) reference (unwrapped) positions.
    reference_ids : (M,) ids of the reference particles.
    period : scalar or (3,) box lengths L.
    periodic : bool or (3,) bool.

    Returns
    -------
    x_unwrapped : (M, 3), NaN rows for reference particles absent from ids.
    present : (M,) bool, True where the particle was found.
    """
    x = np.asarray(x, dtype=float)
    ids = np.asarray(ids)
    ref = np.asarray(reference_x, dtype=float)
    rids = np.asarray(reference_ids)
    if x.ndim != 2 or x.shape[1] != 3 or ids.shape != (x.shape[0],):
        raise InputError(f"expected x (N,3), ids (N,); got {x.shape}, {ids.shape}")
    if ref.ndim != 2 or ref.shape[1] != 3 or rids.shape != (ref.shape[0],):
        raise InputError(f"expected reference_x (M,3), reference_ids (M,); got {ref.shape}, {rids.shape}")
    order = np.argsort(ids, kind="stable")
    sids = ids[order]
    if sids.size > 1 and np.any(sids[1:] == sids[:-1]):
        raise InputError("ids must be unique")
    if sids.size == 0:
        present = np.zeros(rids.shape, dtype=bool)
        return np.full(ref.shape, np.nan), present
    pos = np.clip(np.searchsorted(sids, rids), 0, sids.size - 1)
    present = sids[pos] == rids
    matched = np.where(present[:, None], x[order[pos]], np.nan)
    return unwrap_step(ref, matched, period, periodic), present
