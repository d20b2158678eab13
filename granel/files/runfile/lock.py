"""The writer's exclusive lock on a run file (one writer at a time, across processes)."""

from __future__ import annotations

import os

from ..flock import try_flock





class _Lock:
    """An advisory ``flock`` on a run file, separate from HDF5's own.

    HDF5 drops its file lock once a file is in SWMR-write mode (so that
    readers can open it), and a killed writer leaves the file marked "open
    for write". This lock tells the two apart: a live writer holds it
    shared for its whole life (readers' HDF5 locks are shared too, so they
    are not blocked), and the process recovering a file takes it
    exclusively, which succeeds only when no writer or reader has the file
    open. The kernel releases it when the holder dies, even by SIGKILL.
    On file systems without ``flock`` the lock is a no-op, with a warning
    (:func:`granel.files.flock.try_flock`).
    """

    def __init__(self, path: str):
        self._path = path
        self._fd = os.open(path, os.O_RDONLY)

    def acquire(self, exclusive: bool) -> bool:
        """Take the lock without waiting; False if another process holds it."""
        return try_flock(self._fd, exclusive, self._path)

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
