"""Per-cell sums over particles and contacts (numba kernels: arrays in, arrays out).

Everything here is *extensive*: sums over the particles whose centres lie in
a cell, or over their contacts. Dividing by volumes and particle counts, and
everything derived from the sums, happens in numpy above these kernels, so
that sums of neighbouring cells can be combined into larger elements exactly.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["assign_cells", "contact_stress_sums", "particle_moments"]


@nb.njit(cache=True)
def assign_cells(x, grid_lo, cell, shape, box_len, periodic):
    """Flat index of the cell holding each particle centre, -1 if outside the grid.

    Along periodic axes the image of each centre that lies in
    [grid_lo, grid_lo + period) is used, so a grid offset from the box sees
    every particle (the grid must not be longer than the period there).

    Returns
    -------
    cell_of : (N,) int64, index ``(kx * ny + ky) * nz + kz``.
    offset : (N, 3) float64, centre minus the centre of its cell (d), 0 for -1.
    """
    n = x.shape[0]
    cell_of = np.full(n, -1, np.int64)
    offset = np.zeros((n, 3))
    k = np.empty(3, np.int64)
    for p in range(n):
        inside = True
        for ax in range(3):
            c = x[p, ax]
            if periodic[ax]:
                # the image of the centre inside [grid_lo, grid_lo + period); fmod can round up to the end
                c = grid_lo[ax] + (c - grid_lo[ax]) % box_len[ax]
                if c >= grid_lo[ax] + box_len[ax]:
                    c -= box_len[ax]
            f = (c - grid_lo[ax]) / cell[ax]
            kk = int(math.floor(f))
            if kk < 0 or kk >= shape[ax]:
                inside = False
                break
            k[ax] = kk
            offset[p, ax] = (f - kk - 0.5) * cell[ax]
        if inside:
            cell_of[p] = (k[0] * shape[1] + k[1]) * shape[2] + k[2]
        else:
            offset[p, 0] = 0.0
            offset[p, 1] = 0.0
            offset[p, 2] = 0.0
    return cell_of, offset


@nb.njit(cache=True, inline="always")
def _min_image(d, length, periodic):
    if periodic:
        d -= length * math.floor(d / length + 0.5)
    return d


@nb.njit(cache=True, inline="always")
def _add_arm_force(out, k, point, centre, force, sign, box_len, periodic):
    """out[k] += (point - centre) (outer) (sign * force), minimum image for the arm."""
    for a in range(3):
        arm = _min_image(point[a] - centre[a], box_len[a], periodic[a])
        for b in range(3):
            out[k, a, b] += sign * arm * force[b]


@nb.njit(cache=True)
def contact_stress_sums(cell_of, x, ci, cj, point, force, box_len, periodic, n_cells):
    """Sum over each cell's particles and their contacts of dx (outer) F.

    dx is the vector from the particle centre to the contact point (minimum
    image across periodic axes), F the force of the contact on that
    particle: ``force`` on particle ``ci``, ``-force`` on ``cj`` (``cj = -1``
    for a wall contact, which counts for ``ci`` only).

    Returns
    -------
    (n_cells, 3, 3) float64, units m g d. Divide by the cell volume for the
    contact stress (tension positive).
    """
    out = np.zeros((n_cells, 3, 3))
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        if cell_of[i] >= 0:
            _add_arm_force(out, cell_of[i], point[c], x[i], force[c], 1.0, box_len, periodic)
        if j >= 0 and cell_of[j] >= 0:
            _add_arm_force(out, cell_of[j], point[c], x[j], force[c], -1.0, box_len, periodic)
    return out


@nb.njit(cache=True)
def particle_moments(cell_of, offset, v, mass, n_cells):
    """Moments of positions and velocities per cell, about the cell centre.

    Returns
    -------
    count : (n_cells,) float64, number of particles.
    s_x : (n_cells, 3), sum of dx (offset from the cell centre), d.
    s_v : (n_cells, 3), sum of v, d/tau.
    s_xx : (n_cells, 3, 3), sum of dx dx^T, d^2.
    s_vx : (n_cells, 3, 3), sum of v dx^T, d^2/tau.
    s_m : (n_cells,), sum of m.
    s_mv : (n_cells, 3), sum of m v.
    s_mvv : (n_cells, 3, 3), sum of m v v^T.
    """
    count = np.zeros(n_cells)
    s_x = np.zeros((n_cells, 3))
    s_v = np.zeros((n_cells, 3))
    s_xx = np.zeros((n_cells, 3, 3))
    s_vx = np.zeros((n_cells, 3, 3))
    s_m = np.zeros(n_cells)
    s_mv = np.zeros((n_cells, 3))
    s_mvv = np.zeros((n_cells, 3, 3))
    for p in range(cell_of.shape[0]):
        k = cell_of[p]
        if k < 0:
            continue
        m = mass[p]
        count[k] += 1.0
        s_m[k] += m
        for a in range(3):
            s_x[k, a] += offset[p, a]
            s_v[k, a] += v[p, a]
            s_mv[k, a] += m * v[p, a]
            for b in range(3):
                s_xx[k, a, b] += offset[p, a] * offset[p, b]
                s_vx[k, a, b] += v[p, a] * offset[p, b]
                s_mvv[k, a, b] += m * v[p, a] * v[p, b]
    return count, s_x, s_v, s_xx, s_vx, s_m, s_mv, s_mvv
