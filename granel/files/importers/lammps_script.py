"""What a LAMMPS input script says about its dumps: the meaning of every column, the time step, the walls.

A dump names its columns after the computes and fixes that fill them (``c_cpl[5]``, ``f_sides[2]``);
what they hold is in the input script, in lines such as ``compute cpl all pair/local dist dx dy dz fx
fy fz p1 p2 p3``. :func:`read_script` gets the commands the script executes, preferably from LAMMPS
itself (:mod:`granel.files.importers.lammps_echo`: ``lmp -skiprun -echo screen``, which follows
``include``, ``if``, loops and every variable), else from granel's own reader
(:mod:`granel.files.importers.lammps_commands`, which says what it could not follow), and
:class:`Script` replays them in order with LAMMPS's rules: a later ``fix`` of the same ID replaces the
earlier one, ``unfix``, ``uncompute``, ``undump`` and ``region ID delete`` remove, ``clear`` starts
again. The facts are those in place while the dumps were written, at each ``run`` with a dump defined
(a "dumped run"):

* :meth:`Script.columns` maps the columns of a contact dump (``dump local``) to granel's names
  (``patom1 patom2 p1 p2 p3 fx fy fz dist``), saying which compute and line gave each;
* :meth:`Script.check_fix_columns` checks that the per-atom ``f_ID[k]`` columns of a particle dump
  belong to wall fixes (``wall/gran``, ``wall/gran/region``) with ``contacts``;
* :attr:`Script.dt` is the ``timestep`` of the dumped runs (LAMMPS's default for the ``units`` where
  the script sets none);
* :meth:`Script.container_planes` gives the planes the wall fixes and their regions put on each axis, in
  box units (``units lattice``, the default of ``region``, scaled by the lattice spacing LAMMPS printed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .lammps_commands import Command, ScriptError, commands_outside, read_commands
from .lammps_echo import run_through_lammps
from .lammps_expression import evaluate

__all__ = ["ScriptError", "Command", "Script", "read_script", "PAIR_LOCAL_OPTIONS", "Region", "RunState"]

#: keywords of compute pair/local and property/local that take a value and are not columns
PAIR_LOCAL_OPTIONS = {"cutoff": 1}
#: granel's names for compute pair/local and property/local keywords (others are read but not used)
_GRANEL_NAME = {"patom1": "patom1", "patom2": "patom2", "p1": "p1", "p2": "p2", "p3": "p3", "fx": "fx",
                "fy": "fy", "fz": "fz", "dist": "dist"}
WALL_STYLES = ("wall/gran", "wall/gran/region")
#: LAMMPS's default time step for each ``units`` style
DEFAULT_DT = {"lj": 0.005, "real": 1.0, "metal": 0.001, "si": 1e-8, "cgs": 1e-8, "electron": 0.001,
              "micro": 2.0, "nano": 0.00045}
#: number of values each region style takes before its keywords
_REGION_ARGS = {"block": 6, "plane": 6, "sphere": 4, "cylinder": 7, "cone": 8, "prism": 9, "ellipsoid": 6}
#: the region keywords and how many values each takes
_REGION_KEYWORDS = {"side": 1, "units": 1, "move": 3, "rotate": 7, "open": 1}
_LATTICE_BASIS = {"sc": 1, "bcc": 2, "fcc": 4, "diamond": 8}


def _column(name: str):
    """(kind "c" | "f", id, index or None) of a dump column ``c_ID[k]`` / ``f_ID[k]``, else None."""
    if len(name) < 3 or name[1] != "_" or name[0] not in "cf":
        return None
    body, index = name[2:], None
    if body.endswith("]") and "[" in body:
        body, _, k = body[:-1].partition("[")
        if not k.isdigit():
            return None
        index = int(k)
    if not body or not all(ch.isalnum() or ch == "_" for ch in body):
        return None
    return name[0], body, index


@dataclass(frozen=True)
class Region:
    """A region as defined: its command, the scale of its coordinates (the lattice spacing for ``units
    lattice``, 1 for ``units box``; None where granel could not tell the lattice) and its keywords."""

    command: Command
    scale: tuple[float, float, float] | None
    style: str
    args: tuple[str, ...]
    side_out: bool
    open_faces: tuple[int, ...]
    moving: bool


@dataclass
class RunState:
    """What is defined at one point of the script (at a ``run``, or at its end)."""

    command: Command | None
    dt: float | None
    dt_from: str
    computes: dict[str, Command]
    fixes: dict[str, Command]
    regions: dict[str, Region]
    dumps: dict[str, Command]
    pair_style: Command | None


class _Replay:
    """The script's commands executed in order with LAMMPS's rules of definition."""

    def __init__(self, path: Path, commands: list[Command]):
        self.path = path
        self.runs: list[RunState] = []
        self.notes: list[str] = []
        self._reset()
        for c in commands:
            self._one(c)
        self.end = self._state(None)

    def _reset(self):
        self.computes, self.fixes, self.regions, self.dumps = {}, {}, {}, {}
        self.units, self.dt, self.dt_from, self.pair_style = "lj", None, "", None
        self.lattice: tuple[float, float, float] | None = (1.0, 1.0, 1.0)  # LAMMPS's default: lattice none 1.0
        self.lattice_from: Command | None = None

    def _table(self, kind: str) -> dict[str, Command]:
        """The definitions of ``kind`` (compute, fix, dump) in place, by ID."""
        return {"compute": self.computes, "fix": self.fixes, "dump": self.dumps}[kind]

    def _state(self, command):
        dt, dt_from = self.dt, self.dt_from
        if dt is None and self.units in DEFAULT_DT:
            dt, dt_from = DEFAULT_DT[self.units], f"LAMMPS's default for units {self.units}; the script sets none"
        return RunState(command, dt, dt_from, dict(self.computes), dict(self.fixes), dict(self.regions),
                        dict(self.dumps), self.pair_style)

    def _one(self, c: Command):
        w, name = c.words, c.name
        if name == "clear":
            self._reset()
        elif name == "units" and len(w) > 1:
            self.units = w[1]
        elif name == "timestep":
            value = evaluate(w[1]) if len(w) > 1 else None
            if value is None:
                raise ScriptError(f"{c.where(self.path)}: timestep {' '.join(w[1:])!r} is not a number; give the "
                                  "time step with --dt")
            self.dt, self.dt_from = value, f"timestep, {c.at()}"
        elif name == "pair_style":
            self.pair_style = c
        elif name == "lattice":
            self.lattice, self.lattice_from = self._lattice(c), c
        elif name in ("compute", "fix", "dump") and len(w) > 1:
            self._table(name)[w[1]] = c
        elif name in ("uncompute", "unfix", "undump") and len(w) > 1:
            self._table(name[2:]).pop(w[1], None)  # uncompute, unfix, undump
        elif name == "region" and len(w) > 2:
            if w[2] == "delete":
                for rid in w[1:2] + w[3:]:
                    self.regions.pop(rid, None)
            else:
                self.regions[w[1]] = self._region(c)
        elif name in ("run", "rerun") and self.dumps:
            self.runs.append(self._state(c))

    def _lattice(self, c: Command):
        """The lattice spacing: printed by LAMMPS, else computed for the simple lattices."""
        for line in c.info:
            try:
                return tuple(float(v) for v in line.split("=", 1)[1].split()[:3])
            except (ValueError, IndexError):
                pass
        w = c.words
        scale = evaluate(w[2]) if len(w) == 3 else None  # custom basis, orient, spacing...: only LAMMPS knows
        if scale is None or scale <= 0:
            return None
        if w[1] == "none":
            return (scale,) * 3
        if w[1] not in _LATTICE_BASIS:
            return None
        a = (_LATTICE_BASIS[w[1]] / scale) ** (1 / 3) if self.units == "lj" else scale
        return (a, a, a)

    def _region(self, c: Command) -> Region:
        w = c.words
        style = w[2]
        if style in ("union", "intersect"):
            return Region(c, (1.0, 1.0, 1.0), style, tuple(w[3:]), False, (), False)
        n = _REGION_ARGS.get(style)
        if n is None:
            return Region(c, None, style, tuple(w[3:]), False, (), False)
        args = tuple(w[3:3 + n])
        if len(args) < n:
            raise ScriptError(f"{c.where(self.path)}: region {w[1]} {style} needs {n} values after its style, the "
                              f"script gives {len(args)}: correct the line (LAMMPS refuses it too)")
        side_out, units, faces, moving, k = False, "lattice", [], False, 3 + n
        while k < len(w):
            key = w[k]
            count = _REGION_KEYWORDS.get(key)
            if count is None or k + count >= len(w):
                raise ScriptError(f"{c.where(self.path)}: region {w[1]}: {'unknown keyword' if count is None else 'no value for'}"
                                  f" {key!r} (region keywords: side in|out, units box|lattice, move, rotate, open); "
                                  "correct the line (LAMMPS refuses it too)")
            values = w[k + 1:k + 1 + count]
            if key == "side":
                side_out = values[0] == "out"
            elif key == "units":
                units = values[0]
            elif key == "open":
                faces.append(int(values[0]) if values[0].isdigit() else -1)
            elif any(v != "NULL" for v in values):
                moving = True
            k += 1 + count
        scale = (1.0, 1.0, 1.0) if units == "box" else self.lattice
        if units != "box" and scale is None:
            self.notes.append(f"region {w[1]} ({c.at()}) is in lattice units and granel could not tell the lattice "
                              f"spacing{' of ' + self.lattice_from.at() if self.lattice_from else ''}: its planes are "
                              "left out (give the region `units box`, or install the lammps extra)")
        return Region(c, scale, style, args, side_out, tuple(faces), moving)


@dataclass
class Script:
    """The commands a LAMMPS input script executes, and the facts granel takes from them (module
    docstring). ``how``: ``"lammps"`` (read by LAMMPS, ``-skiprun -echo``) or ``"granel"`` (granel's
    own reader); ``notes``: how it was read and what could not be followed."""

    path: Path
    commands: list[Command]
    variables: dict[str, str] = field(default_factory=dict)
    unresolved: dict[str, int] = field(default_factory=dict)  #: variable -> first line that used it undefined
    how: str = "granel"
    notes: list[str] = field(default_factory=list)
    unfollowed: list[tuple[int, str]] = field(default_factory=list)

    def __post_init__(self):
        self._replay = _Replay(self.path, self.commands)
        self.notes = list(self.notes) + self._replay.notes

    # ------------------------------------------------------------------ the dumped runs
    def dumped_runs(self) -> list[RunState]:
        """The state at each run with a dump defined; the script's end where no run follows a dump."""
        return self._replay.runs or [self._replay.end]

    def _in_dumped_runs(self, kind: str, ident: str) -> list[Command]:
        """The distinct definitions of compute/fix ``ident`` in place at the dumped runs."""
        seen: list[Command] = []
        for state in self.dumped_runs():
            c = getattr(state, kind).get(ident)
            if c is not None and c not in seen:
                seen.append(c)
        return seen

    def _defined_anywhere(self, kind: str, ident: str) -> bool:
        return any(c.name == kind and len(c.words) > 1 and c.words[1] == ident for c in self.commands)

    @property
    def dt(self) -> float | None:
        """The ``timestep`` in place at the dumped runs; refused where they ran with different ones."""
        states = [s for s in self.dumped_runs() if s.dt is not None]
        if not self._followed_all():  # a timestep may be in what was not followed: no default
            states = [s for s in states if not s.dt_from.startswith("LAMMPS's default")]
        values = sorted({s.dt for s in states})
        if len(values) > 1:
            runs = "; ".join(f"{s.dt:g} at {s.command.at() if s.command else 'the end'}" for s in states)
            raise ScriptError(f"{self.path}: the dumps were written with different time steps ({runs}); say which "
                              "one the dumps you import were written with: --dt")
        return values[0] if values else None

    @property
    def dt_source(self) -> str:
        states = [s for s in self.dumped_runs() if s.dt is not None and s.dt == self.dt]
        return states[-1].dt_from if states else ""

    def pair_style(self) -> Command | None:
        styles = [s.pair_style for s in self.dumped_runs() if s.pair_style is not None]
        return styles[-1] if styles else None

    def _followed_all(self) -> bool:
        return self.how == "lammps" or not self.unfollowed

    # ------------------------------------------------------------------ the contact dump
    def local_columns(self, compute_id: str) -> tuple[Command, list[str]]:
        """The compute's style command and its column keywords, in order (options left out), as defined
        while the dumps were written."""
        found = self._in_dumped_runs("computes", compute_id)
        if not found:
            known = sorted({k for s in self.dumped_runs() for k in s.computes})
            before = " (it is defined, but not while the dumps are written)" if self._defined_anywhere(
                "compute", compute_id) else ""
            raise ScriptError(f"{self.path}: the dump names compute {compute_id!r}, which the script does not define"
                              f"{before} (it defines {', '.join(known) or 'no compute'} then)"
                              + self._not_followed_hint() + "; give the script that wrote the dump, or map the "
                              "columns with --columns")
        if len(found) > 1 and len({c.words[2:] for c in found}) > 1:
            raise ScriptError(f"{self.path}: compute {compute_id} is defined differently during the dumps ("
                              + "; ".join(f"{c.at()}: {' '.join(c.words[3:])}" for c in found)
                              + "): import the snapshots of each definition separately, naming the columns with "
                              "--columns")
        c = found[-1]
        style = c.words[3] if len(c.words) > 3 else ""
        if style not in ("pair/local", "property/local"):
            raise ScriptError(f"{c.where(self.path)}: compute {compute_id} is {style or 'of no style'}, not pair/local "
                              "or property/local: its columns are not contacts")
        keywords, words, k = [], list(c.words[4:]), 0
        while k < len(words):
            w = words[k]
            if w in PAIR_LOCAL_OPTIONS:
                k += 1 + PAIR_LOCAL_OPTIONS[w]
                continue
            keywords.append(w)
            k += 1
        return c, keywords

    def _not_followed_hint(self) -> str:
        if self._followed_all():
            return ""
        return (f"; granel's reader did not follow {len(self.unfollowed)} command(s) that may define it ("
                + ", ".join(f"line {n}: {what}" for n, what in self.unfollowed[:3]) + ")")

    def columns(self, header: list[str]) -> tuple[dict[str, str], list[str]]:
        """granel name -> column of a contact dump with the column names ``header``, and one line per
        mapped column saying where its meaning comes from. Columns already named as granel reads them
        (``patom1``..., ``dump_modify colname``) map to themselves."""
        mapping, said = {}, []
        for column in header:
            if column in _GRANEL_NAME:
                mapping.setdefault(_GRANEL_NAME[column], column)
                continue
            m = _column(column)
            if not m or m[0] != "c":
                continue
            _, cid, index = m
            c, keywords = self.local_columns(cid)
            k = index if index is not None else 1
            if not 1 <= k <= len(keywords):
                raise ScriptError(f"{c.where(self.path)}: the dump has column {column}, but compute {cid} has "
                                  f"{len(keywords)} column(s) ({' '.join(keywords)}): the script is not the one "
                                  "that wrote the dump")
            if index is None and len(keywords) > 1:
                raise ScriptError(f"{c.where(self.path)}: the dump has column {column} without an index, but compute "
                                  f"{cid} has {len(keywords)} columns")
            name = _GRANEL_NAME.get(keywords[k - 1])
            if name is None:
                continue
            if name in mapping and mapping[name] != column:
                raise ScriptError(f"{c.where(self.path)}: both {mapping[name]} and {column} hold {keywords[k - 1]}; "
                                  f"choose one with --columns {name}=COLUMN")
            mapping[name] = column
            said.append(f"{column} = {keywords[k - 1]} (compute {cid} {c.words[3]}, {c.at()})")
        if any(n in mapping for n in ("p1", "p2", "p3", "fx", "fy", "fz")):
            style = self.pair_style()
            if style is None or not any(w.startswith("gran") for w in style.words[1:2]):
                raise ScriptError(
                    f"{self.path}: compute pair/local's fx fy fz p1 p2 p3 are the normal and tangential contact "
                    "forces only for the granular pair styles (gran/hooke/history, granular, ...); the script's "
                    f"pair style is {style.words[1] if style else 'not set'}" + (f" ({style.at()})" if style else ""))
        return mapping, said

    # ------------------------------------------------------------------ walls
    def wall_fixes(self) -> dict[str, Command]:
        """The wall fixes (``wall/gran``, ``wall/gran/region``) in place at the last dumped run, by id (a
        plug removed before it is not a wall of the dumped flow; a fix redefined with its ID is its last
        definition)."""
        last = self.dumped_runs()[-1]
        return {fid: c for fid, c in last.fixes.items() if len(c.words) > 3 and c.words[3] in WALL_STYLES}

    def check_fix_columns(self, header: list[str]) -> list[str]:
        """Refuse per-atom ``f_ID[k]`` columns that the particle dump reads as a wall's contacts but
        whose fix is not a wall fix with ``contacts``, or no fix of the script; one line per wall fix."""
        last = self.dumped_runs()[-1]
        walls = self.wall_fixes()
        said = []
        for fid in sorted({m[1] for m in map(_column, header) if m and m[0] == "f"}):
            if fid in walls:
                c = walls[fid]
                said.append(f"f_{fid}[1..8] = the contacts of fix {fid} {c.words[3]} ({c.at()})")
                if "contacts" not in c.words[4:]:
                    raise ScriptError(f"{c.where(self.path)}: fix {fid} {c.words[3]} has no `contacts` keyword, so its "
                                      f"f_{fid}[k] columns are not its contacts")
            elif fid in last.fixes:
                c = last.fixes[fid]
                raise ScriptError(f"{c.where(self.path)}: the particle dump has f_{fid}[k] columns, but fix {fid} is "
                                  f"{c.words[3] if len(c.words) > 3 else '?'}, not a wall fix (wall/gran, "
                                  "wall/gran/region): drop those columns from the dump, or name them with dump_modify "
                                  "colname")
            elif self._followed_all():
                before = (" (it is defined, but removed before the dumps are written)"
                          if self._defined_anywhere("fix", fid) else "")
                raise ScriptError(f"{self.path}: the particle dump has f_{fid}[k] columns, but the script defines no "
                                  f"fix {fid}{before}: give the script that wrote the dumps, or give the wall "
                                  "columns' dumps without --input")
            else:
                said.append(f"f_{fid}[1..8]: no fix {fid} in what granel's reader followed; read as a wall's "
                            f"contacts{self._not_followed_hint()}")
        return said

    def container_planes(self) -> tuple[dict[tuple[int, str], list[tuple[float, str]]], list[str]]:
        """The planes the wall fixes put on each axis, in box units: (axis, "lo"/"hi"/"any") ->
        [(position, what put it there)], and the walls that are not fixed axis-aligned planes
        (cylinders, cones, moving or wiggling walls...), said in words.

        ``xplane lo hi`` gives a lower and an upper plane; a block region with ``side in`` (the default:
        the particles are inside it) bounds them from both sides; one with ``side out`` is a solid block,
        each of its faces a candidate on either side (which side holds the particles is told by where they
        are: :func:`granel.files.importers.container_of.container_from_planes`); an ``open`` face is no
        wall."""
        planes: dict[tuple[int, str], list[tuple[float, str]]] = {}
        other: list[str] = []
        regions = self.dumped_runs()[-1].regions

        def add(axis, side, value, what, scale=1.0):
            v = evaluate(value) if isinstance(value, str) else value
            if v is None or math.isinf(v):
                return
            planes.setdefault((axis, side), []).append((float(v) * scale, what))

        for fid, c in self.wall_fixes().items():
            w = list(c.words)
            if c.words[3] == "wall/gran":
                if "wiggle" in w[4:] or "shear" in w[4:]:
                    other.append(f"fix {fid} moves its wall (wiggle/shear, {c.at()})")
                    if "wiggle" in w[4:]:
                        continue
                for axis, key in enumerate(("xplane", "yplane", "zplane")):
                    if key in w[4:]:
                        k = w.index(key, 4)
                        if k + 2 >= len(w):
                            raise ScriptError(f"{c.where(self.path)}: fix {fid} {key} needs two values (lo hi, either "
                                              "NULL); correct the line (LAMMPS refuses it too)")
                        lo, hi = w[k + 1], w[k + 2]
                        if lo != "NULL":
                            add(axis, "lo", lo, f"fix {fid} {key} ({c.at()})")
                        if hi != "NULL":
                            add(axis, "hi", hi, f"fix {fid} {key} ({c.at()})")
                for key in ("xcylinder", "ycylinder", "zcylinder"):
                    if key in w[4:]:
                        other.append(f"fix {fid} {key} ({c.at()})")
                continue
            if "region" not in w[4:] or w.index("region", 4) + 1 >= len(w):
                raise ScriptError(f"{c.where(self.path)}: fix {fid} wall/gran/region names no region; correct the line "
                                  "(LAMMPS refuses it too)")
            rid = w[w.index("region", 4) + 1]
            region = regions.get(rid)
            if region is None:
                other.append(f"fix {fid}: region {rid} not defined in the script" + self._not_followed_hint())
                continue
            what = (f"fix {fid} region {rid} {region.style}{' side out' if region.side_out else ''} "
                    f"({region.command.at()})")
            if region.moving:
                other.append(what + " (the region moves: not a fixed wall)")
                continue
            if region.scale is None:
                other.append(what + " (lattice units with a lattice granel could not tell)")
                continue
            if region.style == "block":
                for axis in range(3):
                    for face, side in ((2 * axis, "lo"), (2 * axis + 1, "hi")):
                        value = region.args[face]
                        if value in ("INF", "-INF", "EDGE") or face + 1 in region.open_faces:
                            continue
                        add(axis, "any" if region.side_out else side, value, what, region.scale[axis])
            elif region.style == "plane":
                point = [evaluate(v) for v in region.args[:3]]
                normal = [evaluate(v) for v in region.args[3:6]]
                axes = [a for a in range(3) if normal[a]]
                if None in point or None in normal or len(axes) != 1:
                    other.append(what + " (not an axis-aligned plane)")
                    continue
                a = axes[0]
                # the particles are on the side the normal points to (side in)
                add(a, ("lo" if normal[a] > 0 else "hi") if not region.side_out else ("hi" if normal[a] > 0 else "lo"),
                    point[a], what, region.scale[a])
            else:
                other.append(what)
        return planes, other


def read_script(path, variables: dict[str, str] | None = None, *, through_lammps: bool | None = None) -> Script:
    """The commands the LAMMPS input ``path`` executes, ``variables`` given as ``lmp -var NAME VALUE``
    gives them. ``through_lammps``: None (default) runs it through LAMMPS where the ``lammps`` extra is
    installed and the script runs no ``shell`` command, falling back to granel's reader where LAMMPS
    cannot run it (the notes say why and what granel's reader could not follow); True insists on LAMMPS
    (refused where it cannot), False uses granel's reader only."""
    path = Path(path)
    own = read_commands(path, variables)  # also checks the file: exists, text, size
    shell = commands_outside(path)
    reason = None
    if through_lammps is not False:
        if shell:
            reason = f"the script runs shell or python commands ({'; '.join(shell[:4])}), which granel does not run"
        else:
            echo = run_through_lammps(path, variables)
            if echo.commands is not None:
                notes = [f"read through LAMMPS (lmp -skiprun -echo screen, {len(echo.commands)} commands granel reads, "
                         f"{echo.seconds:.1f} s" + (f"; copied from the script's folder: {', '.join(echo.copied)}"
                                                    if echo.copied else "") + ")"]
                return Script(path, echo.commands, own.variables, {}, "lammps", notes)
            reason = echo.reason
        if through_lammps:
            raise ScriptError(f"{path}: {reason}")
    notes = ["read by granel's own reader" + (f", because {reason}" if reason else "")]
    if own.unfollowed:
        notes.append("granel's reader could not follow: " + "; ".join(f"line {n}: {w}" for n, w in own.unfollowed[:12])
                     + (f"; and {len(own.unfollowed) - 12} more" if len(own.unfollowed) > 12 else "")
                     + ". What they define (walls, computes, a timestep) is not seen: give --columns, --dt and "
                       "--container where it matters"
                     + ("; variables set on LAMMPS's command line: --var NAME=VALUE" if own.unresolved else ""))
    return Script(path, own.commands, own.variables, own.unresolved, "granel", notes, own.unfollowed)
