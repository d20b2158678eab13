"""The granel run file: a sequence of frames plus metadata in one HDF5 file.

A run is written frame by frame with :class:`RunWriter` and read lazily with
:func:`load`, which returns a :class:`Run` (a sequence of
:class:`granel.Frame`). The schema, the precision of each field and the
crash-safety protocol are documented in ``docs/runfile.md``; in short:

* particle rows of all frames are concatenated in ``particles/*``, contact
  rows in ``contacts/*``, and ``frames/*`` holds one index row per frame
  (time, row offsets and counts, box);
* each append writes the particle and contact rows, flushes, then extends
  the index and flushes again; a reader counts only index rows that are
  present in every index dataset and consistent with the data, so a frame
  being written is invisible;
* the writer holds the file in HDF5 SWMR mode (single writer, multiple
  readers), under which HDF5 orders its metadata writes so that the file on
  disk is readable at every instant: a writer killed with SIGKILL leaves
  every completed frame readable, and readers may follow a run as it grows.

Units are granel's (docs/physics.md): lengths in d, masses in m, times in tau.

The package's modules: :mod:`~granel.files.runfile.schema` (datasets, precision, filters, opening and
creating files), :mod:`~granel.files.runfile.lock` (one writer at a time),
:mod:`~granel.files.runfile.index` (the per-frame index, damage and salvage),
:mod:`~granel.files.runfile.writer` (:class:`RunWriter`) and :mod:`~granel.files.runfile.reader`
(:func:`load`, :class:`Run`, :class:`RunView`).
"""


from .reader import Run, RunView, load
from .schema import CHUNK_ROWS, FORMAT, FORMAT_VERSION, INDEX_CHUNK_ROWS, PRECISIONS, check_replaceable
from .writer import RunWriter

__all__ = ["FORMAT", "FORMAT_VERSION", "Run", "RunView", "RunWriter", "load", "check_replaceable", "CHUNK_ROWS",
           "INDEX_CHUNK_ROWS", "PRECISIONS"]
