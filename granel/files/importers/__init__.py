"""Other programs' DEM output as granel Frames: :func:`read_lammps` (LAMMPS dumps), :func:`read_liggghts`
(LIGGGHTS dumps), :func:`import_run`.

``granel import lammps --particles 'part.*.dump.gz' [--pairs ...] [--walls ...] --out RUN.h5`` writes a
run file that ``measure``, ``tracers`` and the figures take as they take granel's own (docs/import.md).
"""

from .importer import import_run
from .lammps import read_lammps
from .liggghts import read_liggghts
from .snapshot import DumpError

__all__ = ["DumpError", "import_run", "read_lammps", "read_liggghts"]
