"""LAMMPS's raw arrays -> :class:`granel.Frame`: pure numpy, testable without LAMMPS.

The in-process extraction (:mod:`granel.simulation.engines.lammps_extract`), the reader of dump files
written under MPI and the importers of LAMMPS and LIGGGHTS dumps (:mod:`granel.files.importers`) hand
their arrays to :func:`build_frame`; it is here, in the file layer, as the format of LAMMPS's columns
that the engine and the importers share (the engines use :mod:`granel.files`, never the other way).

Conventions of the frame
------------------------
* Rows of the frame's particle arrays are LAMMPS's local atom order at that
  instant (it re-sorts atoms from time to time); ``ids`` are the atom ids.
  Contacts' ``i`` and ``j`` are rows, never ids.
* Positions are wrapped into the box along periodic axes (LAMMPS lets local
  atoms stray slightly outside between re-neighbourings).
* The contact point of a particle pair is the middle of the overlap, at
  distance ``R_i - delta/2`` from the centre of ``i`` along the line of
  centres, computed with the minimum image across periodic axes; it lies
  within ``R_i`` of ``x[i]`` and is not wrapped, so near a periodic boundary
  it may be up to ``R_i`` outside the box and up to a period away from
  ``x[j]``: take ``point - x[j]`` with the minimum image.
* Each particle pair appears once, with ``force`` the force on ``i``.
* Units are LAMMPS's, which are granel's when the simulation uses
  ``units lj`` with d = m = g = 1 (docs/physics.md).

"""

from __future__ import annotations

import numpy as np

from ..errors import EngineError
from ..model.frame import Contacts, Frame

__all__ = ["CONTACT_COLUMNS", "LammpsFrameError", "build_frame", "has_repeated_pair", "overlap_midpoints",
           "rows_of_ids"]


#: Columns of the ``compute pair/local`` the frame converter reads, in order (the LAMMPS input,
#: :mod:`granel.simulation.engines.lammps_input`, writes its computes with them).
CONTACT_COLUMNS = ("p1", "p2", "p3", "fx", "fy", "fz", "dist")


class LammpsFrameError(EngineError):
    """The LAMMPS state cannot be converted faithfully; the message says why."""


def rows_of_ids(ids: np.ndarray, atom_ids: np.ndarray, who: str = "contact", order: np.ndarray | None = None
                ) -> np.ndarray:
    """Rows of ``ids`` holding each of ``atom_ids`` (``order``: ``argsort(ids)``, if already at hand);
    an id that is not there is an error naming it and ``who`` asked for it."""
    order = np.argsort(ids, kind="stable") if order is None else order
    sorted_ids = ids[order]
    n = len(ids)
    k = np.clip(np.searchsorted(sorted_ids, atom_ids), 0, max(n - 1, 0))
    missing = np.ones(len(atom_ids), bool) if n == 0 else sorted_ids[k] != atom_ids
    if np.any(missing):
        raise LammpsFrameError(f"{who} names atom id {int(atom_ids[missing][0])}, which is not a local atom")
    return order[k]


def overlap_midpoints(x, radius, ii, jj, n, r):
    """Contact points in the middle of the overlap of spheres ii and jj: n the unit vector from j to i
    (minimum image), r their distance."""
    overlap = radius[ii] + radius[jj] - r
    return x[ii] - n * (radius[ii] - 0.5 * overlap)[:, None]


def has_repeated_pair(ii: np.ndarray, jj: np.ndarray, n: int) -> bool:
    """Whether an unordered pair of rows (ii[k], jj[k]) appears twice: one sort of a 1-D key."""
    lo, hi = np.minimum(ii, jj).astype(np.int64), np.maximum(ii, jj).astype(np.int64)
    key = np.sort(lo * max(n, 1) + hi)
    return bool(np.any(key[1:] == key[:-1]))


#: factor on the rounding bounds of printed numbers in the pair checks (the bounds are worst cases of each
#: rounding; the factor covers the float arithmetic on top of them)
SAFETY = 1.5


def build_frame(time, ids, x, v, omega, radius, mass, box, pair_ids=None, pair_values=None, walls=None,
                names=("gpair", "gpair_ids"), printed=None) -> Frame:
    """A Frame from LAMMPS's raw per-atom and per-contact arrays (no LAMMPS needed).

    Shared by :func:`frame_from_lammps` (in process) and the reader of LAMMPS
    dump files written under MPI. ``pair_ids`` (P, 2): atom ids of each
    pair row; ``pair_values`` (P, 7): the columns ``CONTACT_COLUMNS`` of
    ``compute pair/local`` (a ``dist`` of NaN: not known, so not checked against the
    positions); ``walls``: fix id -> (N, 8) ``contacts`` array with rows in the order of
    ``ids``. ``x`` is wrapped into ``box`` here. ``printed``: for numbers read back from text, their
    rounding (:class:`granel.files.importers.printed.Printed`), which widens the checks that the pair
    rows name the atoms they describe; None: numbers at full precision (checked to 1e-8).
    """
    pair_compute, ids_compute = names
    x = box.wrap(x)
    order = np.argsort(ids, kind="stable")

    def row_of(atom_ids: np.ndarray) -> np.ndarray:
        return rows_of_ids(ids, atom_ids, order=order)

    ci, cj, cpoint, cforce = [], [], [], []

    # --- particle-particle contacts --------------------------------------
    if pair_values is not None:
        a = np.asarray(pair_values, dtype=np.float64).reshape(-1, len(CONTACT_COLUMNS))
        p = np.asarray(pair_ids, dtype=np.float64).reshape(-1, 2)
        if a.shape[0] != p.shape[0]:
            raise LammpsFrameError(
                f"compute {pair_compute} has {a.shape[0]} rows but {ids_compute} has {p.shape[0]}: "
                "give both `cutoff radius` and the same group"
            )
        if a.shape[0]:
            ii = row_of(np.rint(p[:, 0]).astype(np.int64))
            jj = row_of(np.rint(p[:, 1]).astype(np.int64))
            ft, fn, dist = a[:, 0:3], a[:, 3:6], a[:, 6]
            d = box.minimum_image(x[ii] - x[jj])
            r = np.linalg.norm(d, axis=1)
            if np.any(r == 0):
                raise LammpsFrameError("two atoms in contact sit at the same position")
            nvec = d / r[:, None]
            # rows of the two computes must describe the same pair
            fn_mag = np.linalg.norm(fn, axis=1)
            ft_mag = np.linalg.norm(ft, axis=1)
            scale = fn_mag + ft_mag + 1e-300
            off_dist = 1e-8 * np.maximum(1.0, dist)
            off_angle = np.full(len(r), 1e-8)
            if printed is not None:  # the numbers as printed, and so rounded
                off_dist = off_dist + SAFETY * printed.distance_error(np.where(np.isfinite(dist), dist, r))
                off_angle = off_angle + SAFETY * printed.direction_error(r)
            bad = (
                (np.isfinite(dist) & (np.abs(r - dist) > off_dist))
                | (np.linalg.norm(np.cross(fn, nvec), axis=1) > off_angle * scale)
                | (np.abs(np.einsum("ij,ij->i", ft, nvec)) > off_angle * scale)
            )
            if np.any(bad):
                k = int(np.argmax(bad))
                angle = np.degrees(np.arcsin(min(1.0, float(np.linalg.norm(np.cross(fn[k], nvec[k])) / scale[k]))))
                raise LammpsFrameError(
                    f"rows of compute {pair_compute} and {ids_compute} do not correspond (row {k}: "
                    f"atoms {int(p[k, 0])}, {int(p[k, 1])} at distance {r[k]:.6g}, compute says {dist[k]:.6g}, "
                    f"allowed {off_dist[k]:.2g}; the normal force is {angle:.3g} deg off the line between them, "
                    f"allowed {np.degrees(off_angle[k]):.2g}); pair_compute must be "
                    f"`pair/local {' '.join(CONTACT_COLUMNS)} cutoff radius`, with its rows in the order of "
                    "`property/local patom1 patom2` (the same group and cutoff)"
                )
            if has_repeated_pair(ii, jj, len(ids)):
                raise LammpsFrameError(
                    "a particle pair appears twice in the contact computes (box period below two "
                    "diameters, or newton off across ranks)"
                )
            ci.append(ii)
            cj.append(jj)
            cpoint.append(overlap_midpoints(x, radius, ii, jj, nvec, r))
            cforce.append(fn + ft)

    # --- wall contacts ----------------------------------------------------
    for fid, arr in (walls or {}).items():
        arr = np.asarray(arr, dtype=np.float64)
        touching = np.flatnonzero(arr[:, 0] > 0.5)
        rtol = 1e-12 if printed is None else 1e-12 + 2.0 * SAFETY * printed.radius
        if touching.size and not np.allclose(arr[touching, 7], radius[touching], rtol=rtol, atol=0):
            raise LammpsFrameError(f"fix {fid}: column 8 is not the radius; not a fix wall/gran contacts array")
        ci.append(touching)
        cj.append(np.full(touching.size, -1, np.int64))
        cpoint.append(arr[touching, 4:7])
        cforce.append(arr[touching, 1:4])

    if ci:
        contacts = Contacts(
            np.concatenate(ci), np.concatenate(cj), np.concatenate(cpoint), np.concatenate(cforce)
        )
    else:
        contacts = Contacts.empty()

    return Frame(time, ids, x, v, omega, radius, mass, box, contacts)

