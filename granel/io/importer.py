"""Writing imported frames to a run file: progress, nothing lost when a later file is bad, --skip-bad."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ..runfile import RunWriter
from .lammps import dump_files, frames_of

__all__ = ["ImportSummary", "import_run"]


@dataclass
class ImportSummary:
    out: Path
    frames: int
    particles: tuple[int, int]  # fewest and most particles in a frame
    skipped: list[str] = field(default_factory=list)


def import_run(out, particles, pairs=None, walls=None, *, columns=None, dt=None, skip_bad: bool = False,
               overwrite: bool = False, precision: str = "mixed", progress: bool = False,
               source: str = "lammps") -> ImportSummary:
    """Write the frames of LAMMPS dumps to the run file ``out`` (see :func:`granel.io.read_lammps`).

    Frames are appended one at a time, so a bad file met later leaves every frame before it in ``out``
    (the error is raised after them); with ``skip_bad`` bad snapshots are skipped and listed in the
    summary (and in the run's metadata).
    """
    out = Path(out)
    files = dump_files(particles)
    pair_files = None if pairs is None else dump_files(pairs)
    wall_files = None if walls is None else dump_files(walls)
    skipped: list[str] | None = [] if skip_bad else None
    metadata = {"engine": f"import:{source}", "imported_from": {"particles": [str(p) for p in files],
                "pairs": None if pair_files is None else [str(p) for p in pair_files],
                "walls": None if wall_files is None else [str(p) for p in wall_files],
                "columns": dict(columns or {}), "dt": dt}}
    frames, counts = 0, []
    bar = tqdm(unit="frame", desc=f"import from {len(files)} file(s)", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    with RunWriter(out, metadata=metadata, precision=precision, overwrite=overwrite) as writer:
        try:
            for frame in frames_of(files, pair_files, wall_files, columns=columns, dt=dt, skipped=skipped):
                writer.append(frame)
                frames += 1
                counts.append(len(frame))
                bar.update(1)
                bar.set_postfix_str(f"t = {frame.time:.4g}, {len(frame)} particles, {len(frame.contacts)} contacts")
        finally:
            bar.close()
    return ImportSummary(out, frames, (min(counts), max(counts)) if counts else (0, 0), skipped or [])
