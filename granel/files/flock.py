"""Advisory ``flock`` locks that say what they could not do.

granel takes ``flock`` locks to keep two writers of one run file, one run's checkpoint or one
reproduction folder apart. Some file systems have no ``flock`` (NFS without a lock manager: ENOLCK;
Lustre mounted without ``flock``: ENOSYS or EOPNOTSUPP). There the lock cannot be had, which is not
"another process holds it": :func:`try_flock` then goes on without the lock and warns once per path,
saying that a second writer would not be stopped.
"""

from __future__ import annotations

import errno
import fcntl
import warnings

__all__ = ["try_flock", "NO_FLOCK"]

#: errno values meaning "this file system does not lock", not "someone holds the lock"
NO_FLOCK = frozenset({errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL})
_warned: set[str] = set()


def try_flock(fd: int, exclusive: bool, path) -> bool:
    """Take the lock on ``fd`` without waiting: True when taken (or the file system has no locks; a
    warning then says so), False when another process holds it. Other errors are raised."""
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        if exc.errno not in NO_FLOCK:
            raise
        if str(path) not in _warned:
            _warned.add(str(path))
            warnings.warn(f"{path}: this file system does not support flock ({errno.errorcode.get(exc.errno, exc.errno)}: "
                          f"{exc.strerror}); granel goes on without its lock, so it cannot stop a second granel "
                          "writing the same files: make sure only one runs", RuntimeWarning, stacklevel=3)
    return True
