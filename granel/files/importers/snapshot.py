"""A snapshot of a LAMMPS dump, text or binary (:class:`DumpSnapshot`), where it starts in its file
(:func:`location`), and the error of a dump that cannot be read as LAMMPS wrote it (:class:`DumpError`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import InputError

__all__ = ["DumpError", "DumpSnapshot", "location"]


class DumpError(InputError):
    """A dump file cannot be read as LAMMPS wrote it; the message names the file and the line."""


@dataclass
class DumpSnapshot:
    """One snapshot of a dump: ``data`` (n, len(columns)) float64, rows in the file's order."""

    path: Path
    line: int  # 1-based line of the snapshot's first ITEM
    timestep: int
    time: float | None
    columns: list[str]
    data: np.ndarray
    box_lo: np.ndarray | None = None
    box_hi: np.ndarray | None = None
    boundary: tuple[str, str, str] | None = None
    kind: str = "atoms"  # "atoms" (dump custom) or "entries" (dump local)
    extra: dict = field(default_factory=dict)
    #: significant digits each column was printed with (granel.files.importers.printed); None: binary,
    #: at full precision
    digits: np.ndarray | None = None

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def location(snap: DumpSnapshot) -> str:
    """Where a snapshot starts: file and line (text) or byte offset (binary), and its timestep."""
    at = f"byte {snap.extra['offset']}" if "offset" in snap.extra else f"line {snap.line}"
    return f"{snap.path}: {at} (timestep {snap.timestep})"
