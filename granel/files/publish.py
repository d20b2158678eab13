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
  writer got there first (the temporary file is then kept, and named).
"""

from __future__ import annotations

import errno
import os
import secrets
from collections.abc import Mapping
from pathlib import Path

from ..errors import InputError, MissingInputError, OutputExistsError

__all__ = ["same_file", "refuse_inputs_as_outputs", "temporary_beside", "publish", "write_new", "check_output_file", "check_png_output",
           "is_png"]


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

    The name is ``PATH.<pid>-<random>.part``: visible beside the output, so an
    interrupted writer's partial file is easy to find, and never shared.
    """
    path = Path(path)
    for _ in range(100):
        tmp = path.with_name(f"{path.name}.{os.getpid()}-{secrets.token_hex(4)}{suffix}")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise OSError(errno.EEXIST, f"cannot create a temporary file beside {path}")


def publish(tmp, path, overwrite: bool) -> None:
    """Move the finished file ``tmp`` to ``path``.

    With ``overwrite`` an existing ``path`` is replaced atomically. Without,
    the move fails if ``path`` exists, also when another process created it
    a moment ago (a hard link cannot replace a file); ``tmp`` is then kept
    and the error names it.
    """
    tmp, path = os.fspath(tmp), os.fspath(path)
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputExistsError(
            f"{path} appeared while this command was writing it (another process?); not replacing it. "
            f"This command's result is kept in {tmp}"
        ) from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if os.path.exists(path):  # a file system without hard links: check, then rename
            raise OutputExistsError(f"{path} appeared while this command was writing it; "
                                    f"this command's result is kept in {tmp}") from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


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
        tmp.unlink(missing_ok=True)
        raise
    return Path(path)
