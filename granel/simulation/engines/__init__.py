"""Simulation engines behind one protocol (:class:`~granel.simulation.engines.base.Engine`), chosen by name.

:data:`ENGINES` maps a name (``granel run --engine NAME``) to a factory;
:func:`make_engine` builds one. An engine converts its state into a
:class:`granel.Frame` at the boundary, so nothing downstream depends on it.
Adding an engine: docs/extending.md.
"""

from __future__ import annotations

from ...errors import InputError
from .base import Engine

__all__ = ["ENGINES", "Engine", "make_engine"]


def _lammps(**options):
    from .lammps import LammpsEngine  # noqa: PLC0415 - LAMMPS is an optional extra

    return LammpsEngine(**options)


def _native(**options):
    from .native import NativeEngine  # noqa: PLC0415

    return NativeEngine(**options)


#: name -> factory(**options) of an Engine
ENGINES = {"lammps": _lammps, "native": _native}


def make_engine(name: str = "lammps", **options) -> Engine:
    """A new engine by registry name; ``options`` are the engine's own (e.g. ``threads`` for LAMMPS)."""
    if name not in ENGINES:
        raise InputError(f"unknown engine {name!r}; engines are {', '.join(sorted(ENGINES))}")
    return ENGINES[name](**options)
