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

The data are checked against physics (:class:`DataChecks`, docs/import.md "What granel checks in the
data"): the normal forces push the pairs apart (swapped atom columns), every wall contact point lies on
its sphere's surface, and each particle's displacement between snapshots fits its velocities
(renumbered ids).
"""

from __future__ import annotations

import glob as globbing
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ...simulation.engines.lammps_convert import CONTACT_COLUMNS, SAFETY, LammpsFrameError, build_frame, rows_of_ids
from ...errors import InputError
from ...model.frame import Box, Frame
from .lammps_text import DumpError, DumpSnapshot, first_timestep, iter_dump, location
from .printed import Printed, relative_rounding

__all__ = ["read_lammps", "frames_of", "frame_stream", "dump_files", "expand", "Follower", "particle_columns",
           "particle_arrays", "snapshot_time", "PARTICLE_NAMES", "PAIR_NAMES", "DataChecks", "ATTRACTIVE_SHARE",
           "ATTRACTIVE_ROWS", "WALL_OVERLAP", "JUMP_SHARE", "JUMP_COUNT", "JUMP_FLOOR", "GRAVITY", "check_wall_points"]

#: what granel reads from a particle dump, and the header names it looks for
PARTICLE_NAMES = ("id", "x", "y", "z", "radius", "diameter", "mass", "density", "vx", "vy", "vz",
                  "omegax", "omegay", "omegaz")
#: what granel reads from a contact dump
PAIR_NAMES = ("patom1", "patom2", "p1", "p2", "p3", "fx", "fy", "fz")
#: a contact snapshot (counted over the snapshots so far) with more than this share of its normal forces
#: pulling the pairs together is refused as swapped atom columns (real dumps: at most 3.6 %)
ATTRACTIVE_SHARE = 0.5
#: ... once that many attractive rows are in (a pour's first snapshots hold one or two contacts)
ATTRACTIVE_ROWS = 10
#: a wall contact point deeper inside its sphere than this fraction of the radius is not a contact
#: (real dumps: 1.4 % at most, in a pour's impacts)
WALL_OVERLAP = 0.5
#: a snapshot in which more than this share of the particles moved further than their velocities
#: allow since the snapshot before is refused as renumbered ids (and at least :data:`JUMP_COUNT`)
JUMP_SHARE = 0.05
JUMP_COUNT = 3
#: radii: what any particle may move between two snapshots, whatever its velocities
JUMP_FLOOR = 0.2
#: gravity in the dump's units (d/tau^2 for granel's runs and LAMMPS's lj units)
GRAVITY = 1.0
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


def check_wall_points(walls: dict, ids, x, radius, box: Box, where: str, rounding: dict,
                      position_error: float) -> None:
    """Refuse wall contacts whose points do not lie on their sphere's surface.

    A wall fix's contact point (``f_ID[5..7]``) is the point of the wall the sphere touches: at R - delta
    from its centre, delta its overlap with the wall. Allowed: from (1 - :data:`WALL_OVERLAP`) R to R,
    widened by the rounding of the printed point, centre and radius (times the checks' safety factor).
    A point outside is another atom's or another snapshot's (a ``--walls`` dump of another run, columns
    of another fix).

    Parameters
    ----------
    walls : dict
        Fix id -> (N, 8) ``contacts`` array in the rows of ``ids``.
    ids, x, radius : ndarray
        The particles: ids, positions wrapped into ``box``, radii.
    box : Box
        The box; contact points are compared with the centres through the nearest periodic image.
    where : str
        The snapshot, for the message.
    rounding : dict
        Fix id -> (the rounding of its printed points in d, the relative rounding of its numbers).
    position_error : float
        The rounding of the printed centres (d).
    """
    for fix, arr in walls.items():
        rows = np.flatnonzero(arr[:, 0] > 0.5)
        if rows.size == 0:
            continue
        R = radius[rows]
        dist = np.linalg.norm(box.minimum_image(arr[rows, 4:7] - x[rows]), axis=1)
        point_error, rel = rounding.get(fix, (0.0, 0.0))
        slack = SAFETY * (point_error + position_error + rel * R) + 1e-9 * R
        high = R + slack
        low = R * (1.0 - WALL_OVERLAP) - slack
        bad = np.flatnonzero((dist > high) | (dist < low))
        if bad.size:
            k = int(bad[np.argmax(np.abs(dist[bad] - R[bad]))])
            row = int(rows[k])
            raise DumpError(
                f"{where}: {bad.size} of the {rows.size} wall contacts of fix {fix} do not lie on their sphere's "
                f"surface: atom {int(ids[row])}'s contact point ({', '.join(f'{v:g}' for v in arr[row, 4:7])}) "
                f"is {dist[k]:.4g} d from its centre, radius {R[k]:g} (allowed {low[k]:.4g} to {high[k]:.6g} d "
                f"at the printed precision); columns f_{fix}[5..7] are not this fix's contact points of these "
                "atoms: a --walls dump of another snapshot or run, or another fix's columns")


class DataChecks:
    """What a stream of frames must satisfy across snapshots, and the state it needs from those before.

    * **Normal forces push pairs apart** (:meth:`contact_signs`): a granular pair style's normal force on
      atom 1 points along x_1 - x_2, but for damping, which pulls a separating pair slightly together
      (PHYSICS.md). Counted over the snapshots so far, more than :data:`ATTRACTIVE_SHARE` of the normal
      forces pulling (once :data:`ATTRACTIVE_ROWS` do) is refused: the atom columns are swapped.
    * **Displacements fit the velocities** (:meth:`displacements`): a particle found in two snapshots
      T apart moved at most 2 T (max(|v0|, |v1|) + g T) (twice what the faster of its velocities at the
      two ends and gravity over T carry it) plus :data:`JUMP_FLOOR` radii plus twice the positions'
      rounding; along a periodic axis through the nearest image (not checked where the bound reaches
      half the period). More than :data:`JUMP_SHARE` of the particles beyond (and
      :data:`JUMP_COUNT`) is refused: the ids were renumbered.

    ``position_error`` (d) is the rounding of the positions as printed (the reader sets it per snapshot;
    None: six digits of the box's largest coordinate, LAMMPS's and LIGGGHTS's ``%g``). ``pair_columns``:
    the columns patom1 and patom2 were read from, named in the message.
    """

    def __init__(self):
        self.rows = 0
        self.attractive = 0
        self.previous: tuple[Frame, str] | None = None
        self.position_error: float | None = None
        self.pair_columns: tuple[str, str] | None = None

    def after(self, frame: Frame, where: str) -> None:
        """Check ``frame`` (at ``where``) against the frames before; keep it for the next only if it passes."""
        self.displacements(frame, where)
        counts = self.contact_signs(frame, where)
        self.rows, self.attractive = counts
        self.previous = (frame, where)

    def contact_signs(self, frame: Frame, where: str) -> tuple[int, int]:
        """The normal forces' count so far (rows with a normal force, of them attractive), with those of
        ``frame``; refuse (:class:`DumpError`) when most pull the pairs together."""
        c = frame.contacts
        pair = np.flatnonzero(c.j >= 0)
        if pair.size == 0:
            return self.rows, self.attractive
        d = frame.box.minimum_image(frame.x[c.i[pair]] - frame.x[c.j[pair]])
        along = np.einsum("ij,ij->i", c.force[pair], d)
        pulling = np.flatnonzero(along < 0)
        rows = self.rows + int(np.count_nonzero(along))
        attractive = self.attractive + pulling.size
        if attractive >= ATTRACTIVE_ROWS and attractive > ATTRACTIVE_SHARE * rows:
            examples = ", ".join(f"{int(k)} (atoms {int(frame.ids[c.i[pair[k]]])}, {int(frame.ids[c.j[pair[k]]])})"
                                 for k in pulling[:3])
            if self.pair_columns is not None:
                one, two = self.pair_columns
                fix = (f"patom1 is read from {one} and patom2 from {two}: swap them (--columns patom1={two} "
                       f"patom2={one}, or compute property/local patom1 patom2 in that order)")
            else:
                fix = "swap the two atom columns of the contact dump"
            raise DumpError(
                f"{where}: {attractive} of {rows} contact normal forces are attractive (they pull atom 1 towards "
                f"atom 2, against x_1 - x_2; this snapshot's rows {examples}, ...): a granular pair style pushes "
                f"touching spheres apart, and its damping pulls only a few separating pairs (at most "
                f"{ATTRACTIVE_SHARE:.0%} allowed), so the atom columns are likely swapped: {fix}")
        return rows, attractive

    def displacements(self, frame: Frame, where: str) -> None:
        """Refuse (:class:`DumpError`) ``frame`` when many particles moved further since the snapshot
        before than their velocities allow (ids renumbered between them)."""
        if self.previous is None:
            return
        before, before_where = self.previous
        common, a, b = np.intersect1d(before.ids, frame.ids, return_indices=True)
        if common.size == 0:
            return
        T = abs(float(frame.time) - float(before.time))
        box = frame.box
        error = self.position_error
        if error is None:
            error = 5e-6 * float(np.linalg.norm(np.maximum(np.abs(box.lo), np.abs(box.hi))))
        speed = np.maximum(np.linalg.norm(before.v[a], axis=1), np.linalg.norm(frame.v[b], axis=1))
        bound = 2.0 * T * (speed + GRAVITY * T) + JUMP_FLOOR * frame.radius[b] + 2.0 * SAFETY * error
        dx = frame.x[b] - before.x[a]
        for axis in np.flatnonzero(box.periodic):
            L = float(box.hi[axis] - box.lo[axis])
            dx[:, axis] -= L * np.round(dx[:, axis] / L)
            dx[bound >= 0.5 * L, axis] = 0.0  # it may have gone round: this axis tells nothing
        moved = np.linalg.norm(dx, axis=1)
        jumped = np.flatnonzero(moved > bound)
        if jumped.size >= JUMP_COUNT and jumped.size > JUMP_SHARE * common.size:
            k = int(jumped[np.argmax(moved[jumped] / bound[jumped])])
            raise DumpError(
                f"{where}: {jumped.size} of {common.size} particles moved further since the snapshot before "
                f"({before_where}) than their velocities allow (id {int(common[k])}: {moved[k]:.3g} d in "
                f"{T:.3g} time units, its speed at most {speed[k]:.3g} at either end, so at most {bound[k]:.3g} d): "
                "the atom ids were renumbered between these snapshots (LAMMPS reset_atoms id, or the dumps of "
                "two runs), and granel follows particles by id; import the snapshots before and after the "
                "renumbering as two runs, or dump a run that keeps its ids")
