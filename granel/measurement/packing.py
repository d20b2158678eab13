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

from .threads import run_ranges, split_evenly

__all__ = ["sphere_cuboid_volume", "deposit_volumes", "count_pieces", "fill_pieces", "add_pieces", "cell_volumes",
           "clipped_area"]

_PI = math.pi


@nb.njit(cache=True, nogil=True, inline="always")
def _clip1(t):
    return -1.0 if t < -1.0 else (1.0 if t > 1.0 else t)


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
def _sqrt_term(a, z, s):
    """a * integral of sqrt(1 - a^2 - z^2) dz, with s = sqrt(1 - a^2 - z^2)."""
    if a == 0.0:
        return 0.0
    return a * 0.5 * (z * s + (1.0 - a * a) * math.atan2(z, s))


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
def _corner(a, b, c):
    """W(a, b, c) = vol{x > a, y > b, z > c} of the unit ball, a, b, c >= 0."""
    if a * a + b * b + c * c >= 1.0:
        return 0.0
    z_top = math.sqrt(1.0 - a * a - b * b)
    # at z_top: 1 - a^2 - z^2 = b^2 and 1 - b^2 - z^2 = a^2 exactly
    top = _corner_primitive(a, b, z_top, b, a)
    bottom = _corner_primitive(a, b, c, math.sqrt(max(1.0 - a * a - c * c, 0.0)), math.sqrt(max(1.0 - b * b - c * c, 0.0)))
    return top - bottom


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
def _below(a, b, c):
    """vol{x < a, y < b, z < c} of the unit ball (reflection of _above)."""
    return _above(-a, -b, -c)


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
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


@nb.njit(cache=True, nogil=True)
def _image_range(c, r, lo, length, period, periodic):
    """Image shifts (first, count) of a sphere along one axis that touch [lo, lo+length]."""
    if not periodic:
        return 0, 1
    # shifts s * period with the sphere [c - r, c + r] + s*period meeting [lo, lo + length]
    first = math.ceil((lo - (c + r)) / period)
    last = math.floor((lo + length - (c - r)) / period)
    return first, max(0, last - first + 1)


@nb.njit(cache=True, nogil=True, inline="always")
def _slab(t0, t1):
    """vol{t0 < x < t1} of the unit ball: pi [(t1 - t1^3/3) - (t0 - t0^3/3)], offsets clipped to [-1, 1]."""
    t0 = _clip1(t0)
    t1 = _clip1(t1)
    if t1 <= t0:
        return 0.0
    return _PI * ((t1 - t0) - (t1 * t1 * t1 - t0 * t0 * t0) / 3.0)


@nb.njit(cache=True, nogil=True)
def _lower_left(a, b, c):
    """vol{x < a, y < b, z < c} of the unit ball, offsets clipped to [-1, 1].

    The cheap cases first: an offset at -1 (nothing), all three at 1 (the ball), two at 1 (a cap, a
    polynomial); the rest takes the corner formula.
    """
    if a <= -1.0 or b <= -1.0 or c <= -1.0:
        return 0.0
    n_free = int(a >= 1.0) + int(b >= 1.0) + int(c >= 1.0)
    if n_free == 3:
        return 4.0 / 3.0 * _PI
    if n_free == 2:
        t = a if a < 1.0 else (b if b < 1.0 else c)
        return _slab(-1.0, t)
    if n_free == 1:
        if a >= 1.0:
            return _quadrant(b, c)
        if b >= 1.0:
            return _quadrant(a, c)
        return _quadrant(a, b)
    return _below(a, b, c)


@nb.njit(cache=True, nogil=True)
def _quadrant(a, c):
    """vol{x < a, z < c} of the unit ball, the third axis free, a and c in (-1, 1).

    By reflection this is vol{x > u, z > w} with u = -a, w = -c; offsets of either sign reduce, by
    complements, to one corner W(|u|, 0, |w|) (doubled: both halves of the free axis) and caps.
    """
    u = -a
    w = -c
    both = 2.0 * _corner(abs(u), 0.0, abs(w))
    if u >= 0.0 and w >= 0.0:
        return both
    if u < 0.0 and w >= 0.0:
        return _slab(w, 1.0) - both
    if u >= 0.0:
        return _slab(u, 1.0) - both
    return 4.0 / 3.0 * _PI - _slab(-1.0, u) - _slab(-1.0, w) + both


@nb.njit(cache=True, nogil=True, inline="always")
def _wrap(c, lo, length, periodic):
    """The image of c in [lo, lo + length) along a periodic axis (c itself along others). A centre
    already inside skips the floating modulo, which gives the same value there."""
    if not periodic:
        return c
    t = c - lo
    if t < 0.0 or t >= length:
        t = t % length
    return lo + t


@nb.njit(cache=True, nogil=True, inline="always")
def _corner_pieces(faces, lower_left, mx, my, mz, base, ny, nz, r3, piece_cell, piece_volume, k):
    """The pieces of one sphere image cut along two or three axes, from the lower-left volumes at the
    corners of its cells (inclusion-exclusion), stored from row ``k``; returns the next row."""
    for i in range(mx + 1):
        for j in range(my + 1):
            for q in range(mz + 1):
                lower_left[i, j, q] = _lower_left(faces[0, i], faces[1, j], faces[2, q])
    for i in range(mx):
        for j in range(my):
            for q in range(mz):
                v = (lower_left[i + 1, j + 1, q + 1] - lower_left[i, j + 1, q + 1]
                     - lower_left[i + 1, j, q + 1] - lower_left[i + 1, j + 1, q]
                     + lower_left[i, j, q + 1] + lower_left[i, j + 1, q] + lower_left[i + 1, j, q]
                     - lower_left[i, j, q])
                piece_cell[k] = base + (i * ny + j) * nz + q
                # a difference of volumes near 4/3 pi: a piece that only grazes its
                # cell can come out a round-off below zero (1e-16 of the ball)
                piece_volume[k] = max(v, 0.0) * r3
                k += 1
    return k


@nb.njit(cache=True, nogil=True)
def _pieces(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, start, stop, write, counts, first,
            piece_cell, piece_volume):
    """Visit the (image, cell) pieces of spheres ``start .. stop - 1`` in a fixed order: sphere, image
    shifts x, y, z, then cells kx, ky, kz. Without ``write``, count them into ``counts[p]``; with it,
    store sphere p's pieces (flat cell index, volume in d^3) at rows ``first[p], first[p] + 1, ...``.

    The volumes are differences of the lower-left volume F(a, b, c) = vol{x < a, y < b, z < c} at the
    faces of the cells the sphere meets: piece (i, j, k) is the sum over the 8 corners of its cell of
    +-F. F is evaluated once per face crossing, not once per piece, and a face outside the ball
    (offset clipped to +-1) makes F a quadrant, a cap or the ball, so a sphere cut by one x face and
    one z face costs one corner evaluation, not four. A sphere cut along one axis only is a row of
    slabs (polynomials), one inside a cell the ball's volume.

    (One loop over the spheres, no array-valued helpers: numba reference-counts every array it binds
    to a new name, and a call per sphere made half the time atomic counting.)
    """
    if stop <= start:
        return
    nx, ny, nz = shape[0], shape[1], shape[2]
    # face offsets along each axis and F at their crossings: scratch, grown (rarely) to the cells the
    # sphere at hand meets, which rounding can make one more than its diameter suggests
    faces = np.empty((3, 5))
    lower_left = np.empty((4, 4, 4))
    for p in range(start, stop):
        k = first[p] if write else 0
        r = radius[p]
        c0 = _wrap(x[p, 0], box_lo[0], box_len[0], periodic[0])
        c1 = _wrap(x[p, 1], box_lo[1], box_len[1], periodic[1])
        c2 = _wrap(x[p, 2], box_lo[2], box_len[2], periodic[2])
        fx, cx = _image_range(c0, r, grid_lo[0], nx * cell[0], box_len[0], periodic[0])
        fy, cy = _image_range(c1, r, grid_lo[1], ny * cell[1], box_len[1], periodic[1])
        fz, cz = _image_range(c2, r, grid_lo[2], nz * cell[2], box_len[2], periodic[2])
        r3 = r * r * r
        inv_r = 1.0 / r
        for sx in range(fx, fx + cx):
            px = c0 + sx * box_len[0]
            kx0 = max(0, int(math.floor((px - r - grid_lo[0]) / cell[0])))
            kx1 = min(nx - 1, int(math.floor((px + r - grid_lo[0]) / cell[0])))
            for sy in range(fy, fy + cy):
                py = c1 + sy * box_len[1]
                ky0 = max(0, int(math.floor((py - r - grid_lo[1]) / cell[1])))
                ky1 = min(ny - 1, int(math.floor((py + r - grid_lo[1]) / cell[1])))
                for sz in range(fz, fz + cz):
                    pz = c2 + sz * box_len[2]
                    kz0 = max(0, int(math.floor((pz - r - grid_lo[2]) / cell[2])))
                    kz1 = min(nz - 1, int(math.floor((pz + r - grid_lo[2]) / cell[2])))
                    mx, my, mz = kx1 - kx0 + 1, ky1 - ky0 + 1, kz1 - kz0 + 1
                    if mx <= 0 or my <= 0 or mz <= 0:
                        continue
                    if not write:
                        k += mx * my * mz
                        continue
                    widest = max(mx, my, mz)
                    if widest + 1 > faces.shape[1]:
                        faces = np.empty((3, widest + 1))
                    if mx + 1 > lower_left.shape[0] or my + 1 > lower_left.shape[1] or mz + 1 > lower_left.shape[2]:
                        lower_left = np.empty((max(mx + 1, lower_left.shape[0]), max(my + 1, lower_left.shape[1]),
                                               max(mz + 1, lower_left.shape[2])))
                    for q in range(mx + 1):
                        faces[0, q] = _clip1((grid_lo[0] + (kx0 + q) * cell[0] - px) * inv_r)
                    for q in range(my + 1):
                        faces[1, q] = _clip1((grid_lo[1] + (ky0 + q) * cell[1] - py) * inv_r)
                    for q in range(mz + 1):
                        faces[2, q] = _clip1((grid_lo[2] + (kz0 + q) * cell[2] - pz) * inv_r)
                    # an axis is cut if a face lies inside the ball along it
                    cut_x = mx > 1 or faces[0, 0] > -1.0 or faces[0, 1] < 1.0
                    cut_y = my > 1 or faces[1, 0] > -1.0 or faces[1, 1] < 1.0
                    cut_z = mz > 1 or faces[2, 0] > -1.0 or faces[2, 1] < 1.0
                    n_cut = int(cut_x) + int(cut_y) + int(cut_z)
                    base = (kx0 * ny + ky0) * nz + kz0
                    if n_cut <= 1:
                        # the whole ball in one cell, or slabs along the one cut axis
                        if cut_y:
                            axis, n_slabs, stride = 1, my, nz
                        elif cut_z:
                            axis, n_slabs, stride = 2, mz, 1
                        else:
                            axis, n_slabs, stride = 0, mx, ny * nz
                        for q in range(n_slabs):
                            piece_cell[k] = base + q * stride
                            if n_cut == 0:
                                piece_volume[k] = 4.0 / 3.0 * _PI * r3
                            else:
                                piece_volume[k] = _slab(faces[axis, q], faces[axis, q + 1]) * r3
                            k += 1
                        continue
                    k = _corner_pieces(faces, lower_left, mx, my, mz, base, ny, nz, r3, piece_cell, piece_volume, k)
        if not write:
            counts[p] = k


@nb.njit(cache=True, nogil=True)
def count_pieces(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, start, stop, counts):
    """counts[p] = number of (image, cell) pieces of sphere p, for p in [start, stop)."""
    _pieces(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, start, stop, False, counts, counts,
            np.empty(0, np.int64), np.empty(0))


@nb.njit(cache=True, nogil=True)
def fill_pieces(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, start, stop, first, piece_cell, piece_volume):
    """Pieces of spheres [start, stop): sphere p's go to rows first[p], first[p] + 1, ... (d^3)."""
    _pieces(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, start, stop, True, first, first,
            piece_cell, piece_volume)


@nb.njit(cache=True, nogil=True)
def overlap_bound(radius, cell, shape, box_len, periodic):
    """An upper bound on the (image, cell) pieces of all spheres, computed without visiting them: per
    axis, cells met (diameter / cell + 1, at most the grid) times images met (periodic axes)."""
    total = 0.0
    for p in range(radius.shape[0]):
        d = 2.0 * radius[p]
        work = 1.0
        for ax in range(3):
            # a segment of length d meets at most ceil(d / h) + 1 cells; rounding of its ends' cells can
            # add one more
            cells = min(float(shape[ax]), math.ceil(d / cell[ax]) + 2.0)
            images = math.ceil((d + shape[ax] * cell[ax]) / box_len[ax]) + 1.0 if periodic[ax] else 1.0
            work *= cells * images
        total += work
    return total


@nb.njit(cache=True, nogil=True)
def add_pieces(piece_cell, piece_volume, n_cells):
    """Sum the pieces into their cells, in row order (the order of a plain loop over spheres)."""
    out = np.zeros(n_cells)
    for k in range(piece_cell.shape[0]):
        out[piece_cell[k]] += piece_volume[k]
    return out


def deposit_volumes(x, radius, grid_lo, cell, shape, box_lo, box_len, periodic, threads: int = 1) -> np.ndarray:
    """Sum of sphere volumes inside each grid cell, periodic images included.

    Parameters
    ----------
    x : (N, 3) float64 particle centres, d.
    radius : (N,) float64, d.
    grid_lo, cell : (3,) float64, grid origin and cell edges, d.
    shape : (3,) int64, cells per axis.
    box_lo, box_len : (3,) float64, box corner and edge lengths (the periods), d.
    periodic : (3,) bool.
    threads : the spheres are split among this many threads (threads.py) to count and compute
        their pieces; the pieces are then added into the cells in sphere order, so the sums are
        bitwise the same for any number.

    Returns
    -------
    (nx, ny, nz) float64: particle volume in each cell, d^3. Parts of
    spheres outside the grid (beyond a wall, say) are not counted.
    """
    args = (x, radius, grid_lo, cell, shape, box_lo, box_len, periodic)
    n = x.shape[0]
    ranges = split_evenly(n, threads)
    counts = np.empty(n, np.int64)
    run_ranges(lambda a, b: count_pieces(*args, a, b, counts), ranges)
    first = np.zeros(n, np.int64)
    np.cumsum(counts[:-1], out=first[1:])
    total = int(first[-1] + counts[-1]) if n else 0
    piece_cell = np.empty(total, np.int64)
    piece_volume = np.empty(total)
    run_ranges(lambda a, b: fill_pieces(*args, a, b, first, piece_cell, piece_volume), ranges)
    nx, ny, nz = (int(k) for k in shape)
    return add_pieces(piece_cell, piece_volume, nx * ny * nz).reshape((nx, ny, nz))


# ---------------------------------------------------------------------- cells cut by inclined walls


def clipped_area(polygon: np.ndarray, x0: float, x1: float, z0: float, z1: float) -> float:
    """Area (d^2) of the convex ``polygon`` ((k, 2) corners in xz, either orientation) inside the
    rectangle [x0, x1] x [z0, z1]: the polygon clipped by the rectangle's four half-planes in turn
    (Sutherland-Hodgman), then the shoelace formula. Exact to round-off."""
    pts = [tuple(map(float, p)) for p in polygon]
    for axis, bound, keep_below in ((0, x0, False), (0, x1, True), (1, z0, False), (1, z1, True)):
        if not pts:
            break
        out = []
        for k, cur in enumerate(pts):
            prev = pts[k - 1]
            cur_in = cur[axis] <= bound if keep_below else cur[axis] >= bound
            prev_in = prev[axis] <= bound if keep_below else prev[axis] >= bound
            if cur_in != prev_in:  # the edge crosses the line: add the crossing
                t = (bound - prev[axis]) / (cur[axis] - prev[axis])
                cross = [prev[0] + t * (cur[0] - prev[0]), prev[1] + t * (cur[1] - prev[1])]
                cross[axis] = bound
                out.append(tuple(cross))
            if cur_in:
                out.append(cur)
        pts = out
    if len(pts) < 3:
        return 0.0
    area = 0.0
    for k, (x, z) in enumerate(pts):
        xp, zp = pts[k - 1]
        area += xp * z - x * zp
    return abs(0.5 * area)


def cell_volumes(grid, box, container=None) -> np.ndarray:
    """(nx, ny, nz) the volume (d^3) of each cell of ``grid`` that particles can occupy: inside ``box``
    (:meth:`granel.measurement.CellGrid.volume_in_box`: the walls' planes) and outside the solids of the
    container's inclined walls (:attr:`granel.model.container.Container.walls`, each a convex polygon in xz
    spanning all of y): per cell its xz rectangle within the box less its area inside each polygon
    (:func:`clipped_area`; the walls do not overlap), times the cell's extent in y. Without inclined walls
    it is ``grid.volume_in_box(box)`` itself."""
    volume = grid.volume_in_box(box)
    walls = () if container is None else tuple(getattr(container, "walls", ()))
    if not walls:
        return volume
    ex, ey, ez = grid.edges(0), grid.edges(1), grid.edges(2)
    x0, x1 = np.maximum(ex[:-1], box.lo[0]), np.minimum(ex[1:], box.hi[0])
    z0, z1 = np.maximum(ez[:-1], box.lo[2]), np.minimum(ez[1:], box.hi[2])
    dy = np.diff(ey) if box.periodic[1] else np.clip(np.minimum(ey[1:], box.hi[1]) - np.maximum(ey[:-1], box.lo[1]),
                                                      0.0, None)
    cut = np.zeros((len(x0), len(z0)))
    for w in walls:
        poly = w.polygon()
        (pxlo, pzlo), (pxhi, pzhi) = poly.min(axis=0), poly.max(axis=0)
        for i in np.flatnonzero((x1 > pxlo) & (x0 < pxhi) & (x1 > x0)):
            for k in np.flatnonzero((z1 > pzlo) & (z0 < pzhi) & (z1 > z0)):
                cut[i, k] += clipped_area(poly, x0[i], x1[i], z0[k], z1[k])
    return np.clip(volume - cut[:, None, :] * dy[None, :, None], 0.0, None)
