"""Frames from LAMMPS dumps: ``dump custom`` particles, ``dump local`` contacts, wall-contact columns.

What is read (docs/import.md):

* **Particles** (``dump custom``): columns found by their header names, in
  any order: ``id``; positions ``x y z``, unwrapped ``xu yu zu`` or scaled
  ``xs ys zs`` (``xsu ysu zsu``); ``radius`` or ``diameter``; ``mass`` or
  ``density`` (with the radius); ``vx vy vz``; ``omegax omegay omegaz``
  (zero when absent). The box and its periodic axes (``pp``) come from the
  header.
* **Wall contacts**: the per-atom ``contacts`` columns of ``fix wall/gran``
  and ``fix wall/gran/region`` (``f_ID[1]`` ... ``f_ID[8]``: flag, force on
  the particle, contact point, radius; the first 7 suffice), for any number
  of wall fixes, in the particle dump or in per-atom dumps of their own.
* **Particle contacts** (``dump local``): ``compute pair/local`` with
  ``compute property/local patom1 patom2``, joined row by row within a
  timestep. For the granular pair styles ``fx fy fz`` is the normal force
  and ``p1 p2 p3`` the tangential force on atom 1 (docs/lammps.md); the
  contact point is the middle of the overlap, from the radii. LAMMPS names
  local columns after the computes (``c_ID[k]``): give granel their
  meanings with ``columns`` (``patom1=c_ids[1]`` ...) or name them in the
  dump with ``dump_modify colname``.

Snapshots are matched by timestep; times are ``ITEM: TIME`` or ``timestep x
dt``. Every frame may have its own particle count.

The data are checked against physics (:class:`~granel.files.importers.data_checks.DataChecks`,
docs/import.md "What granel checks in the data"): the normal forces push the pairs apart (swapped atom
columns), every wall contact point lies on its sphere's surface, and each particle's displacement between
snapshots fits its velocities (renumbered ids).
"""

from __future__ import annotations

import glob as globbing
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ...errors import InputError
from ...model.frame import Box, Frame
from ..lammps_convert import CONTACT_COLUMNS, LammpsFrameError, build_frame, rows_of_ids
from .data_checks import DataChecks, check_wall_points
from .lammps_text import first_timestep, iter_dump
from .snapshot import DumpError, DumpSnapshot, location
from .printed import Printed, relative_rounding

__all__ = ["read_lammps", "frames_of", "frame_stream", "dump_files", "expand", "Follower", "particle_columns",
           "particle_arrays", "snapshot_time", "PARTICLE_NAMES", "PAIR_NAMES"]

#: what granel reads from a particle dump, and the header names it looks for
PARTICLE_NAMES = ("id", "x", "y", "z", "radius", "diameter", "mass", "density", "vx", "vy", "vz",
                  "omegax", "omegay", "omegaz")
#: what granel reads from a contact dump
PAIR_NAMES = ("patom1", "patom2", "p1", "p2", "p3", "fx", "fy", "fz")
_POSITIONS = (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs"), ("xsu", "ysu", "zsu"))
_WALL_COLUMN = re.compile(r"^f_(.+)\[([1-8])\]$")


def expand(spec) -> list[Path]:
    """Files named by ``spec`` (a path, a glob pattern, or a list of them), each checked to exist."""
    specs = [spec] if isinstance(spec, (str, Path)) else list(spec)
    paths: list[Path] = []
    for item in specs:
        text = str(item)
        found = sorted(globbing.glob(text)) if any(c in text for c in "*?[") else [text]
        if not found:
            raise InputError(f"{text}: no file matches")
        paths += [Path(p) for p in found]
    for p in paths:
        if not p.is_file():
            raise InputError(f"{p}: no such file")
    return paths


def dump_files(spec) -> list[Path]:
    """The files of :func:`expand`, ordered by their first timestep (each file's head is read)."""
    return sorted(expand(spec), key=first_timestep)


def _snapshots(files: list[Path]) -> Iterator[DumpSnapshot]:
    for path in files:
        yield from iter_dump(path)


@dataclass
class _ParticleColumns:
    index: dict  # granel name -> column index
    positions: str  # "x", "xu", "xs" or "xsu"
    walls: dict  # fix id -> list of 7 or 8 column indices


def _where(snap: DumpSnapshot) -> str:
    return location(snap)


def particle_columns(snap: DumpSnapshot, overrides: dict) -> _ParticleColumns:
    cols = snap.columns
    index = {}

    def find(name, candidates=None):
        if name in overrides:
            if overrides[name] not in cols:
                raise DumpError(f"{_where(snap)}: --columns {name}={overrides[name]}: no such column; the file has "
                                f"{' '.join(cols)}")
            return cols.index(overrides[name])
        for c in candidates or (name,):
            if c in cols:
                return cols.index(c)
        return None

    index["id"] = find("id")
    present = [p for p in _POSITIONS if all(c in cols for c in p)]
    if any(a in overrides for a in "xyz"):
        positions = "x"
        for a in "xyz":
            index[a] = find(a)
    elif len(present) > 1:
        raise DumpError(f"{_where(snap)}: ambiguous positions: the file has {', '.join(' '.join(p) for p in present)}; "
                        "choose with --columns x=... y=... z=...")
    elif present:
        positions = present[0][0]
        for a, c in zip("xyz", present[0]):
            index[a] = cols.index(c)
    else:
        positions = None
    index["radius"] = find("radius")
    index["diameter"] = find("diameter") if index["radius"] is None else None
    index["mass"] = find("mass")
    index["density"] = find("density") if index["mass"] is None else None
    for a in ("vx", "vy", "vz", "omegax", "omegay", "omegaz"):
        index[a] = find(a)
    missing = []
    if index["id"] is None:
        missing.append("id")
    if positions is None or any(index.get(a) is None for a in "xyz"):
        missing.append("x y z (or xu yu zu, xs ys zs)")
    if index["radius"] is None and index["diameter"] is None:
        missing.append("radius (or diameter)")
    if index["mass"] is None and index["density"] is None:
        missing.append("mass (or density)")
    if any(index[a] is None for a in ("vx", "vy", "vz")):
        missing.append("vx vy vz")
    if missing:
        raise DumpError(f"{_where(snap)}: the particle dump lacks {'; '.join(missing)}. Needed: id, positions, radius "
                        f"or diameter, mass or density, vx vy vz (omegax omegay omegaz optional). Found: "
                        f"{' '.join(cols)}. Name other columns with --columns NAME=COLUMN")
    return _ParticleColumns(index, positions, _wall_columns(snap))


def _wall_columns(snap: DumpSnapshot) -> dict:
    """Wall fixes' ``contacts`` columns by fix id (those with indices 1 to 7 at least)."""
    groups: dict[str, dict[int, int]] = {}
    for k, c in enumerate(snap.columns):
        m = _WALL_COLUMN.match(c)
        if m:
            groups.setdefault(m.group(1), {})[int(m.group(2))] = k
    walls = {}
    for fix, found in groups.items():
        if all(i in found for i in range(1, 8)):
            walls[fix] = [found[i] for i in range(1, 8)] + ([found[8]] if 8 in found else [])
    return walls


def _pair_columns(snap: DumpSnapshot, overrides: dict) -> list[int]:
    cols = snap.columns
    out, missing = [], []
    for name in PAIR_NAMES + ("dist",):
        column = overrides.get(name, name)
        if column in cols:
            out.append(cols.index(column))
        elif name == "dist":
            out.append(None)
        else:
            missing.append(name)
    if missing:
        raise DumpError(
            f"{_where(snap)}: the contact dump lacks {' '.join(missing)}. Needed: patom1 patom2 (compute property/local) "
            f"and p1 p2 p3 fx fy fz (compute pair/local of a granular pair style). Found: {' '.join(cols)}. LAMMPS names "
            "local columns after their computes: give the input script that wrote the dump (--input SCRIPT), "
            "which defines them, or map them with --columns patom1=c_ids[1] patom2=c_ids[2] p1=c_pair[1] ... (or "
            "dump_modify colname)")
    return out


def _box(snap: DumpSnapshot) -> Box:
    if snap.box_lo is None:
        raise DumpError(f"{_where(snap)}: no BOX BOUNDS in the particle dump")
    periodic = tuple(flag == "pp" for flag in snap.boundary)
    return Box(snap.box_lo, snap.box_hi, periodic)


def particle_arrays(snap: DumpSnapshot, pc: _ParticleColumns):
    d, ix = snap.data, pc.index
    box = _box(snap)
    ids = np.rint(d[:, ix["id"]]).astype(np.int64)
    if not np.array_equal(ids, d[:, ix["id"]]):
        raise DumpError(f"{_where(snap)}: column id holds non-integers")
    x = np.stack([d[:, ix[a]] for a in "xyz"], axis=1)
    if pc.positions in ("xs", "xsu"):
        x = box.lo + x * (box.hi - box.lo)
    radius = d[:, ix["radius"]] if ix["radius"] is not None else 0.5 * d[:, ix["diameter"]]
    if ix["mass"] is not None:
        mass = d[:, ix["mass"]]
    else:
        mass = d[:, ix["density"]] * 4.0 / 3.0 * np.pi * radius**3
    v = np.stack([d[:, ix[a]] for a in ("vx", "vy", "vz")], axis=1)
    if all(ix[a] is not None for a in ("omegax", "omegay", "omegaz")):
        omega = np.stack([d[:, ix[a]] for a in ("omegax", "omegay", "omegaz")], axis=1)
    else:
        omega = np.zeros_like(v)
    return ids, x, v, omega, radius, mass, box


def _walls_of(snap: DumpSnapshot, walls: dict, radius: np.ndarray) -> dict:
    out = {}
    for fix, cols in walls.items():
        arr = snap.data[:, cols]
        if arr.shape[1] == 7:  # the radius column was not dumped
            arr = np.concatenate([arr, radius[:, None]], axis=1)
        flags = arr[:, 0]
        if not np.all((flags == 0) | (flags == 1)):
            raise DumpError(f"{_where(snap)}: columns f_{fix}[1..8] are not a wall fix's contacts (column 1 must be "
                            "the 0/1 contact flag)")
        out[fix] = arr
    return out


class Follower:
    """A second stream of snapshots (contacts, walls) taken in step with the particles' timesteps."""

    def __init__(self, files, what: str):
        self.what, self.files = what, files
        self.it = _snapshots(files)
        self.ahead: DumpSnapshot | None = None

    def at(self, timestep: int, where: str) -> DumpSnapshot:
        while True:
            if self.ahead is None:
                self.ahead = next(self.it, None)
                if self.ahead is None:
                    raise DumpError(f"{where}: the {self.what} files ({', '.join(map(str, self.files))}) have no "
                                    f"snapshot at timestep {timestep}: particle and {self.what} timesteps do not match")
            if self.ahead.timestep == timestep:
                snap, self.ahead = self.ahead, None
                return snap
            if self.ahead.timestep > timestep:
                raise DumpError(f"{where}: the {self.what} dump has no snapshot at timestep {timestep} (its next is "
                                f"{self.ahead.timestep} at {location(self.ahead)}): particle and "
                                f"{self.what} timesteps do not match")
            self.ahead = None  # an earlier timestep than any particle snapshot: not ours


def snapshot_time(snap: DumpSnapshot, dt: float | None) -> float:
    if snap.time is not None:
        return float(snap.time)
    if dt is None:
        raise DumpError(f"{_where(snap)}: the dump has no ITEM: TIME; give the time step (--dt, in the dump's time "
                        "units) so that timesteps become times")
    return snap.timestep * float(dt)


def read_lammps(particles, pairs=None, walls=None, *, columns: dict | None = None, dt: float | None = None,
                skipped: list | None = None) -> Iterator[Frame]:
    """Frames of a LAMMPS run from its dumps, one per particle snapshot, lazily.

    ``particles``, ``pairs``, ``walls``: a file, a glob pattern or a list of them (``pairs``: ``dump
    local`` of the contacts; ``walls``: per-atom dumps with ``id`` and wall fixes' ``f_ID[k]`` columns).
    ``columns``: granel name -> column name, for columns not named as granel expects. ``dt``: the time
    step, when the dumps carry no ``ITEM: TIME``. ``skipped``: a list; when given, a bad snapshot is
    skipped and its error appended to it, instead of raised.
    """
    return frames_of(dump_files(particles), None if pairs is None else dump_files(pairs),
                     None if walls is None else dump_files(walls), columns=columns, dt=dt, skipped=skipped)


def frames_of(files: list[Path], pair_files: list[Path] | None, wall_files: list[Path] | None, *,
              columns: dict | None = None, dt: float | None = None, skipped: list | None = None) -> Iterator[Frame]:
    """:func:`read_lammps` on files already ordered by :func:`dump_files`."""
    overrides = dict(columns or {})
    unknown = set(overrides) - set(PARTICLE_NAMES) - set(PAIR_NAMES) - {"dist"}
    if unknown:
        raise InputError(f"--columns: unknown names {', '.join(sorted(unknown))}; granel reads "
                         f"{', '.join(PARTICLE_NAMES + PAIR_NAMES)}")
    pair_stream = Follower(pair_files, "contact") if pair_files is not None else None
    wall_stream = Follower(wall_files, "wall") if wall_files is not None else None
    checks = DataChecks()
    yield from frame_stream(files, lambda snap: _frame(snap, overrides, dt, pair_stream, wall_stream, checks),
                            skipped, checks)


def frame_stream(files: list[Path], make_frame, skipped: list | None, checks: DataChecks | None = None
                 ) -> Iterator[Frame]:
    """``make_frame(snapshot)`` for every snapshot of the particle ``files``, in order, each checked
    against the ones before (:meth:`DataChecks.after`; ``checks``: a fresh :class:`DataChecks` if None).
    With ``skipped`` (a list), a bad snapshot, or the rest of a damaged file, is skipped and its error
    appended."""
    checks = DataChecks() if checks is None else checks
    for path in files:
        try:
            for snap in iter_dump(path):
                try:
                    frame = make_frame(snap)
                    checks.after(frame, location(snap))
                    yield frame
                except (DumpError, LammpsFrameError) as exc:
                    if skipped is None:
                        raise
                    skipped.append(str(exc))
        except DumpError as exc:  # the file itself is damaged: the rest of it cannot be read
            if skipped is None:
                raise
            skipped.append(str(exc))


def printed_precision(snap: DumpSnapshot, pc: _ParticleColumns, box: Box, pairs: DumpSnapshot | None,
                      pair_columns: list | None) -> Printed | None:
    """The rounding of the numbers the frame is built from, as the dumps printed them (None: all at full
    precision, as binary dumps and ``format float %.17g`` are): the positions' columns, the radius, and
    the contact dump's force and ``dist`` columns."""
    def rel(s, columns):
        if s is None or s.digits is None or not columns:
            return np.zeros(len(columns or ()))
        return relative_rounding(s.digits[list(columns)])

    ix = pc.index
    xyz = rel(snap, [ix[a] for a in "xyz"])
    radius = rel(snap, [ix["radius"] if ix["radius"] is not None else ix["diameter"]])
    force = dist = np.zeros(1)
    if pairs is not None:
        force = rel(pairs, pair_columns[2:8])
        dist = rel(pairs, [pair_columns[8]] if pair_columns[8] is not None else [])
    printed = Printed.of_positions(xyz, box.lo, box.hi, pc.positions in ("xs", "xsu"), float(np.max(force, initial=0)),
                                   float(np.max(dist, initial=0)), float(np.max(radius, initial=0)))
    return None if printed.exact else printed


def _rounding(snap: DumpSnapshot, box: Box) -> tuple[float, float]:
    """The rounding of a point printed in ``snap`` within ``box`` (d) and the relative rounding of its
    numbers, at the precision of the snapshot's most precise column (its float format: a wall fix's
    columns hold mostly zeros, whose digits tell nothing)."""
    if snap.digits is None or not len(snap.digits):
        return 0.0, 0.0
    rel = float(relative_rounding(np.max(snap.digits)))
    return rel * float(np.linalg.norm(np.maximum(np.abs(box.lo), np.abs(box.hi)))), rel


def _frame(snap, overrides, dt, pair_stream, wall_stream, checks: DataChecks | None = None) -> Frame:
    if snap.kind != "atoms":
        raise DumpError(f"{_where(snap)}: a dump local file given as particles (ITEM: ENTRIES); particles come from "
                        "dump custom")
    pc = particle_columns(snap, overrides)
    ids, x, v, omega, radius, mass, box = particle_arrays(snap, pc)
    where = _where(snap)
    wall_arrays = _walls_of(snap, pc.walls, radius)
    wall_rounding = {fix: _rounding(snap, box) for fix in pc.walls}
    if wall_stream is not None:
        ws = wall_stream.at(snap.timestep, where)
        extra = _wall_columns(ws)
        if "id" not in ws.columns or not extra:
            raise DumpError(f"{_where(ws)}: a wall dump needs id and f_ID[1..7] columns; found {' '.join(ws.columns)}")
        try:
            rows = rows_of_ids(ids, np.rint(ws.column("id")).astype(np.int64), who=_where(ws))
        except LammpsFrameError as exc:
            raise DumpError(f"{exc} in the particle dump ({where})") from None
        for fix, arr in _walls_of(ws, extra, radius[rows]).items():
            full = np.zeros((len(ids), 8))
            full[:, 7] = radius
            full[rows] = arr
            wall_arrays[fix] = full
            wall_rounding[fix] = _rounding(ws, box)
    pair_ids = pair_values = None
    ps = None
    if pair_stream is not None:
        ps = pair_stream.at(snap.timestep, where)
        pcols = _pair_columns(ps, overrides)
        data = ps.data
        pair_ids = data[:, pcols[:2]]
        known = np.isin(np.rint(pair_ids).astype(np.int64), ids)
        if not known.all():
            row = int(np.flatnonzero(~known.all(axis=1))[0])
            bad = int(np.rint(pair_ids[row][~known[row]][0]))
            raise DumpError(f"{ps.path}: line {ps.extra['row_line'] + row}: the contact names atom id {bad}, which is not in the "
                            f"particle dump at timestep {snap.timestep} ({snap.path})")
        ft, fn = data[:, pcols[2:5]], data[:, pcols[5:8]]
        # without a dist column the distance is not known, and build_frame does not check it
        dist = data[:, pcols[8]] if pcols[8] is not None else np.full(len(data), np.nan)
        pair_values = np.concatenate([ft, fn, dist[:, None]], axis=1)
        assert pair_values.shape[1] == len(CONTACT_COLUMNS)
    printed = printed_precision(snap, pc, box, ps, pcols if ps is not None else None)
    position_error = 0.0 if printed is None else float(np.linalg.norm(printed.position))
    check_wall_points(wall_arrays, ids, box.wrap(x), radius, box, where, wall_rounding, position_error)
    if checks is not None:
        checks.position_error = position_error
        checks.pair_columns = None if ps is None else (ps.columns[pcols[0]], ps.columns[pcols[1]])
    try:
        return build_frame(snapshot_time(snap, dt), ids, x, v, omega, radius, mass, box, pair_ids=pair_ids,
                           pair_values=pair_values, walls=wall_arrays, names=("pair dump", "pair dump ids"),
                           printed=printed)
    except LammpsFrameError as exc:
        raise DumpError(f"{where}: {exc}") from None
