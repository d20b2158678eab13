"""Simulation engines behind one protocol (:class:`~granel.simulation.engines.base.Engine`), chosen by name.

:data:`ENGINES` maps a name (``granel run --engine NAME``) to what the engine declares
(:class:`EngineSpec`: its factory, whether it runs under MPI, its devices and threads);
:func:`make_engine` builds one. An engine converts its state into a
:class:`granel.Frame` at the boundary, so nothing downstream depends on it.
Adding an engine: docs/extending.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ...errors import InputError
from .base import Engine

__all__ = ["ENGINES", "Engine", "EngineSpec", "devices_text", "engine_spec", "make_engine"]


@dataclass(frozen=True)
class EngineSpec:
    """What an engine declares about itself, so that the command line and the study never branch on its name.

    factory : builds the engine from its options (``threads``, and ``device`` where it has several).
    label : how a report names it.
    mpi : it runs on several MPI ranks when an MPI launcher starts granel (``granel run --np N``); else it
        runs in one process, its parallelism in threads.
    devices : where it can run (``granel run --device``).
    threads_help : what ``--threads`` means for it.
    default_threads : its threads where ``--threads`` is not given (None: the engine decides).
    """

    name: str
    factory: Callable[..., Engine]
    label: str
    mpi: bool = False
    devices: tuple[str, ...] = ("cpu",)
    threads_help: str = "CPU threads"
    default_threads: int | None = None

    def options(self, threads: int | None = None, device: str = "cpu") -> dict:
        """The factory's options for ``--threads`` and ``--device``; an error naming the fix where the
        engine cannot run on ``device``."""
        if device not in self.devices:
            others = [s.name for s in ENGINES.values() if device in s.devices]
            fix = f"use --engine {', '.join(others)}" if others else "drop --device"
            raise InputError(f"engine {self.name} runs on {' or '.join(self.devices)}, not {device!r}; {fix}")
        options = {"threads": self.default_threads if threads is None else threads}
        if len(self.devices) > 1:
            options["device"] = device
        return options

    def run_arguments(self, workers: int, device: str = "cpu") -> list[str]:
        """``granel run``'s options that run this engine with ``workers`` MPI ranks (an MPI engine) or
        threads (another), on ``device``."""
        args = ["--engine", self.name, "--np" if self.mpi else "--threads", str(workers)]
        return args + (["--device", device] if len(self.devices) > 1 else [])


def _lammps(**options):
    from .lammps import LammpsEngine  # noqa: PLC0415 - LAMMPS is an optional extra

    return LammpsEngine(**options)


def _native(**options):
    from .native import NativeEngine  # noqa: PLC0415

    return NativeEngine(**options)


#: name -> what the engine declares (docs/extending.md: registering an engine is one entry here)
ENGINES = {
    "lammps": EngineSpec("lammps", _lammps, "LAMMPS", mpi=True,
                         threads_help="OpenMP threads per rank (OPENMP package; default 1)", default_threads=1),
    "native": EngineSpec("native", _native, "granel's native engine", devices=("cpu", "cuda"),
                         threads_help="CPU threads (default: all cores)"),
}


def devices_text() -> str:
    """Each registered engine's devices, for a command's help: ``lammps: cpu; native: cpu, cuda``."""
    return "; ".join(f"{name}: {', '.join(ENGINES[name].devices)}" for name in sorted(ENGINES))


def engine_spec(name: str) -> EngineSpec:
    """The declarations of the engine registered as ``name``."""
    if name not in ENGINES:
        raise InputError(f"unknown engine {name!r}; engines are {', '.join(sorted(ENGINES))}")
    return ENGINES[name]


def make_engine(name: str = "lammps", **options) -> Engine:
    """A new engine by registry name; ``options`` are the engine's own (e.g. ``threads`` for LAMMPS)."""
    return engine_spec(name).factory(**options)
