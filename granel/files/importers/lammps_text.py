"""LAMMPS text dumps (``dump custom``, ``dump local``; plain or ``.gz``), snapshot by snapshot.

A snapshot is the block that starts at ``ITEM: TIMESTEP`` (or at ``ITEM:
TIME``, which ``dump_modify time yes`` writes before it). Read here:
``TIMESTEP``, ``TIME``, ``NUMBER OF ATOMS`` / ``NUMBER OF ENTRIES``, ``BOX
BOUNDS`` with its boundary flags (``pp ff fm``; a triclinic box, ``xy xz
yz``, is refused), and the ``ATOMS`` / ``ENTRIES`` rows with their column
names; other ``ITEM:`` lines (``UNITS``...) are skipped. Every error names
the file and the line. :func:`iter_dump` reads a binary dump (a name ending in ``.bin``) through
:mod:`~granel.files.importers.lammps_binary`; both give
:class:`~granel.files.importers.snapshot.DumpSnapshot`.
"""

from __future__ import annotations

import csv
import gzip
import io
import itertools
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

from .lammps_binary import iter_binary_dump
from .printed import significant_digits
from .snapshot import DumpError, DumpSnapshot

__all__ = ["iter_dump", "first_timestep"]


def _open(path: Path):
    raw = open(path, "rb")  # noqa: SIM115 - closed by the wrapper
    magic = raw.read(2)
    raw.seek(0)
    if magic == b"\x1f\x8b":
        return io.TextIOWrapper(gzip.GzipFile(fileobj=raw), encoding="ascii", errors="strict")
    return io.TextIOWrapper(raw, encoding="ascii", errors="strict")


class _Lines:
    """Lines of a file with their numbers; errors say where."""

    def __init__(self, path: Path):
        self.path = path
        self.fh = _open(path)
        self.number = 0

    def next(self) -> str | None:
        try:
            line = self.fh.readline()
        except (OSError, EOFError, UnicodeDecodeError, gzip.BadGzipFile) as exc:
            raise DumpError(f"{self.path}: line {self.number + 1}: cannot be read ({exc}); the file is corrupt "
                            "or truncated") from None
        if line == "":
            return None
        self.number += 1
        return line

    def take(self, n: int) -> list[str]:
        """The next ``n`` lines (fewer at the end of the file)."""
        try:
            text = list(itertools.islice(self.fh, n))
        except (OSError, EOFError, UnicodeDecodeError, gzip.BadGzipFile) as exc:
            raise DumpError(f"{self.path}: after line {self.number}: cannot be read ({exc}); the file is corrupt "
                            "or truncated") from None
        self.number += len(text)
        return text

    def need(self, what: str) -> str:
        line = self.next()
        if line is None:
            raise DumpError(f"{self.path}: ends after line {self.number} where {what} should follow: the file is "
                            "truncated")
        return line

    def error(self, message: str) -> DumpError:
        return DumpError(f"{self.path}: line {self.number}: {message}")

    def close(self):
        self.fh.close()


def _number(lines: _Lines, text: str, kind, what: str):
    try:
        return kind(text.split()[0])
    except (ValueError, IndexError):
        raise lines.error(f"{what}: expected a number, got {text.strip()!r}") from None


def iter_dump(path) -> Iterator[DumpSnapshot]:
    """Every snapshot of the dump at ``path``, in the file's order (binary for a name ending in .bin)."""
    path = Path(path)
    if not path.is_file():
        raise DumpError(f"{path}: no such file")
    if path.suffix == ".bin":
        yield from iter_binary_dump(path)
        return
    lines = _Lines(path)
    try:
        header: dict = {}
        start = None
        while True:
            line = lines.next()
            if line is None:
                if header:
                    raise DumpError(f"{path}: ends inside the snapshot that starts at line {start}: truncated")
                return
            if not line.strip():
                continue
            if not line.startswith("ITEM:"):
                raise lines.error(f"expected an 'ITEM:' line, got {line.strip()[:60]!r}; not a LAMMPS text dump "
                                  "(or a dump with the wrong number of rows in the snapshot before)")
            item = line[5:].strip()
            if start is None:
                start = lines.number
            if item == "TIME":
                header["time"] = _number(lines, lines.need("the time"), float, "ITEM: TIME")
            elif item == "TIMESTEP":
                header["timestep"] = _number(lines, lines.need("the timestep"), int, "ITEM: TIMESTEP")
            elif item in ("NUMBER OF ATOMS", "NUMBER OF ENTRIES"):
                n = _number(lines, lines.need("the count"), int, f"ITEM: {item}")
                if n < 0:
                    raise lines.error(f"ITEM: {item}: negative count {n}")
                header["n"] = n
            elif item.startswith("BOX BOUNDS"):
                flags = item.split()[2:]
                if any(f in ("xy", "xz", "yz") for f in flags) or item.startswith("BOX BOUNDS abc"):
                    raise lines.error("a triclinic box: granel's frames are orthogonal boxes; write the dump from an "
                                      "orthogonal box")
                lo, hi = [], []
                for axis in "xyz":
                    bounds = lines.need(f"the {axis} bounds").split()
                    try:
                        lo.append(float(bounds[0]))
                        hi.append(float(bounds[1]))
                    except (ValueError, IndexError):
                        raise lines.error(f"box bounds of {axis}: expected two numbers, got {bounds!r}") from None
                if len(flags) != 3:
                    raise DumpError(f"{path}: line {start}: BOX BOUNDS without the three boundary flags (pp ff fm...)")
                header["box"] = (np.array(lo), np.array(hi), tuple(flags))
            elif item.startswith("ATOMS") or item.startswith("ENTRIES"):
                kind = "atoms" if item.startswith("ATOMS") else "entries"
                columns = item.split()[1:]
                if "timestep" not in header or "n" not in header:
                    raise lines.error(f"ITEM: {item.split()[0]} before the TIMESTEP and NUMBER lines of its snapshot")
                if len(set(columns)) != len(columns):
                    raise lines.error(f"a column appears twice: {columns}")
                yield _rows(lines, header, columns, kind, start)
                header, start = {}, None
            else:  # UNITS and anything newer: a value line follows
                lines.need(f"the value of ITEM: {item}")
    finally:
        lines.close()


def _rows(lines: _Lines, header: dict, columns: list[str], kind: str, start: int) -> DumpSnapshot:
    n, ncols = header["n"], len(columns)
    first = lines.number + 1
    text = lines.take(n)
    if len(text) < n:
        raise DumpError(f"{lines.path}: snapshot at line {start} (timestep {header['timestep']}) announces {n} "
                        f"rows but the file ends after {len(text)}: truncated, or the NUMBER line disagrees with the rows")
    block = "".join(text)
    if block.startswith("ITEM:") or "\nITEM:" in block:  # the next snapshot's header among the rows
        k = next(k for k, t in enumerate(text) if t.startswith("ITEM:"))
        raise DumpError(f"{lines.path}: line {first + k}: snapshot at line {start} (timestep {header['timestep']}) "
                        f"announces {n} rows but has {k}: the NUMBER line disagrees with the rows")
    values = _parse_rows(block, n, ncols)
    if values is None:  # find the first bad line, for the message
        for k, t in enumerate(text):
            if not _all_numbers(t):
                raise DumpError(f"{lines.path}: line {first + k}: not numbers: {t.strip()[:80]!r}")
            if len(t.split()) != ncols:
                raise DumpError(f"{lines.path}: line {first + k}: {len(t.split())} values where the header names "
                                f"{ncols} columns ({' '.join(columns)})")
        raise DumpError(f"{lines.path}: line {first}: the rows of the snapshot at line {start} cannot be read as "
                        f"{ncols} numbers each")
    box = header.get("box")
    return DumpSnapshot(lines.path, start, header["timestep"], header.get("time"), columns,
                        values.reshape(n, ncols), *(box if box else (None, None, None)), kind=kind,
                        extra={"row_line": first}, digits=significant_digits(text, ncols))


def _parse_rows(block: str, n: int, ncols: int) -> np.ndarray | None:
    """The ``n`` rows of ``ncols`` numbers in ``block`` as an (n, ncols) array, or None if a row is not
    ``ncols`` numbers.

    pandas's C reader (at about 140 MB/s, three times ``numpy.loadtxt``) with its round-trip float
    conversion, so that every value is the double nearest to its text, as Python's ``float`` gives.
    A short row is an empty field, which is not a number; a NaN still sends the block to a count of
    its values.
    """
    if n == 0:
        return np.zeros((0, ncols))
    import pandas as pd  # noqa: PLC0415 - xarray's dependency; loaded when a dump is read

    # no quoting, and NaN only where the text says nan (as printf writes it): pandas's other NA
    # spellings (NA, NULL, "") are not numbers to Python's float either
    options = dict(sep=r"\s+", header=None, dtype=np.float64, engine="c", quoting=csv.QUOTE_NONE,
                   keep_default_na=False, na_values=["nan", "-nan", "NaN", "-NaN"])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pandas 3 marks float_precision deprecated
            try:
                table = pd.read_csv(io.StringIO(block), float_precision="round_trip", **options)
            except TypeError:  # a pandas that dropped the option: its default conversion
                table = pd.read_csv(io.StringIO(block), **options)
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    values = table.to_numpy(dtype=np.float64)
    if values.shape != (n, ncols):
        return None
    if np.isnan(values).any() and sum(len(t.split()) for t in block.splitlines()) != n * ncols:
        return None
    return np.ascontiguousarray(values)


def _all_numbers(text: str) -> bool:
    try:
        [float(v) for v in text.split()]
    except ValueError:
        return False
    return True


def first_timestep(path) -> int:
    """The timestep of a dump's first snapshot (to order files by time)."""
    if Path(path).suffix == ".bin":
        for snap in iter_dump(path):
            return snap.timestep
    for step in iter_dump_headers(path):
        return step
    raise DumpError(f"{path}: no snapshot in the file")


def iter_dump_headers(path) -> Iterator[int]:
    """The timesteps of a dump, reading only as far as each one."""
    lines = _Lines(Path(path))
    try:
        while True:
            line = lines.next()
            if line is None:
                return
            if line.startswith("ITEM: TIMESTEP"):
                yield _number(lines, lines.need("the timestep"), int, "ITEM: TIMESTEP")
    finally:
        lines.close()
