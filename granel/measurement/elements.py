"""Granular elements as extensive sums, and the intensive fields they give.

A cell's sums (particle volume, sum of dx F over contacts, moments of
positions and velocities) add exactly, so a 5d x 8d x 5d box is the sum of
its 2 x 2 block of 2.5d cells: its stress is the (volume-weighted) mean of
the four cells' stresses, and its velocity gradient is a fresh least-squares
fit over all the box's particles, because the fit depends on the particles
only through these moments.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..model.frame import Frame
from .eigen import sym_eigvalsh3
from .grid import CellGrid
from .kernels import assign_cells_range, contact_stress_into, fluctuation_moments_into, particle_moments_into
from .packing import deposit_volumes, overlap_bound
from .threads import resolve_threads, run_ranges, split_by_weight, split_evenly

from ..errors import InputError

__all__ = ["ElementSums", "cell_sums", "block_sums", "intensive_fields", "combine", "COMBINE_RULES", "SUMS"]


#: how a sum over a block's cells combines the cells' sums, each declared once on its field of
#: :class:`ElementSums` (``field(metadata=combine(...))``); delta is a cell's centre less its block's:
#:
#: * ``additive``: the block's sum is the cells' sum (volumes, forces, masses, velocities);
#: * ``first moment`` of positions (about each element's centre): sum_x + n delta, n the count;
#: * ``second moment``: sum_xx + sum_x delta^T + delta sum_x^T + n delta delta^T;
#: * ``cross moment`` of a vector v with positions: sum_vx + sum_v delta^T.
COMBINE_RULES = ("additive", "first moment", "second moment", "cross moment")


def combine(rule: str, **partners: str) -> dict:
    """A sum's declared rule (one of :data:`COMBINE_RULES`) and the sums it needs: ``count`` for a first
    moment, ``count`` and ``first`` for a second moment, ``vector`` for a cross moment."""
    if rule not in COMBINE_RULES:
        raise ValueError(f"combine rule {rule!r}: expected one of {COMBINE_RULES}")
    return {"combine": rule, **partners}


@dataclass(frozen=True)
class ElementSums:
    """Extensive per-element sums on an (nx, ny, nz) array of elements.

    Moments are taken about each element's centre. Units: d, tau, m, m g. Every sum declares how a
    block of cells combines it (:func:`combine`, :data:`COMBINE_RULES`): :func:`block_sums` reads the
    declarations, and a sum without one is refused when the module loads.
    """

    centres: tuple  # three 1-D arrays: element centres along x, y, z (d)
    size: np.ndarray  # (3,) element edge lengths (d)
    volume: np.ndarray = field(metadata=combine("additive"))  # (nx, ny, nz) element volume inside the box (d^3)
    particle_volume: np.ndarray = field(metadata=combine("additive"))  # (nx, ny, nz) exact sphere volume inside (d^3)
    stress: np.ndarray = field(metadata=combine("additive"))  # (nx, ny, nz, 3, 3) sum of dx F (m g d)
    count: np.ndarray = field(metadata=combine("additive"))  # (nx, ny, nz) particles with centres inside
    s_x: np.ndarray = field(metadata=combine("first moment", count="count"))  # (..., 3) sum of dx
    s_v: np.ndarray = field(metadata=combine("additive"))  # (..., 3) sum of v
    s_xx: np.ndarray = field(metadata=combine("second moment", count="count", first="s_x"))  # (..., 3, 3) sum of dx dx^T
    s_vx: np.ndarray = field(metadata=combine("cross moment", vector="s_v"))  # (..., 3, 3) sum of v dx^T
    s_m: np.ndarray = field(metadata=combine("additive"))  # (...) sum of m
    s_mv: np.ndarray = field(metadata=combine("additive"))  # (..., 3) sum of m v
    s_mvv: np.ndarray = field(metadata=combine("additive"))  # (..., 3, 3) sum of m v v^T
    s_vv: np.ndarray = field(metadata=combine("additive"))  # (...) sum of |v|^2
    s_w: np.ndarray = field(metadata=combine("additive"))  # (..., 3) sum of omega
    s_ww: np.ndarray = field(metadata=combine("additive"))  # (...) sum of |omega|^2

    @property
    def shape(self):
        return self.volume.shape


def _declared_sums() -> tuple:
    """The sums of :class:`ElementSums` with their rules; refuses a sum without one (a forgotten rule
    would leave that field 0 on every block)."""
    out = []
    for f in fields(ElementSums):
        if f.name in ("centres", "size"):
            continue
        rule = f.metadata.get("combine")
        if rule not in COMBINE_RULES:
            raise TypeError(f"ElementSums.{f.name} declares no combine rule: give it field(metadata=combine(...))")
        out.append((f.name, dict(f.metadata)))
    return tuple(out)


#: every sum and its rule, checked once when the module loads
SUMS = _declared_sums()


#: parameters of the least-squares fit of each velocity component (v0 and a row of L)
FIT_PARAMETERS = 4

#: most sphere-cell overlaps (periodic images included) one frame may ask the exact packing fraction
#: for (an upper bound, periodic images included; a few hundred ns each): the study's cells and
#: particles count at most 27 per particle, 2.7e6 for 1e5 particles; 1d cells 81, 8.1e6
MAX_OVERLAPS = 20_000_000


def _check_overlap_work(frame: Frame, grid: CellGrid) -> None:
    """Refuse a frame whose particles are so large against the cells (or the period) that the exact
    packing fraction would intersect an absurd number of sphere-cell pairs."""
    if len(frame) == 0:
        return
    box = frame.box
    total = overlap_bound(frame.radius, grid.cell, np.asarray(grid.shape, dtype=np.int64), box.lengths, box.periodic)
    if total > MAX_OVERLAPS:
        raise InputError(
            f"the largest particle (radius {frame.radius.max():.3g} d) against cells of {grid.cell.tolist()} d "
            f"makes about {total:.3g} sphere-cell overlaps to compute, more than the limit of {MAX_OVERLAPS:.0e}; "
            "lengths are in particle diameters d (radius 0.5 for the study's particles): convert the frame's "
            "units, or use larger cells"
        )


def cell_sums(frame: Frame, grid: CellGrid, threads: int | None = None) -> ElementSums:
    """The extensive sums of every cell of ``grid`` for one frame.

    ``threads`` (default: every available core) splits the work; the sums are bitwise the same for
    any number of threads (threads.py).
    """
    box = frame.box
    for ax in np.flatnonzero(box.periodic):
        if grid.hi[ax] - grid.lo[ax] > box.lengths[ax] * (1 + 1e-12):
            raise InputError(
                f"the grid spans {grid.hi[ax] - grid.lo[ax]:g} d along the periodic axis {'xyz'[ax]}, "
                f"longer than the period {box.lengths[ax]:g} d; use CellGrid.for_box(box, cell)"
            )
    threads = resolve_threads(threads)
    shape = np.asarray(grid.shape, dtype=np.int64)
    n_cells = grid.n_cells
    _check_overlap_work(frame, grid)
    n = len(frame)
    particle_volume = deposit_volumes(frame.x, frame.radius, grid.lo, grid.cell, shape, box.lo, box.lengths,
                                      box.periodic, threads)
    particle_ranges = split_evenly(n, threads)
    cell_of = np.empty(n, np.int64)
    offset = np.empty((n, 3))
    run_ranges(lambda a, b: assign_cells_range(frame.x, grid.lo, grid.cell, shape, box.lengths, box.periodic, a, b,
                                               cell_of, offset), particle_ranges)
    # cells split so that each thread gets about as many particles (and so contacts)
    cell_ranges = split_by_weight(np.bincount(cell_of[cell_of >= 0], minlength=n_cells), threads)
    c = frame.contacts
    stress = np.zeros((n_cells, 3, 3))
    moments = (np.zeros(n_cells), np.zeros((n_cells, 3)), np.zeros((n_cells, 3)), np.zeros((n_cells, 3, 3)),
               np.zeros((n_cells, 3, 3)), np.zeros(n_cells), np.zeros((n_cells, 3)), np.zeros((n_cells, 3, 3)))
    fluctuations = (np.zeros(n_cells), np.zeros((n_cells, 3)), np.zeros(n_cells))

    def stress_and_moments(k0, k1):
        contact_stress_into(cell_of, frame.x, c.i, c.j, c.point, c.force, box.lengths, box.periodic, k0, k1, stress)
        particle_moments_into(cell_of, offset, frame.v, frame.mass, k0, k1, *moments)
        fluctuation_moments_into(cell_of, frame.v, frame.omega, k0, k1, *fluctuations)

    run_ranges(stress_and_moments, cell_ranges)
    g = grid.shape
    count, s_x, s_v, s_xx, s_vx, s_m, s_mv, s_mvv = (m.reshape(g + m.shape[1:]) for m in moments)
    s_vv, s_w, s_ww = (m.reshape(g + m.shape[1:]) for m in fluctuations)
    return ElementSums(
        centres=grid.centres,
        size=grid.cell.copy(),
        volume=grid.volume_in_box(box),
        particle_volume=particle_volume,
        stress=stress.reshape(g + (3, 3)),
        count=count,
        s_x=s_x,
        s_v=s_v,
        s_xx=s_xx,
        s_vx=s_vx,
        s_m=s_m,
        s_mv=s_mv,
        s_mvv=s_mvv,
        s_vv=s_vv,
        s_w=s_w,
        s_ww=s_ww,
    )


def _cell_counts(name: str, value) -> tuple[int, int, int]:
    """3 positive whole numbers of cells, refusing fractions (1.5), bools and strings."""
    try:
        items = list(value)
    except TypeError:
        raise InputError(f"{name}: expected 3 positive whole numbers of cells, got {value!r}") from None
    ok = len(items) == 3 and all(
        not isinstance(b, (bool, np.bool_, str)) and isinstance(b, (int, float, np.integer, np.floating))
        and float(b).is_integer() and b >= 1 for b in items)
    if not ok:
        raise InputError(f"{name}: expected 3 positive whole numbers of cells, got {value!r}")
    return tuple(int(b) for b in items)


def block_sums(sums: ElementSums, block=(2, 1, 2), stride=None) -> ElementSums:
    """Combine blocks of ``block`` cells into larger elements.

    Parameters
    ----------
    block : 3 ints
        Cells per element along x, y, z; (2, 1, 2) turns the 2.5d x 8d x 2.5d
        cells into the study's 5d x 8d x 5d boxes.
    stride : 3 ints or None
        Step between neighbouring elements, in cells. ``None`` (default) is
        ``block``: elements tile the grid without overlap. ``(1, 1, 1)``
        gives overlapping elements centred on every interior cell vertex.
        Cells beyond the last whole block along an axis are left out.
    """
    block = _cell_counts("block", block)
    stride = block if stride is None else _cell_counts("block stride", stride)
    shape = sums.shape
    if any(b > n for b, n in zip(block, shape)):
        raise InputError(f"block {block} is larger than the grid {shape}")
    n_out = tuple((n - b) // s + 1 for n, b, s in zip(shape, block, stride))
    centres = tuple(
        np.array([c[k * s : k * s + b].mean() for k in range(m)]) for c, b, s, m in zip(sums.centres, block, stride, n_out)
    )
    out = {name: 0.0 for name, _ in SUMS}
    for ox in range(block[0]):
        for oy in range(block[1]):
            for oz in range(block[2]):
                sl = tuple(slice(o, o + s * (m - 1) + 1, s) for o, s, m in zip((ox, oy, oz), stride, n_out))
                # offset of this cell's centre from its element's centre (same for every element)
                delta = np.array([(o - (b - 1) / 2.0) * h for o, b, h in zip((ox, oy, oz), block, sums.size)])
                for name, rule in SUMS:
                    for term in _terms(sums, sl, delta, name, rule):  # added one by one: the same order as ever
                        out[name] = out[name] + term
    return ElementSums(centres=centres, size=sums.size * np.array(block), **out)


def _terms(sums: ElementSums, sl, delta: np.ndarray, name: str, rule: dict) -> list:
    """One cell's contributions to its block's sum ``name`` by the sum's declared ``rule``."""
    own = getattr(sums, name)[sl]
    kind = rule["combine"]
    if kind == "additive":
        return [own]
    if kind == "first moment":
        return [own, getattr(sums, rule["count"])[sl][..., None] * delta]
    if kind == "second moment":
        n = getattr(sums, rule["count"])[sl][..., None]
        first = getattr(sums, rule["first"])[sl]
        return [own, first[..., :, None] * delta[None, :], delta[:, None] * first[..., None, :],
                n[..., None] * np.outer(delta, delta)]
    return [own, getattr(sums, rule["vector"])[sl][..., :, None] * delta[None, :]]  # a cross moment


def intensive_fields(sums: ElementSums, min_particles: int = 4, rank_tol: float = 1e-4) -> dict:
    """Packing fraction, stresses, mean velocity and least-squares velocity gradient.

    The velocity gradient minimises sum |v - v0 - L (x - xbar)|^2 over the
    element's particles: L = C_vx C_xx^-1 with the centred moments
    C_xx = sum (x - xbar)(x - xbar)^T and C_vx = sum (v - v0)(x - xbar)^T,
    v0 = mean velocity. An element with fewer than ``min_particles``
    particles, or whose particles (nearly) lie on a plane (smallest
    eigenvalue of C_xx below ``rank_tol`` times the largest), gets NaN for
    L and everything derived from it; ``kinematics_valid`` says which.
    (rank_tol = 1e-4: the particles' spread across their thinnest direction
    is under 1% of their widest, and the fit would amplify noise.) The mean
    velocity v0 and the kinetic stress need no fit and are reported for any
    element with at least one particle.

    The velocity fluctuation ``dv`` is the root mean square of the fit's residual,
    sqrt(sum |v - v0 - L (x - xbar)|^2 / (n - 4)): the particles' velocities about the element's own
    affine flow, with the 4 fitted parameters of each component taken off the n particles (so that for
    independent noise of variance s^2 per component its square averages 3 s^2); NaN where L is not
    fitted or n <= 4. ``granular_temperature`` is dv^2 / 3, per component. The spin fluctuation ``dw``
    is the sample standard deviation of the spins about their mean, sqrt(sum |omega - omega0|^2 /
    (n - 1)), for n >= 2 (docs/measurement.md).

    Returns a dict of arrays: phi, n_particles, T, T_kinetic, v0, L,
    kinematics_valid, dv, granular_temperature, dw.
    """
    if min_particles < 4:
        raise InputError(f"min_particles must be at least 4 (12 unknowns of v = L dx + v0), got {min_particles}")
    n = sums.count
    with np.errstate(invalid="ignore", divide="ignore"):
        vol = sums.volume
        phi = np.where(vol > 0, sums.particle_volume / np.where(vol > 0, vol, 1.0), np.nan)
        T = sums.stress / np.where(vol > 0, vol, np.nan)[..., None, None]
        safe_n = np.where(n > 0, n, 1.0)
        xbar = sums.s_x / safe_n[..., None]
        v0 = sums.s_v / safe_n[..., None]
        c_xx = sums.s_xx - n[..., None, None] * xbar[..., :, None] * xbar[..., None, :]
        c_vx = sums.s_vx - n[..., None, None] * v0[..., :, None] * xbar[..., None, :]
        c_xx = 0.5 * (c_xx + np.swapaxes(c_xx, -1, -2))
        eig = sym_eigvalsh3(c_xx)
        valid = (n >= min_particles) & (eig[..., 0] > rank_tol * eig[..., 2]) & (eig[..., 2] > 0)
        L = np.full(n.shape + (3, 3), np.nan)
        if np.any(valid):
            # L C_xx = C_vx  <=>  C_xx L^T = C_vx^T (C_xx symmetric)
            Lt = np.linalg.solve(c_xx[valid], np.swapaxes(c_vx[valid], -1, -2))
            L[valid] = np.swapaxes(Lt, -1, -2)
        # kinetic (streaming) stress -(1/V) sum m (v - v0)(v - v0)^T, tension positive
        kin = (
            sums.s_mvv
            - v0[..., :, None] * sums.s_mv[..., None, :]
            - sums.s_mv[..., :, None] * v0[..., None, :]
            + sums.s_m[..., None, None] * v0[..., :, None] * v0[..., None, :]
        )
        T_kinetic = -kin / np.where(vol > 0, vol, np.nan)[..., None, None]
        # the velocity fluctuation: the residual of the fit that gives L, sum |v - v0 - L (x - xbar)|^2 =
        # tr C_vv - L : C_vx, over its degrees of freedom (n particles, 4 parameters per component)
        c_vv = sums.s_vv - n * np.einsum("...a,...a->...", v0, v0)
        residual = c_vv - np.einsum("...ab,...ab->...", np.where(valid[..., None, None], L, 0.0), c_vx)
        fitted = valid & (n > FIT_PARAMETERS)
        dv2 = np.where(fitted, np.maximum(residual, 0.0) / np.where(fitted, n - FIT_PARAMETERS, 1.0), np.nan)
        w0 = sums.s_w / safe_n[..., None]
        c_ww = sums.s_ww - n * np.einsum("...a,...a->...", w0, w0)
        dw = np.where(n >= 2, np.sqrt(np.maximum(c_ww, 0.0) / np.where(n >= 2, n - 1, 1.0)), np.nan)
        v0 = np.where((n > 0)[..., None], v0, np.nan)
    return {
        "phi": phi,
        "n_particles": n.astype(np.int64),
        "T": T,
        "T_kinetic": T_kinetic,
        "v0": v0,
        "L": L,
        "kinematics_valid": valid,
        "dv": np.sqrt(dv2),
        "granular_temperature": dv2 / 3.0,
        "dw": dw,
    }

