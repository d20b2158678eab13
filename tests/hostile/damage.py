"""Ways a run file gets damaged: cut short, a flipped byte, a dataset gone, an index row overwritten."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py


def truncate(src, dst, n_bytes: int) -> Path:
    """``dst``: the first ``n_bytes`` of ``src`` (an interrupted copy, a full disk)."""
    with open(src, "rb") as f:
        Path(dst).write_bytes(f.read(n_bytes))
    return Path(dst)


def flip_byte(src, dst, offset: int) -> Path:
    """``dst``: ``src`` with the byte at ``offset`` inverted (bad storage, a bad transfer)."""
    data = bytearray(Path(src).read_bytes())
    data[offset % len(data)] ^= 0xFF
    Path(dst).write_bytes(bytes(data))
    return Path(dst)


def delete_dataset(src, dst, name: str) -> Path:
    """``dst``: ``src`` without the dataset ``name`` (e.g. ``particles/v``)."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        del f[name]
    return Path(dst)


def set_index(src, dst, row: int, field: str, value) -> Path:
    """``dst``: ``src`` with index row ``row`` of ``frames/<field>`` set to ``value``."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        ds = f["frames"][field]
        ds[row] = value
    return Path(dst)
