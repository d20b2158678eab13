"""Writing imported frames to a run file: progress, nothing lost when a later file is bad, --skip-bad."""

from __future__ import annotations

import dataclasses

import itertools
import sys
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ...errors import InputError
from ...model.container import Container
from ..publish import check_output_file
from ..runfile import RunWriter
from ..runfile.schema import check_replaceable
from .container_of import check_planes_against_contacts, container_from_contacts, container_from_planes, inclined_walls
from .lammps import dump_files, frames_of
from .lammps_script import ScriptError, read_script
from .lammps_text import iter_dump
from .liggghts import liggghts_frames_of, wall_groups_of

#: frames whose wall contacts ``--container infer`` reads
INFER_FRAMES = 10

__all__ = ["ImportSummary", "import_run"]


@dataclass
class ImportSummary:
    """What an import wrote: the run file, its frames, the fewest and most particles in a frame."""

    out: Path
    frames: int
    particles: tuple[int, int]  # fewest and most particles in a frame
    skipped: list[str] = field(default_factory=list)
    container: Container | None = None  #: the planes the frames were written with (None: the dumps' box)
    notes: list[str] = field(default_factory=list)  #: what was read from the input script, what was inferred


def _first_snapshot(files):
    """The first snapshot of the first dump file (its columns and time), None where it holds none."""
    return next(iter(iter_dump(files[0])), None)


def _first_columns(files) -> list[str]:
    snap = _first_snapshot(files)
    return [] if snap is None else list(snap.columns)


def _from_script(script, variables, pair_files, files, columns, dt, notes):
    """The columns and the time step the input script gives (explicit --columns and --dt win)."""
    s = read_script(script, variables)
    notes.append(f"input script {s.path}")
    notes += [f"  {line}" for line in s.notes]
    if pair_files is not None:
        mapping, said = s.columns(_first_columns(pair_files))
        notes += [f"  contact column {line}" for line in said]
        columns = {**mapping, **(columns or {})}
    notes += [f"  particle columns {line}" for line in s.check_fix_columns(_first_columns(files))]
    if dt is None:
        try:
            dt = s.dt
        except ScriptError:
            if getattr(_first_snapshot(files), "time", None) is None:
                raise
            notes.append("  time step: the dumped runs used several; the times are the dumps' own (ITEM: TIME)")
        if dt is not None:
            notes.append(f"  time step {dt:g} ({s.dt_source})")
    return s, columns, dt


def _container_for(container, script, first: list, notes: list) -> Container | None:
    if isinstance(container, Container):
        return container
    if container == "infer":
        return container_from_contacts(first[:INFER_FRAMES])
    if container not in (None, "script"):
        raise InputError(f"container: a Container, 'infer' or 'script', got {container!r}")
    if script is not None:
        planes, other = script.container_planes()
        check_planes_against_contacts(planes, first[:INFER_FRAMES], f"{script.path}")
        c = container_from_planes(planes, first[0], f"the wall fixes of {script.path}")
        inclined = inclined_walls(script)
        if inclined:  # a hopper's: the cells they cut hold less space
            c = dataclasses.replace(c, walls=tuple(inclined))
            other = [o for o in other if not any(f" region {w.name} " in o for w in inclined)]
        if other:
            notes.append("  walls that are not axis-aligned planes, so not in the container: " + "; ".join(other))
        return c
    if container == "script":
        raise InputError("container 'script' needs the input script (--input)")
    guess = container_from_contacts(first[:INFER_FRAMES])
    if any(v is not None for v in guess.lo + guess.hi):
        notes.append(f"the wall contacts put planes inside the dumps' box ({guess}); the frames keep the box. "
                     "--container infer uses those planes, --container 'x=LO:HI z=BASE:' gives them")
    return None


def import_run(out, particles, pairs=None, walls=None, *, columns=None, dt=None, skip_bad: bool = False,
               overwrite: bool = False, precision: str = "mixed", progress: bool = False,
               source: str = "lammps", liggghts: dict | None = None, script=None, variables: dict | None = None,
               container=None) -> ImportSummary:
    """Write the frames of LAMMPS or LIGGGHTS dumps to the run file ``out`` (see
    :func:`granel.files.importers.read_lammps`, :func:`granel.files.importers.read_liggghts`).

    ``source``: ``"lammps"`` or ``"liggghts"``. For LIGGGHTS, ``walls`` is a list of file groups, one
    per ``compute wall/gran/local``, and ``liggghts`` holds the other options of
    :func:`granel.files.importers.read_liggghts` (pair_keywords, wall_keywords, history_width,
    wall_history_width,
    compute). The run is written under a temporary name beside ``out`` and moved to ``out`` when every
    frame is in (an interrupted import leaves no ``out`` that looks whole; ``overwrite`` keeps the old
    ``out`` until then). A bad file met later leaves every frame before it in ``out``, marked incomplete
    (``Run.complete`` False; kept at the temporary name instead where ``out`` exists), and the error is
    raised after them; with ``skip_bad`` bad snapshots are skipped and listed in the summary (and in the
    run's metadata).
    """
    if source not in ("lammps", "liggghts"):
        raise InputError(f"import: unknown source {source!r}; granel imports lammps and liggghts dumps")
    if liggghts and source != "liggghts":
        raise InputError(f"{', '.join(sorted(liggghts))}: options of LIGGGHTS's pair/gran/local dumps, not of {source}")
    out = Path(out)
    check_output_file(out, overwrite, "--out", lambda path: check_replaceable(str(path)), "run.h5")  # before any dump
    files = dump_files(particles)
    pair_files = None if pairs is None else dump_files(pairs)
    skipped: list[str] | None = [] if skip_bad else None
    notes: list[str] = []
    parsed = None
    if script is not None:
        if source != "lammps":
            raise InputError("--input reads a LAMMPS input script; for LIGGGHTS give the columns with the import's "
                             "options (docs/import.md)")
        parsed, columns, dt = _from_script(script, variables, pair_files, files, columns, dt, notes)
    if source == "liggghts":
        wall_groups = [dump_files(group) for group in wall_groups_of(walls)]
        wall_files = [p for group in wall_groups for p in group] or None
        frames = liggghts_frames_of(files, pair_files, wall_groups, columns=columns, dt=dt, **(liggghts or {}),
                                    skipped=skipped)
    else:
        wall_files = None if walls is None else dump_files(walls)
        frames = frames_of(files, pair_files, wall_files, columns=columns, dt=dt, skipped=skipped)
    first, later_error = [], None
    try:  # the first frames tell the container; an error among them still leaves the frames before it written
        for frame in frames:
            first.append(frame)
            if len(first) == INFER_FRAMES:
                break
    except InputError as exc:
        if not first:
            raise
        later_error, frames = exc, iter(())
    if not first:
        raise InputError(f"{files[0]}: the dumps hold no snapshot that could be read" +
                         (f" ({len(skipped)} skipped: {skipped[0]})" if skipped else ""))
    chosen = _container_for(container, parsed, first, notes)
    if chosen is not None:
        notes.append(f"container {chosen} ({chosen.source}" + "".join(
            f"; {k}: {w}" for k, w in chosen.planes.items()) + "); the dumps' box runs "
            + ", ".join(f"{'xyz'[a]} {first[0].box.lo[a]:g} to {first[0].box.hi[a]:g}" for a in range(3)))
    frames = itertools.chain(first, frames)
    metadata = {"engine": f"import:{source}", "imported_from": {"particles": [str(p) for p in files],
                "pairs": None if pair_files is None else [str(p) for p in pair_files],
                "walls": None if wall_files is None else [str(p) for p in wall_files],
                "columns": dict(columns or {}), "dt": dt, **({"liggghts": dict(liggghts)} if liggghts else {}),
                **({"script": str(parsed.path), "script_notes": notes} if parsed is not None else {}),
                "box": {"lo": first[0].box.lo.tolist(), "hi": first[0].box.hi.tolist()}}}
    if chosen is not None:
        metadata["container"] = chosen.to_dict()
    written, counts = 0, []
    bar = tqdm(unit="frame", desc=f"import from {len(files)} file(s)", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    with RunWriter(out, metadata=metadata, precision=precision, overwrite=overwrite, staged=True) as writer:
        try:
            for frame in frames:
                if chosen is not None:
                    chosen.check(frame, f"frame at t = {frame.time:g}", outside=written == 0)
                    frame = chosen.apply(frame)
                writer.append(frame)
                written += 1
                counts.append(len(frame))
                bar.update(1)
                bar.set_postfix_str(f"t = {frame.time:.4g}, {len(frame)} particles, {len(frame.contacts)} contacts")
            if later_error is not None:  # raised in the writer: the frames before it are kept, marked incomplete
                raise later_error
        finally:
            bar.close()
    return ImportSummary(out, written, (min(counts), max(counts)) if counts else (0, 0), skipped or [], chosen, notes)
