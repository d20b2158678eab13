"""Walls, base and free surface: each element's distance to the nearest boundary, and the headline
numbers again without the elements near them (the wall test of the verdicts)."""

from __future__ import annotations

import math

import warnings

import numpy as np
import xarray as xr

from ..errors import InputError
from ..measurement.packing import clipped_area
from ..model.container import Container
from .postulates import INSIDE_PHI, _frames, mu_inside, phi_I0_fit
from .readings import Windows, coaxiality_readings
from .records import estimate_dict, finite_or_none


__all__ = ["EXCLUSION_DISTANCES", "EXCLUSION_HEADLINE", "EXCLUSION_RULE", "free_surface", "boundary_distance", "away_from_walls", "flow_boundaries", "pooled_away"]

#: distances (d) from the side walls, the base and the free surface within which elements are left out
#: in the wall test; the report's headline is EXCLUSION_HEADLINE
EXCLUSION_DISTANCES = (2.5, 5.0, 7.5)


EXCLUSION_HEADLINE = 5.0


#: how the wall test's boundaries are found (the report and numbers.json say it; a run whose container has
#: inclined walls, a hopper's, also leaves out the elements near them: :func:`inclined_distance`)
EXCLUSION_RULE = ("an element is left out when any part of it lies closer than the distance to a side wall "
                  "(x = the run box's x limits), the base (z = 0; in the push the top of the frozen layer and "
                  "moving block, z = frozen_below + speed min(t, arrest)), or the free surface; the free surface "
                  "of each frame and 2.5d column is the top face of the column's highest cell with phi > 0.5 "
                  "(for a 5d box the lower of its columns' surfaces); a window keeps an element kept in all its "
                  "snapshots")


class SideWalls(tuple):
    """The side walls' x (lo, hi), a pair as before, and ``inclined``: the container's inclined walls
    (:class:`granel.model.geometry.InclinedWall`; a hopper's), which an element near them is near a wall."""

    def __new__(cls, lo: float, hi: float, inclined=()):
        self = super().__new__(cls, (lo, hi))
        self.inclined = tuple(inclined)
        return self


def _segment_distance(px, pz, ax, az, bx, bz):
    ex, ez = bx - ax, bz - az
    s = np.clip(((px - ax) * ex + (pz - az) * ez) / (ex * ex + ez * ez), 0.0, 1.0)
    return np.hypot(px - ax - s * ex, pz - az - s * ez)


def inclined_distance(xl, xr, zb, zt, inclined) -> np.ndarray:
    """(x, z) the distance (d) from each element (faces ``xl``/``xr`` along x, ``zb``/``zt`` along z) to
    the nearest inclined wall's solid, 0 where they overlap (inf without inclined walls). Two disjoint
    convex shapes are nearest at a corner of one and an edge of the other."""
    d = np.full((len(xl), len(zb)), np.inf)
    for w in inclined:
        poly = w.polygon()
        for i in range(len(xl)):
            for k in range(len(zb)):
                if clipped_area(poly, xl[i], xr[i], zb[k], zt[k]) > 0.0:
                    d[i, k] = 0.0
                    continue
                rect = np.array([(xl[i], zb[k]), (xr[i], zb[k]), (xr[i], zt[k]), (xl[i], zt[k])])
                best = np.inf
                for a, b in ((poly, rect), (rect, poly)):  # corners of one against edges of the other
                    for q in range(len(b)):
                        best = min(best, float(np.min(_segment_distance(a[:, 0], a[:, 1], *b[q], *b[(q + 1) % len(b)]))))
                d[i, k] = min(d[i, k], best)
    return d


def _faces(fields: xr.Dataset, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper faces (d) of the elements along ``axis`` ("x" or "z")."""
    c = fields[axis].values
    size = fields.attrs.get("element_size")
    if size is not None:
        half = float(size[0 if axis == "x" else 2]) / 2
    else:
        half = float(c[1] - c[0]) / 2 if c.size > 1 else 0.5
    return c - half, c + half


def free_surface(cells: xr.Dataset, min_phi: float = INSIDE_PHI) -> np.ndarray:
    """(time, x) the free surface (d) of each frame and column of 2.5d cells: the top face of the
    column's highest cell (phi averaged over y) with phi > ``min_phi``; NaN where the column holds none."""
    phi = cells["phi"].mean("y").transpose("time", "x", "z").values if "y" in cells["phi"].dims else \
        cells["phi"].transpose("time", "x", "z").values
    _, top = _faces(cells, "z")
    filled = phi > min_phi
    any_filled = filled.any(axis=2)
    highest = filled.shape[2] - 1 - np.argmax(filled[:, :, ::-1], axis=2)
    return np.where(any_filled, top[highest], np.nan)


def boundary_distance(fields: xr.Dataset, cells: xr.Dataset, walls: tuple[float, float],
                      base) -> xr.DataArray:
    """(time, x, z) the distance (d) from each element of ``fields`` to the nearest boundary of the
    packing: a side wall at x = ``walls`` (or an inclined wall of a :class:`SideWalls`), the base at
    z = ``base`` (a number, or one per frame), or the free surface found on ``cells``
    (:func:`free_surface`, the same frames). Measured from the element's nearest face, 0 where the
    element reaches past a boundary; NaN where its columns hold no packing."""
    if fields.sizes["time"] != cells.sizes["time"]:
        raise InputError(f"boundary_distance: {fields.sizes['time']} frames of elements but "
                         f"{cells.sizes['time']} of cells; give the same frames")
    xl, xr_ = _faces(fields, "x")
    zb, zt = _faces(fields, "z")
    surface = free_surface(cells)
    cl, cr = _faces(cells, "x")
    over = (cl[None, :] < xr_[:, None] - 1e-9) & (cr[None, :] > xl[:, None] + 1e-9)  # (element x, cell column)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a box whose columns hold no packing: NaN
        top = np.stack([np.nanmin(np.where(over[k][None, :], surface, np.nan), axis=1) if over[k].any()
                        else np.full(surface.shape[0], np.nan) for k in range(len(xl))], axis=1)  # (time, x)
    base = np.broadcast_to(np.asarray(base, dtype=np.float64), (fields.sizes["time"],))
    side = np.minimum(xl - walls[0], walls[1] - xr_)  # (x,)
    side = np.minimum(side[:, None], inclined_distance(xl, xr_, zb, zt, getattr(walls, "inclined", ())))  # (x, z)
    below = zb[None, :] - base[:, None]  # (time, z)
    above = top[:, :, None] - zt[None, None, :]  # (time, x, z)
    d = np.minimum(np.minimum(side[None, :, :], below[:, None, :]), above)
    d = np.where(np.isnan(above), np.nan, np.maximum(d, 0.0))
    return xr.DataArray(d, dims=("time", "x", "z"), coords={"time": fields.time, "x": fields.x, "z": fields.z})


def _keep_frames(distance: xr.DataArray, fields: xr.Dataset, e: float) -> np.ndarray:
    """(frames, elements) True where the element lies at least ``e`` from every boundary, in the
    element order of :func:`granel.study.postulates._frames` on ``fields``."""
    dims = [d for d in fields["D0_norm"].dims if d != "time"]
    keep = (distance >= e).broadcast_like(fields["D0_norm"]).transpose("time", *dims)
    return keep.values.reshape(fields.sizes["time"], -1)


def away_from_walls(cells: xr.Dataset, boxes: xr.Dataset, walls: tuple[float, float], base, plan,
                    distances=EXCLUSION_DISTANCES, windows: Windows | None = None) -> tuple[dict, dict]:
    """The headline numbers of one flow's steady window without the elements within each distance of
    a side wall, the base or the free surface (:data:`EXCLUSION_RULE`): mu's 5 %, median and 95 %
    (2.5d cells) and every coaxiality reading at the plan's threshold (5d boxes). Returns the record of
    numbers.json and, for the pooled fits, the kept cells at each distance ({distance: Dataset})."""
    cell_distance = boundary_distance(cells, cells, walls, base)
    box_distance = boundary_distance(boxes, cells, walls, base)
    rows, kept_cells = [], {}
    windows = windows or Windows(boxes)
    inside_all = int(np.sum(cells["phi"].values > INSIDE_PHI))
    for e in distances:
        kept = cells.where(cell_distance >= e)
        kept_cells[e] = kept
        n_cells = int(np.sum(kept["phi"].values > INSIDE_PHI))
        keep = _keep_frames(box_distance, boxes, e)
        n_boxes = int(np.sum(keep & (_frames(boxes["phi"]) > INSIDE_PHI)))
        mu = {k: estimate_dict(v) for k, v in mu_inside(kept, n_boot=plan.n_boot).items()} if n_cells else None
        rows.append({"distance": e, "n_cell_values": n_cells, "fraction_of_cells": finite_or_none(n_cells / inside_all)
                     if inside_all else None, "n_box_values": n_boxes, "mu_inside": mu,
                     "coaxiality": {"readings": coaxiality_readings(boxes, plan.coaxiality_threshold, plan.n_boot,
                                                                    windows=windows.kept(keep))}})
    return {"rule": EXCLUSION_RULE, "walls_x": [finite_or_none(float(w)) for w in walls], "headline": EXCLUSION_HEADLINE,
            "distances": list(distances), "by_distance": rows}, kept_cells


def flow_boundaries(flow, cells: xr.Dataset, arrest_time: float):
    """The side walls (x of the run box's limits, none along a periodic x: a chute's; with the inclined
    walls of the run's container, :class:`SideWalls`) and the base of a flow's packing
    (:class:`granel.study.products.FlowData`), one per frame of ``cells``: z = 0 (a run with a container,
    :mod:`granel.model.container`: its lower z plane), or in the push the top of the frozen layer and
    moving block."""
    box = flow.run[0].box
    container = (getattr(flow.run, "metadata", None) or {}).get("container") or {}
    lo, hi = (-math.inf, math.inf) if box.periodic[0] else (float(box.lo[0]), float(box.hi[0]))  # a chute: no side walls
    walls = SideWalls(lo, hi, Container.from_dict(container).walls if container else ())
    floor = (container.get("lo") or [None, None, None])[2]
    if flow.boundary is not None:
        base = flow.boundary.floor(cells.time.values, arrest_time)
    else:
        base = np.full(cells.sizes["time"], 0.0 if floor is None else float(floor))
    return walls, base


def pooled_away(kept_cells: dict, plan) -> dict:
    """The phi-|I0| fits (both norms) of the cells of every flow at least each distance from the
    boundaries (:func:`away_from_walls`)."""
    rows = []
    for e in EXCLUSION_DISTANCES:
        cells = [kept[e] for kept in kept_cells.values()]
        row = {"distance": e, "phi_I0": {}}
        for norm in ("frobenius", "gamma_dot"):
            fit = phi_I0_fit(cells, norm=norm, n_boot=plan.n_boot)
            row["phi_I0"][norm] = {"slope": estimate_dict(fit.slope), "intercept": estimate_dict(fit.intercept),
                                   "n_cells": fit.n_cells, "reading": fit.reading}
        rows.append(row)
    return {"rule": EXCLUSION_RULE, "headline": EXCLUSION_HEADLINE, "distances": list(EXCLUSION_DISTANCES),
            "by_distance": rows}
