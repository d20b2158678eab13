"""On a file system without flock (NFS without a lock manager: ENOLCK; Lustre without flock: ENOSYS),
granel's locks go on with a warning that says so; they never report "another granel is writing"."""

from __future__ import annotations

import errno
import fcntl

import pytest

from granel.files import flock


@pytest.fixture
def no_flock(monkeypatch):
    def refuse(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", refuse)
    monkeypatch.setattr(flock, "_warned", set())


def test_every_lock_goes_on_with_a_warning_without_flock(tmp_path, no_flock):
    from granel.files.runfile.lock import _Lock
    from granel.simulation.driver import _OutputLock
    from granel.study.stages import FolderLock

    run = tmp_path / "run.h5"
    run.write_bytes(b"")
    with pytest.warns(RuntimeWarning, match=r"does not support flock \(ENOLCK.*make sure only one runs"):
        lock = _OutputLock(run)
        lock.acquire()
    lock.release()
    with pytest.warns(RuntimeWarning, match="does not support flock"):
        with FolderLock(tmp_path):
            pass
    with pytest.warns(RuntimeWarning, match="does not support flock"):
        assert _Lock(str(run)).acquire(exclusive=True)


def test_a_lock_held_by_another_is_still_busy(tmp_path):
    import os

    path = tmp_path / "x.lock"
    fd1, fd2 = os.open(path, os.O_CREAT | os.O_RDWR), os.open(path, os.O_RDWR)
    try:
        assert flock.try_flock(fd1, True, path) is True
        assert flock.try_flock(fd2, True, path) is False
    finally:
        os.close(fd1)
        os.close(fd2)


def test_another_lock_error_is_raised(tmp_path, monkeypatch):
    import os

    def broken(fd, operation):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(fcntl, "flock", broken)
    fd = os.open(tmp_path / "y.lock", os.O_CREAT | os.O_RDWR)
    try:
        with pytest.raises(OSError, match="Input/output"):
            flock.try_flock(fd, True, "y.lock")
    finally:
        os.close(fd)
