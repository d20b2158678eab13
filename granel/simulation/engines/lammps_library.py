"""Loading LAMMPS's Python module and library: the one place that knows how the PyPI wheel is installed.

The ``lammps`` wheel (2025.7.22.4.0) links ``libmpi.so.12``, which the
``mpich`` wheel installs in the environment's ``lib/`` folder, outside the
loader's search path. :func:`import_lammps` preloads it with ``RTLD_GLOBAL``
so that users never set ``LD_LIBRARY_PATH``, and turns every way the import
can fail into an :class:`~granel.errors.EngineUnavailableError` naming the fix.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import importlib.util
import os
import sys

from ...errors import EngineError, EngineUnavailableError

__all__ = ["import_lammps", "new_lammps", "lammps_versions"]

_INSTALL_HINT = (
    "install granel's LAMMPS extra: pip install -e .[lammps] "
    "(it pins lammps==2025.7.22.4.0 and the mpich wheel that provides libmpi.so.12)"
)

_MPI_HANDLE = None  # keeps the preloaded libmpi alive for the process


def _libmpi_candidates() -> list[str]:
    """Where the mpich wheel may have put libmpi.so.12, best first."""
    paths = []
    for prefix in dict.fromkeys((sys.prefix, sys.exec_prefix)):
        paths.append(os.path.join(prefix, "lib", "libmpi.so.12"))
    try:
        dist = importlib.metadata.distribution("mpich")
    except importlib.metadata.PackageNotFoundError:
        dist = None
    if dist is not None:
        for f in dist.files or ():
            if os.path.basename(str(f)) == "libmpi.so.12":
                paths.append(os.path.normpath(str(dist.locate_file(f))))
    return [p for p in dict.fromkeys(paths) if os.path.isfile(p)]


def _preload_libmpi() -> None:
    """Load libmpi.so.12 globally so that liblammps.so resolves it (no LD_LIBRARY_PATH)."""
    global _MPI_HANDLE
    if _MPI_HANDLE is not None:
        return
    errors = []
    for path in _libmpi_candidates() + ["libmpi.so.12"]:  # last: the system loader's search
        try:
            _MPI_HANDLE = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            return
        except OSError as exc:
            errors.append(f"{path}: {exc}")
    # Not fatal by itself: a LAMMPS build without MPI does not need it.  The
    # probe of liblammps in import_lammps() turns a real need into an error.


def import_lammps():
    """Import and return the ``lammps`` Python module, ready to instantiate.

    Preloads ``libmpi.so.12`` from the environment's ``lib/`` folder (where the
    ``mpich`` wheel puts it) with ``RTLD_GLOBAL`` before LAMMPS's shared
    library is loaded, so that users never set ``LD_LIBRARY_PATH``.

    Raises
    ------
    EngineUnavailableError
        If the ``lammps`` module is not installed, or its library cannot be
        loaded (e.g. libmpi missing); the message gives the fix.
    """
    if importlib.util.find_spec("lammps") is None:
        raise EngineUnavailableError(f"the LAMMPS Python module is not installed; {_INSTALL_HINT}")
    _preload_libmpi()
    import lammps  # noqa: PLC0415

    # `import lammps` succeeds even when liblammps.so cannot be loaded (that
    # happens only when an instance is created); probe it now for a clear error.
    libdir = os.path.dirname(os.path.abspath(lammps.__file__))
    for name in ("liblammps.so", "liblammps.so.0", "liblammps.dylib"):
        path = os.path.join(libdir, name)
        if os.path.isfile(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError as exc:
                raise EngineUnavailableError(f"LAMMPS's library {path} cannot be loaded ({exc}); {_INSTALL_HINT}") from None
            break
    return lammps


class GuardedLammps:
    """A LAMMPS instance whose input commands raise :class:`~granel.errors.EngineError`, naming the
    command and LAMMPS's own message, instead of LAMMPS's bare ``Exception``; everything else is
    the ``lammps.lammps`` object's own."""

    _COMMANDS = ("command", "commands_list", "commands_string")

    def __init__(self, lmp):
        object.__setattr__(self, "_lmp", lmp)

    def __getattr__(self, name):
        attr = getattr(self._lmp, name)
        if name not in self._COMMANDS:
            return attr

        def guarded(text, *args, **kwargs):
            try:
                return attr(text, *args, **kwargs)
            except Exception as exc:  # LAMMPS raises Exception (or its MPIAbortException) with "ERROR: ..."
                if isinstance(exc, EngineError):
                    raise
                shown = text if isinstance(text, str) else "; ".join(map(str, text))
                shown = shown if len(shown) < 300 else shown[:300] + " ..."
                raise EngineError(f"LAMMPS refused the command {shown!r}: {str(exc).strip()}") from None

        return guarded


def new_lammps(cmdargs=(), quiet: bool = True):
    """A new in-process LAMMPS instance (a :class:`GuardedLammps`); ``quiet`` adds ``-log none -screen none``."""
    lammps = import_lammps()
    args = (["-log", "none", "-screen", "none"] if quiet else []) + list(cmdargs)
    return GuardedLammps(lammps.lammps(cmdargs=args))



def lammps_versions(lmp) -> dict:
    """What LAMMPS itself says it is: its release date as an integer (``lmp.version()``) and the Python
    package's version."""
    try:
        package = importlib.metadata.version("lammps")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a LAMMPS built from source
        package = None
    return {"lammps_version": int(lmp.version()), "lammps_python_package": package}
