"""Opening HDF5 files that may be damaged without hanging.

Two facts about HDF5 (2.0, as bundled with h5py) shape this module:

* A file opened as an SWMR reader skips the check a plain open makes at once,
  that the file is as long as its superblock says. A truncated file (an
  interrupted copy, a full disk) then opens, and every read of metadata past
  the cut fails its checksum.
* An SWMR reader retries a metadata read whose checksum fails, because a
  live writer may be half-way through updating it: 100 times by default,
  with a back-off that grows to about a second, in C code that Ctrl-C cannot
  interrupt. On a damaged file that is minutes of apparent hang per object.

So :func:`check_length` compares the file's length with the end-of-file
address in its superblock before any open (a live SWMR writer keeps the file
at least that long: measured over 600,000 samples of a writer appending as
fast as it can, and after SIGKILL), and :func:`limit_read_attempts` lowers the
retries of a file-access property list to a few, through the HDF5 library
that h5py loaded (HDF5's ``H5Pset_metadata_read_attempts``, which h5py does
not wrap). Where that library cannot be found, the length check still
catches truncation.
"""

from __future__ import annotations

import ctypes
import glob
import os
import struct
from functools import lru_cache

import h5py

__all__ = ["SIGNATURE", "READ_ATTEMPTS", "stored_end_of_file", "check_length", "limit_read_attempts"]

SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: metadata read attempts of an SWMR reader: enough to ride out a live
#: writer's update (each retry waits a little longer), few enough that a
#: damaged file fails in well under a second
READ_ATTEMPTS = 10


def stored_end_of_file(path) -> tuple[int, int] | None:
    """(superblock offset, end-of-file address) from the superblock of ``path``.

    Only superblock versions 2 and 3 (those of files that can be opened as
    SWMR readers) are read; None for other versions or no signature. The
    superblock sits at byte 0, 512, 1024, 2048, ... (after a user block).
    """
    with open(path, "rb") as f:
        offset = 0
        size = os.fstat(f.fileno()).st_size
        while offset + 48 <= size:
            f.seek(offset)
            head = f.read(48)
            if head[:8] == SIGNATURE:
                version, size_of_offsets = head[8], head[9]
                if version not in (2, 3) or size_of_offsets not in (2, 4, 8):
                    return None
                start = 12 + 2 * size_of_offsets  # base, extension, then end-of-file address
                fmt = {2: "<H", 4: "<I", 8: "<Q"}[size_of_offsets]
                (eof,) = struct.unpack(fmt, head[start : start + size_of_offsets])
                return offset, int(eof)
            offset = 512 if offset == 0 else offset * 2
    return None


def check_length(path) -> str | None:
    """None if ``path`` is as long as its superblock says, else a sentence saying by how much it is short."""
    found = stored_end_of_file(path)
    if found is None:
        return None
    base, eof = found
    size = os.path.getsize(path)
    if size < base + eof:
        return (f"truncated: it holds {size:,} bytes but its HDF5 superblock says {base + eof:,} "
                f"({base + eof - size:,} bytes missing, as an interrupted copy or a full disk leaves)")
    return None


@lru_cache(maxsize=1)
def _hdf5_library():
    """The HDF5 shared library h5py uses, opened with ctypes, or None.

    Other packages (netCDF4) may load HDF5 libraries of their own into the
    process, so the one bundled with h5py comes first; a library found
    among the loaded ones only serves where h5py bundles none (an h5py built
    against the system's HDF5).
    """
    here = os.path.dirname(h5py.__file__)
    candidates = []
    for pattern in ("../h5py.libs/libhdf5-*", "../h5py.libs/libhdf5.*", ".dylibs/libhdf5.*"):
        candidates += sorted(p for p in glob.glob(os.path.join(here, pattern)) if "_hl" not in os.path.basename(p))
    if not candidates:
        try:
            with open("/proc/self/maps") as maps:
                for line in maps:
                    path = line.split()[-1] if line.strip() else ""
                    name = os.path.basename(path)
                    if name.startswith("libhdf5") and "_hl" not in name and ".so" in name and path not in candidates:
                        candidates.append(path)
        except OSError:
            pass
    for path in candidates:
        try:
            lib = ctypes.CDLL(path)
            setter = lib.H5Pset_metadata_read_attempts
        except (OSError, AttributeError):
            continue
        setter.argtypes = [ctypes.c_int64, ctypes.c_uint]
        setter.restype = ctypes.c_int
        return lib
    return None


def limit_read_attempts(plist: h5py.h5p.PropFAID, attempts: int = READ_ATTEMPTS) -> bool:
    """Set the metadata read attempts of ``plist``; False if the HDF5 library was not found."""
    lib = _hdf5_library()
    if lib is None:
        return False
    return lib.H5Pset_metadata_read_attempts(plist.id, attempts) >= 0
