"""granel's own errors: one base class, so that callers (and the ``granel`` command) can tell them from bugs.

Every error granel raises on purpose, for input it cannot use or a state it
cannot continue from, derives from :class:`GranelError`, and its message says
what is wrong and how to fix it. The subclasses also derive from the built-in
exception a Python user would expect (``ValueError`` for a bad value,
``FileExistsError`` for an output that exists, ...), so ``except ValueError``
keeps working. The command line prints a ``GranelError`` as one line and exits
with status 2; any other exception is a bug and shows its traceback.
"""

from __future__ import annotations

__all__ = [
    "GranelError",
    "InputError",
    "OutputExistsError",
    "MissingInputError",
    "RunFileError",
    "EngineError",
    "EngineUnavailableError",
    "BusyError",
]


class GranelError(Exception):
    """Base of every error granel raises on purpose; the message names the problem and the fix."""


class InputError(GranelError, ValueError):
    """A value (argument, scenario key, array) granel cannot use."""


class OutputExistsError(GranelError, FileExistsError):
    """An output file exists and would be replaced."""


class MissingInputError(GranelError, FileNotFoundError):
    """An input file (run, fields, scenario, packing, checkpoint) is not there."""


class RunFileError(GranelError, ValueError):
    """A run or fields file that is not granel's, is damaged, or does not belong with the others."""


class EngineError(GranelError, RuntimeError):
    """A simulation engine cannot do what was asked (an insertion that does not fit, a state it cannot restore)."""


class EngineUnavailableError(GranelError, ImportError):
    """A simulation engine is not installed or cannot load its library."""


class BusyError(GranelError, BlockingIOError):
    """Another process holds a file granel needs to write."""
