"""LAMMPS binary dumps (``dump custom`` to a ``.bin`` file), snapshot by snapshot.

The layout is that of LAMMPS's ``tools/binary2txt.cpp`` (the default
``-DLAMMPS_SMALLBIG`` build, native byte order): per snapshot a 64-bit
timestep (negative: the length of a magic string, then the string, an
endian flag, a revision and the real timestep), the atom count, the
triclinic flag, six boundary codes (0 p, 1 f, 2 s, 3 m), the box, the
values per atom; from revision 2 the units, an optional time and the column
names; then the processors' chunks of doubles. Errors name the file and the
byte offset.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Iterator

import numpy as np

from .snapshot import DumpError, DumpSnapshot

__all__ = ["iter_binary_dump"]

_BOUNDARY = "pfsm"


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.fh = open(path, "rb")  # noqa: SIM115 - closed in iter_binary_dump
        self.start = 0

    def read(self, n: int, what: str) -> bytes:
        at = self.fh.tell()
        data = self.fh.read(n)
        if len(data) != n:
            raise DumpError(f"{self.path}: byte {at}: the file ends inside {what} of the snapshot at byte "
                            f"{self.start}: truncated")
        return data

    def unpack(self, fmt: str, what: str):
        return struct.unpack("=" + fmt, self.read(struct.calcsize("=" + fmt), what))


def iter_binary_dump(path) -> Iterator[DumpSnapshot]:
    path = Path(path)
    r = _Reader(path)
    try:
        while True:
            r.start = r.fh.tell()
            head = r.fh.read(8)
            if not head:
                return
            if len(head) != 8:
                raise DumpError(f"{path}: byte {r.start}: {len(head)} stray bytes at the end: truncated")
            (timestep,) = struct.unpack("=q", head)
            revision, magic = 1, None
            if timestep < 0:
                length = -timestep
                if length > 64:
                    raise DumpError(f"{path}: byte {r.start}: not a LAMMPS binary dump (a magic string of {length} bytes)")
                magic = r.read(length, "the format name").decode("ascii", "replace")
                endian, revision = r.unpack("ii", "the endian flag")
                if endian != 1:
                    raise DumpError(f"{path}: byte {r.start}: written with the other byte order; convert it with "
                                    "LAMMPS's binary2txt on a machine of that kind")
                (timestep,) = r.unpack("q", "the timestep")
            (natoms,) = r.unpack("q", "the atom count")
            (triclinic,) = r.unpack("i", "the triclinic flag")
            codes = r.unpack("6i", "the boundary codes")
            bounds = r.unpack("6d", "the box")
            if triclinic:
                raise DumpError(f"{path}: byte {r.start}: a triclinic box: granel's frames are orthogonal boxes")
            (size_one,) = r.unpack("i", "the values per atom")
            time, columns = None, None
            if magic is not None and revision > 1:
                (length,) = r.unpack("i", "the units")
                if length > 0:
                    r.read(length, "the units")
                (flag,) = r.unpack("b", "the time flag")
                if flag:
                    (time,) = r.unpack("d", "the time")
                (length,) = r.unpack("i", "the column names")
                columns = r.read(length, "the column names").decode("ascii", "replace").split()
            if columns is None or len(columns) != size_one:
                raise DumpError(f"{path}: byte {r.start}: a binary dump without its column names (an old LAMMPS): "
                                "convert it with LAMMPS's binary2txt and name the columns in the text file")
            if natoms < 0 or size_one <= 0:
                raise DumpError(f"{path}: byte {r.start}: corrupt header ({natoms} atoms of {size_one} values)")
            (nchunk,) = r.unpack("i", "the chunk count")
            chunks = []
            for _ in range(nchunk):
                (n,) = r.unpack("i", "a chunk's size")
                if n < 0 or n % size_one:
                    raise DumpError(f"{path}: byte {r.fh.tell() - 4}: corrupt chunk size {n}")
                chunks.append(np.frombuffer(r.read(8 * n, "a chunk"), dtype=np.float64))
            data = np.concatenate(chunks) if chunks else np.zeros(0)
            if data.size != natoms * size_one:
                raise DumpError(f"{path}: byte {r.start}: the snapshot holds {data.size // size_one} atoms but its "
                                f"header says {natoms}")
            unknown = [c for c in codes if not 0 <= c < len(_BOUNDARY)]
            if unknown:
                raise DumpError(f"{path}: byte {r.start}: boundary code {unknown[0]} is none of LAMMPS's (0-3: p f s "
                                "m): the file is damaged, or not a LAMMPS binary dump")
            flags = tuple(_BOUNDARY[codes[2 * a]] + _BOUNDARY[codes[2 * a + 1]] for a in range(3))
            lo, hi = np.array(bounds[0::2]), np.array(bounds[1::2])
            yield DumpSnapshot(path, 0, int(timestep), time, columns, data.reshape(natoms, size_one).copy(), lo, hi,
                               flags, kind="atoms", extra={"offset": r.start})
    finally:
        r.fh.close()
