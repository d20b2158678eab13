"""Quantities derived from the stress and velocity-gradient tensors.

Conventions (docs/physics.md): tension positive; eigenvalue-based quantities use
the symmetric part of T; mu is Mohr-Coulomb's (sigma_1 - sigma_3) /
(sigma_1 + sigma_3) of the compressive principal stresses; principal
directions are the eigenvectors of the largest eigenvalue of T0 and of D0
(tension / extension), and of their smallest (the most compressive axes, the
study's "maximal" ones with compression counted positive); directions are
defined up to sign, and angles between them are folded into [0, 90] degrees.
The angle is read four ways (the study leaves it open): the tensile pair in
3D, the compressive pair in 3D, the compressive pair projected on the x-z
plane, and the major axes of the tensors' x-z blocks.
"""

from __future__ import annotations

import numpy as np

from .eigen import sym_eigh3, sym_eigvalsh3

__all__ = ["derive", "mohr_coulomb_mu", "principal_direction", "principal_directions", "axis_angle_deg",
           "in_plane_angle_deg", "projected_angle_deg"]


def _sym(A):
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def _frob(A):
    return np.sqrt(np.einsum("...ij,...ij->...", A, A))


def mohr_coulomb_mu(T):
    """mu = (sigma_1 - sigma_3)/(sigma_1 + sigma_3), sigma = eigenvalues of -sym(T).

    NaN where sigma_1 + sigma_3 <= 0 (no compression) or T is NaN.
    """
    T = np.asarray(T, dtype=np.float64)
    ok = np.all(np.isfinite(T), axis=(-1, -2))
    sig = np.full(T.shape[:-1], np.nan)
    if np.any(ok):
        sig[ok] = sym_eigvalsh3(-_sym(T[ok]))  # ascending: sigma_3, sigma_2, sigma_1
    s1, s3 = sig[..., 2], sig[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(s1 + s3 > 0, (s1 - s3) / (s1 + s3), np.nan)


def principal_directions(A):
    """Unit eigenvectors of the largest and of the smallest eigenvalue of sym(A), each (..., 3), from one
    eigendecomposition.

    The sign is fixed so that the largest-magnitude component is positive.
    NaN where A is not finite or is zero.
    """
    A = np.asarray(A, dtype=np.float64)
    largest, smallest = np.full(A.shape[:-1], np.nan), np.full(A.shape[:-1], np.nan)
    ok = np.all(np.isfinite(A), axis=(-1, -2)) & (_frob(A) > 0)
    if np.any(ok):
        _, vecs = sym_eigh3(_sym(A[ok]))
        for out, column in ((largest, 2), (smallest, 0)):
            e = vecs[..., :, column]
            big = np.take_along_axis(e, np.argmax(np.abs(e), axis=-1)[..., None], axis=-1)
            out[ok] = e * np.sign(big)
    return largest, smallest


def principal_direction(A, which: str = "largest"):
    """Unit eigenvector of the largest (``which="largest"``) or the smallest (``"smallest"``)
    eigenvalue of sym(A), (..., 3) (:func:`principal_directions`)."""
    if which not in ("largest", "smallest"):
        raise ValueError(f"which must be 'largest' or 'smallest', got {which!r}")
    return principal_directions(A)[0 if which == "largest" else 1]


def axis_angle_deg(e1, e2):
    """Angle between two axes (unsigned directions) in degrees, in [0, 90]."""
    c = np.abs(np.einsum("...i,...i->...", e1, e2))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


#: an x-z projection shorter than this (of a unit axis) has no orientation in the plane
_SHORT_PROJECTION = 1e-9


def projected_angle_deg(e1, e2):
    """Angle in [0, 90] degrees between the projections on the x-z plane of two axes (unit vectors
    (..., 3), unsigned): the angle a drawing of the 3D axes in the x-z plane shows. NaN where an
    axis lies along y (no projection)."""
    e1, e2 = np.asarray(e1, dtype=np.float64), np.asarray(e2, dtype=np.float64)
    a1, a2 = np.arctan2(e1[..., 2], e1[..., 0]), np.arctan2(e2[..., 2], e2[..., 0])
    short = (np.hypot(e1[..., 0], e1[..., 2]) < _SHORT_PROJECTION) | (np.hypot(e2[..., 0], e2[..., 2]) < _SHORT_PROJECTION)
    d = np.degrees(np.abs(a1 - a2)) % 180.0
    with np.errstate(invalid="ignore"):
        return np.where(short, np.nan, np.minimum(d, 180.0 - d))


def _in_plane_axis(A):
    """Orientation in the x-z plane (radians) of the major axis of A's x-z block.

    NaN where the block is isotropic (no major axis) to round-off.
    """
    axx, azz = A[..., 0, 0], A[..., 2, 2]
    axz = 0.5 * (A[..., 0, 2] + A[..., 2, 0])
    anisotropy = np.hypot(2.0 * axz, axx - azz)
    with np.errstate(invalid="ignore"):
        return np.where(anisotropy > 1e-12 * _frob(A), 0.5 * np.arctan2(2.0 * axz, axx - azz), np.nan)


def in_plane_angle_deg(A, B):
    """Angle in [0, 90] degrees between the major principal axes of the x-z blocks of A and B."""
    d = np.degrees(np.abs(_in_plane_axis(A) - _in_plane_axis(B))) % 180.0
    return np.minimum(d, 180.0 - d)


def derive(T, L, diameter: float, rho_s: float) -> dict:
    """Everything derived from T and L, as a dict of arrays.

    Parameters
    ----------
    T : (..., 3, 3) contact stress, tension positive, m g / d^2.
    L : (..., 3, 3) velocity gradient dv_i/dx_j, 1/tau (NaN where not measured).
    diameter : particle diameter d used in I0 (d).
    rho_s : solid density used in I0 (m / d^3).
    """
    T = np.asarray(T, dtype=np.float64)
    L = np.asarray(L, dtype=np.float64)
    eye = np.eye(3)
    Ts = _sym(T)
    p = -np.trace(Ts, axis1=-2, axis2=-1) / 3.0
    T0 = Ts + p[..., None, None] * eye
    D = _sym(L)
    D0 = D - (np.trace(D, axis1=-2, axis2=-1) / 3.0)[..., None, None] * eye
    D0_norm = _frob(D0)
    with np.errstate(invalid="ignore", divide="ignore"):
        compressed = p > 0
        mu_eq = np.where(compressed, np.sqrt(0.5 * np.einsum("...ij,...ij->...", T0, T0)) / np.where(compressed, p, 1.0), np.nan)
        root = np.where(compressed, diameter * np.sqrt(rho_s / np.where(compressed, p, 1.0)), np.nan)
        gamma_dot = np.sqrt(2.0) * D0_norm
        fluidity = np.where(mu_eq > 0, gamma_dot / np.where(mu_eq > 0, mu_eq, 1.0), np.nan)
        sym_norm = _frob(Ts)
        T_asym = np.where(sym_norm > 0, _frob(0.5 * (T - np.swapaxes(T, -1, -2))) / np.where(sym_norm > 0, sym_norm, 1.0), np.nan)
    T0_for_dir = np.where(compressed[..., None, None], T0, np.nan)
    T0_dir, T0_dir_c = principal_directions(T0_for_dir)
    D0_dir, D0_dir_c = principal_directions(D0)
    angle = axis_angle_deg(T0_dir, D0_dir)
    angle_xz = in_plane_angle_deg(T0_for_dir, D0)
    return {
        "p": p,
        "T0": T0,
        "T_asym": T_asym,
        "mu": mohr_coulomb_mu(T),
        "mu_eq": mu_eq,
        "D": D,
        "D0": D0,
        "D0_norm": D0_norm,
        "gamma_dot": gamma_dot,
        "fluidity": fluidity,
        "I0": D0_norm * root,
        "I0_gamma": gamma_dot * root,
        "T0_dir": T0_dir,
        "D0_dir": D0_dir,
        "coaxiality_angle": angle,
        "T0_dir_compressive": T0_dir_c,
        "D0_dir_compressive": D0_dir_c,
        "coaxiality_angle_compressive": axis_angle_deg(T0_dir_c, D0_dir_c),
        "coaxiality_angle_projected": projected_angle_deg(T0_dir_c, D0_dir_c),
        "coaxiality_angle_xz": angle_xz,
    }
