"""Frames from LIGGGHTS dumps: ``dump custom`` particles, ``compute pair/gran/local`` and ``compute
wall/gran/local`` contacts written by ``dump local``.

What is read (docs/import.md; the layout comes from LIGGGHTS-PUBLIC 3.x, src/compute_pair_gran_local.cpp):

* **Particles**: as for LAMMPS (:mod:`granel.files.importers.lammps`): columns by header name,
  ``id``, ``x y z``
  (or ``xu``/``xs``), ``radius`` or ``diameter``, ``mass`` or ``density``, ``vx vy vz``, ``omegax``...
  LIGGGHTS writes no ``ITEM: TIME``: give the time step (``dt``).
* **Contacts**: one ``compute pair/gran/local`` and its ``dump local`` columns ``c_ID[k]``. The compute's
  columns come in blocks whose order is fixed by the source, whatever the order of its keywords:
  ``pos`` (6) ``vel`` (6) ``id`` (3) ``force`` (3) ``force_normal`` (3) ``force_tangential`` (3)
  ``torque`` (3) ``torque_normal`` (3) ``torque_tangential`` (3) ``history`` (its width depends on the
  contact models) ``contactArea`` (1) ``delta`` (1) ``contactPoint`` (3) ``ms_id`` (2) ``heatFlux`` (1,
  always last). With no keywords the compute writes ``pos vel id force torque history contactArea``;
  with keywords, only those. granel needs ``id`` (atom 1, atom 2, periodic flag) and ``force`` (the
  total force on atom 1; or ``force_normal`` plus ``force_tangential``); the contact point is the
  middle of the overlap, from the particle dump's positions and radii, as for LAMMPS; ``delta``, when
  present, is checked against those positions.
* **Wall contacts**: ``compute wall/gran/local`` (mesh walls), the same blocks with other meanings:
  ``pos`` is the contact point on the wall then the particle's position, ``id`` is mesh, triangle and
  particle id, ``force`` the force on the particle. granel needs ``pos``, ``id`` and ``force``. Rows
  with ``delta <= 0`` (near misses LIGGGHTS lists) or no force are left out. Primitive walls (``fix
  wall/gran ... type`` planes, cylinders) have no such compute: their contacts are not in any dump.

LIGGGHTS prints compute values with ``%g``: six significant digits. Atom ids from 1,000,000 up come
out rounded (``1.23457e+06``): a rounded id that names no atom, or the wrong one (a "contact" far
apart), is refused with the fix (``dump_modify ID format``, a format per column); forces and
positions carry six digits, which is what the stress can be known to.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Iterator

import numpy as np

from ..lammps_convert import LammpsFrameError, has_repeated_pair, overlap_midpoints, rows_of_ids
from ...errors import InputError
from ...model.frame import Contacts, Frame
from .lammps import PARTICLE_NAMES, Follower, dump_files, frame_stream, particle_columns, particle_arrays, snapshot_time
from .snapshot import DumpError, DumpSnapshot, location

__all__ = ["read_liggghts", "liggghts_frames_of", "wall_groups_of", "BLOCKS", "DEFAULT_KEYWORDS", "local_layout"]

#: the blocks of compute pair/gran/local and wall/gran/local, in the order of their columns, and their
#: widths (history: set by the contact models, found from the column count)
BLOCKS = (("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3), ("force_tangential", 3),
          ("torque", 3), ("torque_normal", 3), ("torque_tangential", 3), ("history", None), ("contactArea", 1),
          ("delta", 1), ("contactPoint", 3), ("ms_id", 2), ("heatFlux", 1))
#: what the compute writes when it is given no keywords
DEFAULT_KEYWORDS = ("pos", "vel", "id", "force", "torque", "history", "contactArea")
_LOCAL_COLUMN = re.compile(r"^c_(.+)\[([0-9]+)\]$")
_KNOWN = tuple(name for name, _ in BLOCKS)


def _keywords(keywords, what: str) -> tuple[str, ...]:
    if keywords is None:
        return DEFAULT_KEYWORDS
    words = tuple(keywords.split() if isinstance(keywords, str) else keywords)
    unknown = [w for w in words if w not in _KNOWN]
    if unknown or not words:
        raise InputError(f"{what} keywords: {'unknown ' + ' '.join(unknown) if unknown else 'none given'}; "
                         f"compute pair/gran/local and wall/gran/local know {' '.join(_KNOWN)}")
    return words


def local_layout(keywords, n_columns: int, history_width: int | None = None) -> dict[str, tuple[int, int]]:
    """0-based [start, stop) of each block the compute writes, for its ``keywords`` (None: the
    defaults) and the highest column k of ``c_ID[k]`` in the dump. Without ``history_width`` the
    history is as wide as makes that the compute's last column; a dump may otherwise leave out
    trailing columns, but not hold more than the keywords make."""
    words = set(_keywords(keywords, "compute"))
    fixed = sum(width for name, width in BLOCKS if name in words and width is not None)
    if "history" in words:
        dnum = n_columns - fixed if history_width is None else history_width
        if dnum < 0:
            raise InputError(f"the compute's keywords ({' '.join(sorted(words))}) need {fixed} columns besides the "
                             f"history, more than the {n_columns} found; give the keywords the compute was defined "
                             "with, or, if the dump leaves out the compute's last columns, the history's width "
                             "(--history-width, --wall-history-width)")
    else:
        dnum = 0
    layout, k = {}, 0
    for name, width in BLOCKS:
        if name in words:
            w = dnum if name == "history" else width
            layout[name] = (k, k + w)
            k += w
    if k < n_columns:  # fewer is fine: a dump may leave out the compute's last columns
        raise InputError(f"the compute's keywords ({' '.join(sorted(words))}) make {k} columns, but the dump's highest "
                         f"column is c_ID[{n_columns}]; give the keywords the compute was defined with")
    return layout


class _LocalColumns:
    """Where each compute column sits in a dump local file: column k of the compute (1-based, as in
    ``c_ID[k]``) -> index in the file's rows."""

    def __init__(self, snap: DumpSnapshot, what: str, keywords, history_width: int | None, compute: str | None):
        found: dict[str, dict[int, int]] = {}
        for index, name in enumerate(snap.columns):
            m = _LOCAL_COLUMN.match(name)
            if m:
                found.setdefault(m.group(1), {})[int(m.group(2))] = index
        if compute is not None:
            if compute not in found:
                raise DumpError(f"{location(snap)}: no columns c_{compute}[k] in the {what} dump; found "
                                f"{' '.join(snap.columns)}")
            found = {compute: found[compute]}
        if len(found) != 1:
            raise DumpError(
                f"{location(snap)}: the {what} dump should hold the columns c_ID[1] c_ID[2] ... of one compute "
                f"{'pair' if what == 'contact' else 'wall'}/gran/local; found "
                f"{'none' if not found else 'computes ' + ', '.join(sorted(found))} among {' '.join(snap.columns)}"
                + ("; choose one with --compute" if len(found) > 1 else ""))
        (self.compute, self.index), = found.items()
        self.where = location(snap)
        try:
            self.layout = local_layout(keywords, max(self.index), history_width)
        except InputError as exc:
            raise DumpError(f"{self.where}: the {what} dump: {exc}") from None

    def block(self, snap: DumpSnapshot, name: str, width: int | None = None) -> np.ndarray | None:
        """The block's columns (rows, width), or None if the compute did not write it or the dump left
        one of its columns out."""
        if name not in self.layout:
            return None
        a, b = self.layout[name]
        if width is not None:
            b = a + width
        if not all(k + 1 in self.index for k in range(a, b)):
            return None
        return snap.data[:, [self.index[k + 1] for k in range(a, b)]]

    def need(self, snap: DumpSnapshot, name: str, what: str, width: int | None = None) -> np.ndarray:
        got = self.block(snap, name, width)
        if got is None:
            raise DumpError(
                f"{location(snap)}: the {what} dump lacks the {name} block of compute {self.compute} (columns "
                f"{self._span(name)}); granel needs id and force (or force_normal and force_tangential)"
                f"{' and pos' if what == 'wall' else ''}. Define the compute with these keywords and dump every "
                "column c_ID[1] ... of it, or give --pair-keywords/--wall-keywords as the compute was defined")
        return got

    def _span(self, name: str) -> str:
        if name not in self.layout:
            return "not written with these keywords"
        a, b = self.layout[name]
        return f"c_{self.compute}[{a + 1}]..[{b}]"

    def force(self, snap: DumpSnapshot, what: str) -> np.ndarray:
        force = self.block(snap, "force")
        if force is not None:
            return force
        normal, tangential = self.block(snap, "force_normal"), self.block(snap, "force_tangential")
        if normal is not None and tangential is not None:
            return normal + tangential
        return self.need(snap, "force", what)


#: what to tell a user whose ids LIGGGHTS's %g may have rounded
_ROUNDED_IDS = ("; LIGGGHTS prints compute values with %g (6 digits), which rounds atom ids from 1,000,000 up: "
                "write the dump local with every column in full, dump_modify ID format \"%.10g %.10g ...\" (one "
                "format per column)")


def _atom_ids(values: np.ndarray, snap: DumpSnapshot, what: str) -> np.ndarray:
    ids = np.rint(values).astype(np.int64)
    if not np.array_equal(ids, values):
        raise DumpError(f"{location(snap)}: the {what} dump's id columns hold non-integers; not the id block of a "
                        "pair/gran/local compute (check --pair-keywords/--wall-keywords)")
    return ids


def _rows(ids: np.ndarray, atom_ids: np.ndarray, snap: DumpSnapshot, particles: DumpSnapshot, what: str,
          order: np.ndarray) -> np.ndarray:
    try:
        return rows_of_ids(ids, atom_ids, order=order)
    except LammpsFrameError:
        known = np.isin(atom_ids, ids)
        row = int(np.flatnonzero(~known)[0])
        raise DumpError(f"{snap.path}: line {snap.extra.get('row_line', snap.line) + row}: the {what} names atom id "
                        f"{int(atom_ids[row])}, which is not in the particle dump at timestep {particles.timestep} "
                        f"({particles.path})" + (_ROUNDED_IDS if atom_ids[row] >= 1_000_000 else "")) from None


def _pair_contacts(ps: DumpSnapshot, cols: _LocalColumns, snap: DumpSnapshot, ids, x, radius, box, order):
    """(i, j, point, force) of the particle contacts of one pair/gran/local snapshot."""
    id_block = cols.need(ps, "id", "contact")
    force = cols.force(ps, "contact")
    atoms = _atom_ids(id_block[:, :2], ps, "contact")
    ii = _rows(ids, atoms[:, 0], ps, snap, "contact", order)
    jj = _rows(ids, atoms[:, 1], ps, snap, "contact", order)
    d = box.minimum_image(x[ii] - x[jj])
    r = np.linalg.norm(d, axis=1)
    if np.any(r == 0):
        k = int(np.argmax(r == 0))
        raise DumpError(f"{ps.path}: line {ps.extra.get('row_line', ps.line) + k}: atoms {atoms[k, 0]} and "
                        f"{atoms[k, 1]} sit at the same position")
    line0 = ps.extra.get("row_line", ps.line)
    # a contact is a touching pair (a cohesion model may list pairs a little apart): a row 1.5 times
    # the sum of the radii apart names the wrong atoms (rounded ids) or belongs to other files
    apart = r > 1.5 * (radius[ii] + radius[jj])
    if np.any(apart):
        k = int(np.argmax(apart))
        raise DumpError(
            f"{ps.path}: line {line0 + k}: the contact's atoms {atoms[k, 0]} and {atoms[k, 1]} are {r[k]:.6g} apart in "
            f"the particle dump, {r[k] / (radius[ii[k]] + radius[jj[k]]):.3g} times the sum of their radii: the "
            "contact and particle files do not belong together"
            + (_ROUNDED_IDS if atoms[k].max() >= 1_000_000 else ""))
    delta = cols.block(ps, "delta")
    if delta is not None:
        # six digits (%g) of the positions, the box and delta: each coordinate is off by up to 5e-6 of
        # its size; a row that is not this pair misses by far more
        size = float(max(np.abs(box.lo).max(), np.abs(box.hi).max(), box.lengths.max()))
        tolerance = 3e-5 * size + 1e-5 * (radius[ii] + radius[jj])
        off = np.abs(radius[ii] + radius[jj] - delta[:, 0] - r) > tolerance
        if np.any(off):
            k = int(np.argmax(off))
            raise DumpError(
                f"{ps.path}: line {line0 + k}: atoms {atoms[k, 0]} and {atoms[k, 1]} are "
                f"{r[k]:.6g} apart in the particle dump, but the contact's delta {delta[k, 0]:.6g} says "
                f"{radius[ii[k]] + radius[jj[k]] - delta[k, 0]:.6g}: the contact and particle files do not belong "
                "together (or --pair-keywords does not match the compute)")
    if has_repeated_pair(ii, jj, len(ids)):
        raise DumpError(f"{location(ps)}: a particle pair appears twice in the contact dump")
    return ii, jj, overlap_midpoints(x, radius, ii, jj, d / r[:, None], r), force


def _wall_contacts(ws: DumpSnapshot, cols: _LocalColumns, snap: DumpSnapshot, ids, order):
    """(i, point, force) of the wall contacts of one wall/gran/local snapshot."""
    id_block = cols.need(ws, "id", "wall")
    point = cols.need(ws, "pos", "wall", width=3)
    force = cols.force(ws, "wall")
    keep = np.any(force != 0.0, axis=1)
    delta = cols.block(ws, "delta")
    if delta is not None:
        keep &= delta[:, 0] > 0.0
    atoms = _atom_ids(id_block[:, 2], ws, "wall")
    every = _rows(ids, atoms, ws, snap, "wall contact", order)  # every row's atom must exist (line numbers)
    rows = np.flatnonzero(keep)
    return every[rows], point[rows], force[rows]


def read_liggghts(particles, pairs=None, walls=None, *, columns: dict | None = None, dt: float | None = None,
                  pair_keywords=None, wall_keywords=None, history_width: int | None = None,
                  wall_history_width: int | None = None, compute: str | None = None,
                  skipped: list | None = None) -> Iterator[Frame]:
    """Frames of a LIGGGHTS run from its dumps, one per particle snapshot, lazily.

    ``particles``: dump custom files (a path, glob, or list). ``pairs``: dump local files of one
    ``compute pair/gran/local``. ``walls``: dump local files of one ``compute wall/gran/local``, or a
    list of such file groups (one per wall compute). ``pair_keywords``/``wall_keywords``: the
    keywords each compute was defined with (a string or a list; default: LIGGGHTS's defaults).
    ``history_width``: the number of history columns, when the dump does not hold the compute's last
    column. ``compute``: the pair compute's ID, if the contact dump holds several. ``columns``,
    ``dt``, ``skipped``: as for :func:`granel.files.importers.read_lammps`.
    """
    wall_groups = wall_groups_of(walls)
    return liggghts_frames_of(
        dump_files(particles), None if pairs is None else dump_files(pairs), [dump_files(g) for g in wall_groups],
        columns=columns, dt=dt, pair_keywords=pair_keywords, wall_keywords=wall_keywords,
        history_width=history_width, wall_history_width=wall_history_width, compute=compute, skipped=skipped)


def wall_groups_of(walls) -> list:
    """``walls`` as a list of file groups (one per wall compute): a path or a flat list of paths is one
    group."""
    if walls is None:
        return []
    if isinstance(walls, (str, Path)):
        return [walls]
    walls = list(walls)
    if walls and all(isinstance(w, (str, Path)) for w in walls):
        return [walls]
    return walls


def liggghts_frames_of(files: list[Path], pair_files: list[Path] | None, wall_groups: list[list[Path]], *,
                       columns: dict | None = None, dt: float | None = None, pair_keywords=None, wall_keywords=None,
                       history_width: int | None = None, wall_history_width: int | None = None,
                       compute: str | None = None, skipped: list | None = None) -> Iterator[Frame]:
    """:func:`read_liggghts` on files already ordered by :func:`granel.files.importers.lammps.dump_files`."""
    _keywords(pair_keywords, "--pair-keywords")
    _keywords(wall_keywords, "--wall-keywords")
    overrides = dict(columns or {})
    unknown = set(overrides) - set(PARTICLE_NAMES)
    if unknown:
        raise InputError(f"--columns: unknown names {', '.join(sorted(unknown))}; for LIGGGHTS granel maps the particle "
                         f"columns {', '.join(PARTICLE_NAMES)} (contact columns follow from --pair-keywords)")
    pair_stream = Follower(pair_files, "contact") if pair_files is not None else None
    wall_streams = [Follower(group, "wall") for group in wall_groups]

    def make_frame(snap: DumpSnapshot) -> Frame:
        if snap.kind != "atoms":
            raise DumpError(f"{location(snap)}: a dump local file given as particles (ITEM: ENTRIES); particles come "
                            "from dump custom")
        pc = particle_columns(snap, overrides)
        ids, x, v, omega, radius, mass, box = particle_arrays(snap, pc)
        x = box.wrap(x)
        order = np.argsort(ids, kind="stable")
        where = location(snap)
        ci, cj, cpoint, cforce = [], [], [], []
        if pair_stream is not None:
            ps = pair_stream.at(snap.timestep, where)
            cols = _LocalColumns(ps, "contact", pair_keywords, history_width, compute)
            ii, jj, point, force = _pair_contacts(ps, cols, snap, ids, x, radius, box, order)
            ci, cj, cpoint, cforce = [ii], [jj], [point], [force]
        for stream in wall_streams:
            ws = stream.at(snap.timestep, where)
            cols = _LocalColumns(ws, "wall", wall_keywords, wall_history_width, None)
            ii, point, force = _wall_contacts(ws, cols, snap, ids, order)
            ci.append(ii)
            cj.append(np.full(ii.size, -1, np.int64))
            cpoint.append(point)
            cforce.append(force)
        contacts = (Contacts(np.concatenate(ci), np.concatenate(cj), np.concatenate(cpoint), np.concatenate(cforce))
                    if ci else None)
        return Frame(snapshot_time(snap, dt), ids, x, v, omega, radius, mass, box, contacts)

    yield from frame_stream(files, make_frame, skipped)
