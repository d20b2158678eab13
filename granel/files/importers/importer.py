"""Writing imported frames to a run file: progress, nothing lost when a later file is bad, --skip-bad."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ...errors import InputError
from ..runfile import RunWriter
from .lammps import dump_files, frames_of
from .liggghts import liggghts_frames_of, wall_groups_of

__all__ = ["ImportSummary", "import_run"]


@dataclass
class ImportSummary:
    """What an import wrote: the run file, its frames, the fewest and most particles in a frame."""

    out: Path
    frames: int
    particles: tuple[int, int]  # fewest and most particles in a frame
    skipped: list[str] = field(default_factory=list)


def import_run(out, particles, pairs=None, walls=None, *, columns=None, dt=None, skip_bad: bool = False,
               overwrite: bool = False, precision: str = "mixed", progress: bool = False,
               source: str = "lammps", liggghts: dict | None = None) -> ImportSummary:
    """Write the frames of LAMMPS or LIGGGHTS dumps to the run file ``out`` (see
    :func:`granel.files.importers.read_lammps`, :func:`granel.files.importers.read_liggghts`).

    ``source``: ``"lammps"`` or ``"liggghts"``. For LIGGGHTS, ``walls`` is a list of file groups, one
    per ``compute wall/gran/local``, and ``liggghts`` holds the other options of
    :func:`granel.files.importers.read_liggghts` (pair_keywords, wall_keywords, history_width,
    wall_history_width,
    compute). Frames are appended one at a time, so a bad file met later leaves every frame before it
    in ``out`` (the error is raised after them); with ``skip_bad`` bad snapshots are skipped and
    listed in the summary (and in the run's metadata).
    """
    if source not in ("lammps", "liggghts"):
        raise InputError(f"import: unknown source {source!r}; granel imports lammps and liggghts dumps")
    if liggghts and source != "liggghts":
        raise InputError(f"{', '.join(sorted(liggghts))}: options of LIGGGHTS's pair/gran/local dumps, not of {source}")
    out = Path(out)
    files = dump_files(particles)
    pair_files = None if pairs is None else dump_files(pairs)
    skipped: list[str] | None = [] if skip_bad else None
    if source == "liggghts":
        wall_groups = [dump_files(group) for group in wall_groups_of(walls)]
        wall_files = [p for group in wall_groups for p in group] or None
        frames = liggghts_frames_of(files, pair_files, wall_groups, columns=columns, dt=dt, **(liggghts or {}),
                                    skipped=skipped)
    else:
        wall_files = None if walls is None else dump_files(walls)
        frames = frames_of(files, pair_files, wall_files, columns=columns, dt=dt, skipped=skipped)
    metadata = {"engine": f"import:{source}", "imported_from": {"particles": [str(p) for p in files],
                "pairs": None if pair_files is None else [str(p) for p in pair_files],
                "walls": None if wall_files is None else [str(p) for p in wall_files],
                "columns": dict(columns or {}), "dt": dt, **({"liggghts": dict(liggghts)} if liggghts else {})}}
    written, counts = 0, []
    bar = tqdm(unit="frame", desc=f"import from {len(files)} file(s)", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    with RunWriter(out, metadata=metadata, precision=precision, overwrite=overwrite) as writer:
        try:
            for frame in frames:
                writer.append(frame)
                written += 1
                counts.append(len(frame))
                bar.update(1)
                bar.set_postfix_str(f"t = {frame.time:.4g}, {len(frame)} particles, {len(frame.contacts)} contacts")
        finally:
            bar.close()
    return ImportSummary(out, written, (min(counts), max(counts)) if counts else (0, 0), skipped or [])
