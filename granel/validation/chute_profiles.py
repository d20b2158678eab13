"""An inclined chute's depth profiles and its exact momentum balance (arrays in, arrays out).

A layer flowing steadily and uniformly down an incline at angle theta (gravity g (sin theta, 0, -cos
theta), the flow along +x, the layer periodic in x and y) carries its own weight: momentum balance,
d T_zj / dz + rho g_j = 0 averaged over x, y and time, with a stress-free surface, gives at every depth

    -T_zz(z) = g cos(theta) M(z) / A,    T_zx(z) = g sin(theta) M(z) / A,    T_zx / -T_zz = tan(theta),

M(z) the mass above the plane at height z, A the chute's area, T the whole stress (contacts, granel's
``T``, plus the kinetic stress, tension positive; the first index the plane's normal, the branch
vector's, as granel's T_ij = sum dx_i F_j). This holds for any rheology: it checks the measurement.

Each frame is summed slab by slab (slabs ``dz`` thick spanning the chute's whole x and y) with
granel's own element sums (:func:`granel.measurement.elements.cell_sums`: the exact sphere volumes, the
contact stress of the particles whose centres lie in a slab, the mass moments), and with the mass above
each slab's planes averaged over the slab, by the particles' centres (:func:`mass_above_sums`).

Two readings of the contact stress: granel's element stress (each particle's sum dx F in the slab of its
centre, the study's definition) and the same arms spread along their length, from the centre to the
contact point (:func:`branch_stress_sums`: a slab gets the share of each arm that lies in it). The second
is the slab mean of the stress across each plane (the method of planes), for which the balance is exact
plane by plane; the first equals it only where the structure does not vary within a particle's reach, and
near a base the particles stack in layers (docs/validation.md measures both). Every
quantity of :func:`profile_statistics` is a ratio of totals of these sums over frames, so a block
bootstrap resamples them as weighted totals (:func:`granel.statistics.block_bootstrap_sums`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["SLAB_DZ", "COLUMNS", "slab_edges", "mass_above_sums", "frame_slab_sums", "acceleration_ratio",
           "profile_statistics",
           "bagnold_fit", "half_phi_height"]

SLAB_DZ = 1.0  #: d: the thickness of a slab
#: the columns of a frame's sums per slab: the frame itself (1), the slab's volume, the spheres' volume in
#: it, mass, momentum (3), sum of m v v^T (9), sum of dx F (9), and the mass and the x momentum above its
#: planes (slab means), and sum of dx F spread along each arm (:func:`branch_stress_sums`)
COLUMNS = ("frames", "volume", "particle_volume", "mass", "mv", "mvv", "stress", "mass_above", "momentum_above",
           "branch_stress")
_WIDTHS = {"frames": 1, "volume": 1, "particle_volume": 1, "mass": 1, "mv": 3, "mvv": 9, "stress": 9, "mass_above": 1,
           "momentum_above": 1, "branch_stress": 9}
_OFFSET = {}
_k = 0
for _name in COLUMNS:
    _OFFSET[_name] = slice(_k, _k + _WIDTHS[_name])
    _k += _WIDTHS[_name]
N_COLUMNS = _k


def slab_edges(top: float, dz: float = SLAB_DZ, bottom: float = 0.0) -> np.ndarray:
    """The slabs' faces from ``bottom`` (the chute's base) up past ``top`` (d)."""
    if not (math.isfinite(top) and top > bottom + dz):
        raise InputError(f"chute profile: no room for a slab of {dz:g} d between z = {bottom:g} and {top:g} d")
    n = int(math.ceil((top - bottom) / dz))
    return bottom + dz * np.arange(n + 1)


def mass_above_sums(z: np.ndarray, mass: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(n_slabs,) for each slab, the mass whose centres lie above its planes, averaged over the slab's
    planes: sum_i m_i clip((z_i - z_lo) / dz, 0, 1) (a particle above the slab counts whole, one inside by
    the share of the slab's planes it lies above). Given m v_x for ``mass``, the x momentum above."""
    lo, dz = edges[:-1], np.diff(edges)
    share = np.clip((np.asarray(z, float)[:, None] - lo[None, :]) / dz[None, :], 0.0, 1.0)
    return np.asarray(mass, float) @ share


def frame_slab_sums(frame, edges: np.ndarray, threads: int | None = None) -> np.ndarray:
    """(n_slabs, :data:`N_COLUMNS`) one frame's sums slab by slab (:data:`COLUMNS`), from granel's element
    sums on a grid of one cell across the periodic x and y and ``edges`` along z."""
    from ..measurement.elements import cell_sums
    from ..measurement.grid import CellGrid

    box = frame.box
    if not (box.periodic[0] and box.periodic[1]):
        raise InputError("chute profile: the frame's box is not periodic in x and y (an inclined chute's is: "
                         "granel run inclined-chute)")
    lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
    dz = float(edges[1] - edges[0])
    grid = CellGrid((lo[0], lo[1], edges[0]), (hi[0], hi[1], edges[-1]), (hi[0] - lo[0], hi[1] - lo[1], dz))
    s = cell_sums(frame, grid, threads)
    n = len(edges) - 1
    out = np.zeros((n, N_COLUMNS))
    out[:, _OFFSET["frames"]] = 1.0
    out[:, _OFFSET["volume"]] = s.volume.reshape(n, 1)
    out[:, _OFFSET["particle_volume"]] = s.particle_volume.reshape(n, 1)
    out[:, _OFFSET["mass"]] = s.s_m.reshape(n, 1)
    out[:, _OFFSET["mv"]] = s.s_mv.reshape(n, 3)
    out[:, _OFFSET["mvv"]] = s.s_mvv.reshape(n, 9)
    out[:, _OFFSET["stress"]] = s.stress.reshape(n, 9)
    out[:, _OFFSET["mass_above"]] = mass_above_sums(frame.x[:, 2], frame.mass, edges)[:, None]
    out[:, _OFFSET["momentum_above"]] = mass_above_sums(frame.x[:, 2], frame.mass * frame.v[:, 0], edges)[:, None]
    out[:, _OFFSET["branch_stress"]] = branch_stress_sums(frame, edges)
    return out


def branch_stress_sums(frame, edges: np.ndarray) -> np.ndarray:
    """(n_slabs, 9) sum of dx F over every contact's arms (dx from a particle's centre to the contact point,
    F the contact's force on it: ``force`` on i, ``-force`` on j, walls on i only), each arm's dx F spread
    over the slabs by the share of its z extent in each (an arm lying flat goes whole to its slab)."""
    c = frame.contacts
    out = np.zeros((len(edges) - 1, 9))
    if c is None or len(c.i) == 0:
        return out
    for side, sign in ((c.i, 1.0), (c.j, -1.0)):
        ok = side >= 0
        p = side[ok]
        arm = frame.box.minimum_image(c.point[ok] - frame.x[p])
        term = (arm[:, :, None] * (sign * c.force[ok])[:, None, :]).reshape(-1, 9)
        z0 = frame.x[p, 2]
        lo, hi = np.minimum(z0, z0 + arm[:, 2]), np.maximum(z0, z0 + arm[:, 2])
        length = hi - lo
        share = np.clip(np.minimum(hi[:, None], edges[None, 1:]) - np.maximum(lo[:, None], edges[None, :-1]), 0.0, None)
        flat = length <= 1e-12
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(flat[:, None], 0.0, share / length[:, None])
        if flat.any():
            k = np.clip(np.searchsorted(edges, z0[flat], side="right") - 1, 0, len(edges) - 2)
            inside = (z0[flat] >= edges[0]) & (z0[flat] < edges[-1])
            share[np.flatnonzero(flat)[inside], k[inside]] = 1.0
        out += share.T @ term
    return out


def acceleration_ratio(times: np.ndarray, sums: np.ndarray, angle: float, gravity: float = 1.0) -> np.ndarray:
    """(n_slabs,) what the balance's ratio loses to a layer still speeding up: the least-squares rate of
    change of the x momentum above each slab over the frames (``sums`` (n_frames, n_slabs, columns) at
    ``times``) over g cos(theta) times the mean mass above. Unsteady, T_zx = g sin(theta) M / A - dP/dt / A,
    so the ratio T_zx / -T_zz is tan(theta) less this (0 in a steady flow)."""
    t = np.asarray(times, float) - float(np.mean(times))
    p = sums[:, :, _OFFSET["momentum_above"]][..., 0]
    rate = (t @ (p - p.mean(axis=0))) / max(float(t @ t), 1e-300)
    mass = sums[:, :, _OFFSET["mass_above"]][..., 0].mean(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return rate / (gravity * math.cos(math.radians(angle)) * mass)


def _column(totals, name):
    c = totals[..., _OFFSET[name]]
    return c[..., 0] if c.shape[-1] == 1 else c


def profile_statistics(totals: np.ndarray, angle: float, area: float, gravity: float = 1.0) -> dict:
    """The time-averaged profiles of totals (..., n_slabs, :data:`N_COLUMNS`) of :func:`frame_slab_sums`
    over frames, for a chute at ``angle`` degrees of ``area`` d^2:

    ``phi``; ``v`` (..., n, 3) the mass-weighted velocity (d/tau); ``T_contact`` (the arms spread, the
    method-of-planes reading), ``T_kinetic`` (about the slab's time-mean velocity: -(sum m v v^T - (sum m v)
    (sum m v)^T / sum m) / V) and ``T`` their sum (..., n, 3, 3; m g / d^2, tension positive); ``weight`` g
    cos(theta) M / A, the normal stress the balance asks for; ``ratio`` T_zx / -T_zz (tan theta exactly),
    ``normal`` -T_zz / weight (1 exactly); ``ratio_centre``, ``normal_centre``, ``T_centre``: the same with
    granel's element stress (each particle's arms in its centre's slab). NaN in an empty slab."""
    frames = _column(totals, "frames")
    volume = _column(totals, "volume")
    mass = _column(totals, "mass")
    mv = _column(totals, "mv")
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = _column(totals, "particle_volume") / volume
        v = mv / mass[..., None]
        contact = _column(totals, "branch_stress").reshape(totals.shape[:-1] + (3, 3)) / volume[..., None, None]
        centre = _column(totals, "stress").reshape(totals.shape[:-1] + (3, 3)) / volume[..., None, None]
        mvv = _column(totals, "mvv").reshape(totals.shape[:-1] + (3, 3))
        kinetic = -(mvv - mv[..., :, None] * mv[..., None, :] / mass[..., None, None]) / volume[..., None, None]
        t = contact + kinetic
        weight = gravity * math.cos(math.radians(angle)) * _column(totals, "mass_above") / (frames * area)
        tc = centre + kinetic
        return {"T_centre": tc, "ratio_centre": tc[..., 2, 0] / -tc[..., 2, 2], "normal_centre": -tc[..., 2, 2] / weight,
                "phi": phi, "v": v, "T_contact": contact, "T_kinetic": kinetic, "T": t, "weight": weight,
                "ratio": t[..., 2, 0] / -t[..., 2, 2], "normal": -t[..., 2, 2] / weight}


def half_phi_height(z: np.ndarray, phi: np.ndarray, bulk: float) -> float:
    """The free surface: the height (d) where the profile ``phi(z)`` (slab centres ``z``) last falls through
    half of ``bulk``, interpolated linearly between slabs; NaN if it never does."""
    half = 0.5 * bulk
    above = np.flatnonzero(np.nan_to_num(phi) >= half)
    if not len(above) or above[-1] + 1 >= len(z):
        return float("nan")
    k = above[-1]
    p0, p1 = float(phi[k]), float(np.nan_to_num(phi[k + 1]))
    return float(z[k] + (p0 - half) / (p0 - p1) * (z[k + 1] - z[k]))


#: the exponents :func:`bagnold_fit` tries (Bagnold's is 3/2)
ALPHAS = np.round(np.arange(0.80, 3.0001, 0.005), 3)


def bagnold_fit(z: np.ndarray, vx: np.ndarray, base: float, height: float, alphas=ALPHAS):
    """Least-squares fits of v_x(z) = v_s + A (h^alpha - (h - s)^alpha), s = z - ``base``, h = ``height`` -
    ``base``, to profiles ``vx`` (k, n) at ``z`` (n,) (the points to fit, chosen by the caller), for each k:
    alpha free (the best of ``alphas``) and alpha = 3/2 (Bagnold). Returns (alpha, A, v_s, rms) with alpha
    free and (A, v_s, rms) at 3/2, each a (k,) array; the rms residual in d/tau."""
    vx = np.atleast_2d(np.asarray(vx, float))
    s, h = np.asarray(z, float) - base, float(height - base)
    if np.any(s > h) or len(s) < 3:
        raise InputError(f"Bagnold fit: needs 3 or more points below the surface (h = {h:g} d), got {len(s)}")

    def fit(alpha):  # (k,) A, v_s, rms for one exponent
        f = h ** alpha - (h - s) ** alpha
        design = np.stack([f, np.ones_like(f)], axis=1)
        coef, *_ = np.linalg.lstsq(design, vx.T, rcond=None)
        resid = vx - (design @ coef).T
        return coef[0], coef[1], np.sqrt(np.mean(resid ** 2, axis=1))

    fits = [fit(a) for a in alphas]
    rms = np.stack([f[2] for f in fits])  # (n_alpha, k)
    best = np.argmin(rms, axis=0)
    alpha = np.asarray(alphas)[best]
    a15, v15, r15 = fit(1.5)
    return alpha, a15, v15, r15
