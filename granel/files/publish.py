"""Writing output files safely: never over an input, never through a shared temporary name.

Every command writes its outputs the same way:

* :func:`refuse_inputs_as_outputs` is called before any work: an output
  that is the same file as one of the command's inputs (the same path, a
  symbolic or hard link to it) is refused, whatever ``overwrite`` says, and
  so are two outputs that are the same file;
* :func:`temporary_beside` gives a temporary file of its own to each writer
  (created exclusively, named after the output, the process and a random
  token), so two processes writing the same output never share one;
* :func:`publish` moves the finished temporary file to its name: over an
  existing file only with ``overwrite``, else atomically refused if another
  writer got there first (the temporary file is then kept, renamed
  ``OUT.<pid>-<token>.kept.part``, and named).

A temporary does not outlive its writer: SIGTERM and SIGHUP remove this process's temporaries before it
dies as the signal would have it die (SIGINT is Ctrl-C, a ``KeyboardInterrupt`` that the writers' own
``except`` clauses clean up after), and a writer killed outright (SIGKILL, a crash) leaves its temporaries
to the next writer of the same output, which removes those whose process is gone
(:func:`remove_stale_temporaries`): never a live writer's, never one from another machine, never a result
that was kept and named.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import secrets
import signal
import socket
import threading
from collections.abc import Mapping
from pathlib import Path

from ..errors import InputError, MissingInputError, OutputExistsError

__all__ = ["same_file", "refuse_inputs_as_outputs", "temporary_beside", "publish", "write_new", "check_output_file",
           "check_png_output", "is_png", "remove_stale_temporaries", "forget_temporary", "kept_path"]


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (links included)."""
    a, b = os.fspath(a), os.fspath(b)
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def refuse_inputs_as_outputs(outputs: Mapping[str, object], inputs: Mapping[str, object]) -> None:
    """Raise InputError if an output is one of the inputs, or two outputs are the same file.

    ``outputs`` and ``inputs`` map a name for the user (an option such as
    ``--out``) to a path; None values are skipped.
    """
    outs = [(name, path) for name, path in outputs.items() if path is not None]
    ins = [(name, path) for name, path in inputs.items() if path is not None]
    for out_name, out in outs:
        for in_name, given in ins:
            if same_file(out, given):
                raise InputError(
                    f"{out_name} {out} is the same file as {in_name} {given}: granel never writes over one "
                    f"of a command's own inputs; choose another {out_name}"
                )
    for k, (name_a, a) in enumerate(outs):
        for name_b, b in outs[k + 1 :]:
            if same_file(a, b):
                raise InputError(f"{name_a} {a} and {name_b} {b} are the same file; give them different names")


def temporary_beside(path, suffix: str = ".part") -> Path:
    """Create an empty file next to ``path``, exclusive to this writer, and return its name.

    The name is ``PATH.<pid>-<token>.part``: visible beside the output, so an
    interrupted writer's partial file is easy to find, and never shared. The
    token is a tag of this machine (6 hex digits of a hash of its host name)
    and 8 random hex digits, so that a later writer can tell a temporary left
    by a dead process of this machine (:func:`remove_stale_temporaries`, done
    here first) from one another machine is writing on a shared file system.
    Until :func:`publish` moves it (or :func:`forget_temporary`), SIGTERM and
    SIGHUP remove it.
    """
    path = Path(path)
    remove_stale_temporaries(path)
    for _ in range(100):
        tmp = path.with_name(f"{path.name}.{os.getpid()}-{_host_tag()}{secrets.token_hex(4)}{suffix}")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            continue
        os.close(fd)
        _remove_on_signal(tmp)
        return tmp
    raise OSError(errno.EEXIST, f"cannot create a temporary file beside {path}")


# ---------------------------------------------------------------------------
# Temporaries of killed writers: removed by the signal, else by the next writer
# ---------------------------------------------------------------------------

#: what follows ``OUT.`` in a temporary's name: the writer's pid, the host tag, the random part, the suffix
_TEMPORARY_NAME = re.compile(r"(\d+)-([0-9a-f]{6})[0-9a-f]{8}\.(part|tmp)")
#: the signals whose default kills a process without running Python's cleanup
_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
_TEMPORARIES: dict[str, int] = {}  # this process's temporaries (path -> pid that made it) to remove on a signal
_PREVIOUS: dict = {}  # the handlers ours replaced, restored when no temporary is left


def _host_tag() -> str:
    """6 hex digits naming this machine in temporaries' names."""
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:6]


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine (another user's counts as alive)."""
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, another user's
        return True
    return True


def remove_stale_temporaries(path) -> list[Path]:
    """Remove the temporaries of ``path`` that a writer killed outright left beside it; returns them.

    Only names made by :func:`temporary_beside` (``PATH.<pid>-<token>.part`` or ``.tmp``) whose host tag
    is this machine's and whose pid is no running process are removed: a live writer's temporary (two
    writers of one output may run at once), one written from another machine (its pid means nothing
    here), a result kept and named after a refused move (``.kept.part``) and any other file are left.
    A pid reused by an unrelated process keeps its file, on the safe side.
    """
    path = Path(path)
    prefix, host, me = path.name + ".", _host_tag(), os.getpid()
    removed = []
    try:
        entries = list(os.scandir(path.parent if str(path.parent) else "."))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        match = _TEMPORARY_NAME.fullmatch(entry.name[len(prefix):])
        if match is None or match.group(2) != host:
            continue
        pid = int(match.group(1))
        if pid == me or _alive(pid):
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            os.unlink(entry.path)
        except OSError:  # another writer removed it first, or no permission: leave it
            continue
        removed.append(Path(entry.path))
    return removed


def forget_temporary(tmp) -> None:
    """Stop removing ``tmp`` on SIGTERM/SIGHUP (it was moved into place, kept for the user, or removed);
    when none is left, the signals' handlers are what they were."""
    _TEMPORARIES.pop(os.fspath(tmp), None)
    for name in [n for n, pid in _TEMPORARIES.items() if pid != os.getpid() or not os.path.lexists(n)]:
        _TEMPORARIES.pop(name, None)  # a fork's inherited entries, or removed by their writer
    if not _TEMPORARIES:
        _restore_handlers()


def _remove_on_signal(tmp) -> None:
    forget_temporary("")  # prune what is gone
    _TEMPORARIES[os.fspath(tmp)] = os.getpid()
    if threading.current_thread() is not threading.main_thread():
        return  # handlers can only be set from the main thread; the next writer removes it then
    for signum in _SIGNALS:
        if signum in _PREVIOUS:
            continue
        try:
            current = signal.getsignal(signum)
            if current not in (signal.SIG_DFL, None):
                continue  # ignored (nohup), or someone else's handler: theirs to decide
            _PREVIOUS[signum] = current
            signal.signal(signum, _on_signal)
        except (ValueError, OSError):
            continue


def _restore_handlers() -> None:
    if threading.current_thread() is not threading.main_thread():
        return
    for signum, previous in list(_PREVIOUS.items()):
        try:
            if signal.getsignal(signum) is _on_signal:
                signal.signal(signum, signal.SIG_DFL if previous is None else previous)
        except (ValueError, OSError):
            continue
        _PREVIOUS.pop(signum, None)


def _on_signal(signum, frame) -> None:
    """SIGTERM or SIGHUP: remove this process's temporaries, then die of the signal as before."""
    for name, pid in list(_TEMPORARIES.items()):
        if pid == os.getpid():
            try:
                os.unlink(name)
            except OSError:
                pass
    _TEMPORARIES.clear()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def kept_path(tmp) -> str:
    """The name a finished temporary is kept under when it cannot take its own: ``….kept.part``, which no
    later writer removes (:func:`remove_stale_temporaries`)."""
    root, suffix = os.path.splitext(os.fspath(tmp))
    return f"{root}.kept{suffix}"


def _keep(tmp: str) -> str:
    """Rename ``tmp`` to :func:`kept_path`; ``tmp`` itself where it cannot be renamed."""
    try:
        os.rename(tmp, kept_path(tmp))
    except OSError:
        return tmp
    return kept_path(tmp)


def publish(tmp, path, overwrite: bool, keep: bool = True) -> None:
    """Move the finished file ``tmp`` to ``path``.

    With ``overwrite`` an existing ``path`` is replaced atomically. Without,
    the move fails if ``path`` exists, also when another process created it
    a moment ago (a hard link cannot replace a file); ``tmp`` is then kept,
    renamed ``….kept.part`` so that no later writer takes it for a killed
    writer's temporary, and the error names it; with ``keep`` False it is
    left as it is, for the caller to remove.
    """
    tmp, path = os.fspath(tmp), os.fspath(path)
    if overwrite:
        os.replace(tmp, path)
        forget_temporary(tmp)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        kept = _keep(tmp) if keep else tmp
        forget_temporary(tmp)
        raise OutputExistsError(
            f"{path} appeared while this command was writing it (another process?); not replacing it. "
            f"This command's result is kept in {kept}"
        ) from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if os.path.exists(path):  # a file system without hard links: check, then rename
            kept = _keep(tmp) if keep else tmp
            forget_temporary(tmp)
            raise OutputExistsError(f"{path} appeared while this command was writing it; "
                                    f"this command's result is kept in {kept}") from None
        os.replace(tmp, path)
        forget_temporary(tmp)
        return
    os.unlink(tmp)
    forget_temporary(tmp)


def write_atomically(path, write) -> Path:
    """Replace ``path`` with what ``write(tmp)`` writes to an exclusive temporary beside it, in one
    rename: a reader (or a kill) sees the old file or the new one, never part of one. The temporary
    is removed when ``write`` fails."""
    tmp = temporary_beside(path, ".tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        forget_temporary(tmp)
    return Path(path)


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def is_png(path) -> bool:
    """Whether the file at ``path`` starts as a PNG image does."""
    try:
        with open(path, "rb") as f:
            return f.read(8) == PNG_MAGIC
    except OSError:
        return False


def check_output_file(path, overwrite: bool, option: str, check_kind, example: str) -> Path:
    """The one check of a command's output file, before any work: not a folder, in a folder that exists,
    an existing file only with ``overwrite``, and then only one of the output's kind (``check_kind(path)``
    raises OutputExistsError otherwise). ``option`` names it for the user (``--out``; "" for a positional
    argument), ``example`` is a file name to suggest."""
    path = Path(path)
    where = f"{option} {path}" if option else str(path)
    if path.is_dir():
        raise InputError(f"{where} is a directory; give a file name (e.g. {path / example})")
    if not path.parent.is_dir():
        raise MissingInputError(f"{where}: the folder {path.parent} does not exist; create it first")
    if path.exists():
        if not overwrite:
            raise OutputExistsError(f"{where} exists; choose another name or pass --overwrite")
        check_kind(path)
    return path


def check_png_output(path, overwrite: bool, option: str) -> None:
    """:func:`check_output_file` for a figure: a name ending in .png, replacing only a PNG image."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"{option} {path}: the figure is written as PNG; give a name ending in .png")

    def png_only(existing):
        if not is_png(existing):
            raise OutputExistsError(f"{option} {existing} exists and is not a PNG image; --overwrite replaces only "
                                    "figures, so choose another name")

    check_output_file(path, overwrite, option, png_only, "maps.png")


def write_new(path, write, overwrite: bool) -> Path:
    """``write(tmp)`` into an exclusive temporary beside ``path``, then :func:`publish` it there (over an
    existing file only with ``overwrite``): an interrupted writer leaves no partial file at ``path``."""
    tmp = temporary_beside(path)
    try:
        write(tmp)
        publish(tmp, path, overwrite)
    except BaseException:
        tmp.unlink(missing_ok=True)  # not a result kept by publish: that one was renamed
        raise
    finally:
        forget_temporary(tmp)
    return Path(path)
