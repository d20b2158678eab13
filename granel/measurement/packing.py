"""Exact volume of the intersection of spheres with the cells of a grid.

Closed form, no sampling. For the unit ball the building block is the
"corner" volume

    W(a, b, c) = vol{ x > a, y > b, z > c, |r| < 1 },   a, b, c >= 0,

obtained by integrating over z the area of a disk of radius
rho = sqrt(1 - z^2) in the quadrant {x > a, y > b}:

    E(rho) = rho^2/2 (pi/2 - asin(a/rho) - asin(b/rho))
             - (a sqrt(rho^2 - a^2) + b sqrt(rho^2 - b^2))/2 + a b,

whose antiderivative in z is elementary (asin and atan terms, see
``_corner_primitive``). Half-spaces with negative offsets are reduced to
positive ones by complement and reflection, and the piece of a ball inside
a cuboid follows from the "lower-left" volumes vol{x < a, y < b, z < c} at
its eight corners by inclusion-exclusion. Each piece is exact to round-off,
so the pieces of a sphere over a tiling sum to 4/3 pi R^3.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["sphere_cuboid_volume", "deposit_volumes"]

_PI = math.pi


@nb.njit(cache=True, inline="always")
def _clip1(t):
    return -1.0 if t < -1.0 else (1.0 if t > 1.0 else t)


@nb.njit(cache=True)
def _asin_term(a, z, s):
    """Q(a, z) = integral of (1 - z^2) asin(a / sqrt(1 - z^2)) dz.

    ``s = sqrt(1 - a^2 - z^2)`` is passed in, not recomputed: at the top of
    the corner it is known exactly, and every arcsine is written as an
    atan2 of (numerator, s) so that no term loses digits where s -> 0.
    """
    if a == 0.0:
        return 0.0
    k2 = 1.0 - a * a
    asin_zk = math.atan2(z, s)  # asin(z / sqrt(1 - a^2))
    by_parts = (z - z * z * z / 3.0) * math.atan2(a, s)  # asin(a / sqrt(1 - z^2))
    rest = a / 3.0 * (0.5 * (k2 * asin_zk - z * s) - 2.0 * asin_zk) + 2.0 / 3.0 * math.atan2(a * z, s)
    return by_parts - rest


@nb.njit(cache=True)
def _sqrt_term(a, z, s):
    """a * integral of sqrt(1 - a^2 - z^2) dz, with s = sqrt(1 - a^2 - z^2)."""
    if a == 0.0:
        return 0.0
    return a * 0.5 * (z * s + (1.0 - a * a) * math.atan2(z, s))


@nb.njit(cache=True)
def _corner_primitive(a, b, z, sa, sb):
    """Antiderivative in z of the quadrant area E(sqrt(1 - z^2); a, b).

    sa = sqrt(1 - a^2 - z^2), sb = sqrt(1 - b^2 - z^2).
    """
    return (
        0.25 * _PI * (z - z * z * z / 3.0)
        - 0.5 * (_asin_term(a, z, sa) + _asin_term(b, z, sb))
        - 0.5 * (_sqrt_term(a, z, sa) + _sqrt_term(b, z, sb))
        + a * b * z
    )


@nb.njit(cache=True)
def _corner(a, b, c):
    """W(a, b, c) = vol{x > a, y > b, z > c} of the unit ball, a, b, c >= 0."""
    if a * a + b * b + c * c >= 1.0:
        return 0.0
    z_top = math.sqrt(1.0 - a * a - b * b)
    # at z_top: 1 - a^2 - z^2 = b^2 and 1 - b^2 - z^2 = a^2 exactly
    top = _corner_primitive(a, b, z_top, b, a)
    bottom = _corner_primitive(a, b, c, math.sqrt(max(1.0 - a * a - c * c, 0.0)), math.sqrt(max(1.0 - b * b - c * c, 0.0)))
    return top - bottom


@nb.njit(cache=True)
def _above(a, b, c):
    """vol{x > a, y > b, z > c} of the unit ball for any a, b, c in [-1, 1].

    A negative offset t is reduced with vol{x > t, ...} = vol{...} -
    vol{x > -t, ...}; "unconstrained" along an axis is twice the volume
    above 0 there.
    """
    total = 0.0
    # Expand each axis into at most two (coefficient, non-negative offset) terms.
    ca = (2.0, -1.0) if a < 0.0 else (1.0, 0.0)
    cb = (2.0, -1.0) if b < 0.0 else (1.0, 0.0)
    cc = (2.0, -1.0) if c < 0.0 else (1.0, 0.0)
    oa = (0.0, -a) if a < 0.0 else (a, 0.0)
    ob = (0.0, -b) if b < 0.0 else (b, 0.0)
    oc = (0.0, -c) if c < 0.0 else (c, 0.0)
    na = 2 if a < 0.0 and a > -1.0 else 1
    nb_ = 2 if b < 0.0 and b > -1.0 else 1
    nc = 2 if c < 0.0 and c > -1.0 else 1
    for ia in range(na):
        for ib in range(nb_):
            for ic in range(nc):
                total += ca[ia] * cb[ib] * cc[ic] * _corner(oa[ia], ob[ib], oc[ic])
    return total


@nb.njit(cache=True)
def _below(a, b, c):
    """vol{x < a, y < b, z < c} of the unit ball (reflection of _above)."""
    return _above(-a, -b, -c)


@nb.njit(cache=True)
def _unit_ball_in_cuboid(x0, x1, y0, y1, z0, z1):
    """Volume of the unit ball inside [x0,x1]x[y0,y1]x[z0,z1] (offsets clipped to [-1, 1])."""
    xs = (_clip1(x1), _clip1(x0))
    ys = (_clip1(y1), _clip1(y0))
    zs = (_clip1(z1), _clip1(z0))
    if xs[0] <= xs[1] or ys[0] <= ys[1] or zs[0] <= zs[1]:
        return 0.0
    total = 0.0
    for ix in range(2):
        if ix == 1 and xs[1] <= -1.0:
            continue
        for iy in range(2):
            if iy == 1 and ys[1] <= -1.0:
                continue
            for iz in range(2):
                if iz == 1 and zs[1] <= -1.0:
                    continue
                sign = -1.0 if (ix + iy + iz) % 2 else 1.0
                total += sign * _below(xs[ix], ys[iy], zs[iz])
    return total


@nb.njit(cache=True)
def sphere_cuboid_volume(centre, radius, lo, hi):
    """Exact volume of the sphere (centre (3,), radius) inside the cuboid [lo, hi], in d^3."""
    r3 = radius * radius * radius
    return r3 * _unit_ball_in_cuboid(
        (lo[0] - centre[0]) / radius,
        (hi[0] - centre[0]) / radius,
        (lo[1] - centre[1]) / radius,
        (hi[1] - centre[1]) / radius,
        (lo[2] - centre[2]) / radius,
        (hi[2] - centre[2]) / radius,
    )


@nb.njit(cache=True)
def _image_range(c, r, lo, length, period, periodic):
    """Image shifts (first, count) of a sphere along one axis that touch [lo, lo+length]."""
    if not periodic:
        return 0, 1
    # shifts s * period with the sphere [c - r, c + r] + s*period meeting [lo, lo + length]
    first = math.ceil((lo - (c + r)) / period)
    last = math.floor((lo + length - (c - r)) / period)
    return first, max(0, last - first + 1)


@nb.njit(cache=True)
def deposit_volumes(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic):
    """Sum of sphere volumes inside each grid cell, periodic images included.

    Parameters
    ----------
    x : (N, 3) float64 particle centres, d.
    radius : (N,) float64, d.
    grid_lo, cell : (3,) float64, grid origin and cell edges, d.
    shape : (3,) int64, cells per axis.
    box_lo, box_len : (3,) float64, box corner and edge lengths (the periods), d.
    periodic : (3,) bool.

    Returns
    -------
    (nx, ny, nz) float64: particle volume in each cell, d^3. Parts of
    spheres outside the grid (beyond a wall, say) are not counted.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    out = np.zeros((nx, ny, nz))
    glen = np.empty(3)
    for ax in range(3):
        glen[ax] = shape[ax] * cell[ax]
    for p in range(x.shape[0]):
        r = radius[p]
        c = np.empty(3)
        for ax in range(3):
            c[ax] = x[p, ax]
            if periodic[ax]:
                c[ax] = box_lo[ax] + (c[ax] - box_lo[ax]) % box_len[ax]
        fx, cx = _image_range(c[0], r, grid_lo[0], glen[0], box_len[0], periodic[0])
        fy, cy = _image_range(c[1], r, grid_lo[1], glen[1], box_len[1], periodic[1])
        fz, cz = _image_range(c[2], r, grid_lo[2], glen[2], box_len[2], periodic[2])
        for sx in range(fx, fx + cx):
            px = c[0] + sx * box_len[0]
            kx0 = max(0, int(math.floor((px - r - grid_lo[0]) / cell[0])))
            kx1 = min(nx - 1, int(math.floor((px + r - grid_lo[0]) / cell[0])))
            for sy in range(fy, fy + cy):
                py = c[1] + sy * box_len[1]
                ky0 = max(0, int(math.floor((py - r - grid_lo[1]) / cell[1])))
                ky1 = min(ny - 1, int(math.floor((py + r - grid_lo[1]) / cell[1])))
                for sz in range(fz, fz + cz):
                    pz = c[2] + sz * box_len[2]
                    kz0 = max(0, int(math.floor((pz - r - grid_lo[2]) / cell[2])))
                    kz1 = min(nz - 1, int(math.floor((pz + r - grid_lo[2]) / cell[2])))
                    for kx in range(kx0, kx1 + 1):
                        ax0 = (grid_lo[0] + kx * cell[0] - px) / r
                        ax1 = (grid_lo[0] + (kx + 1) * cell[0] - px) / r
                        for ky in range(ky0, ky1 + 1):
                            ay0 = (grid_lo[1] + ky * cell[1] - py) / r
                            ay1 = (grid_lo[1] + (ky + 1) * cell[1] - py) / r
                            for kz in range(kz0, kz1 + 1):
                                az0 = (grid_lo[2] + kz * cell[2] - pz) / r
                                az1 = (grid_lo[2] + (kz + 1) * cell[2] - pz) / r
                                if ax0 <= -1.0 and ax1 >= 1.0 and ay0 <= -1.0 and ay1 >= 1.0 and az0 <= -1.0 and az1 >= 1.0:
                                    v = 4.0 / 3.0 * _PI
                                else:
                                    v = _unit_ball_in_cuboid(ax0, ax1, ay0, ay1, az0, az1)
                                out[kx, ky, kz] += v * r * r * r
    return out
