"""Flow geometries as data: the silo with a slit in its base, the pusher, and blocks of space.

Coordinates (docs/physics.md): side walls at x = -width/2 and +width/2, the
base at z = 0, periodic in y with period ``depth``; gravity along -z. An
engine turns these into its own walls and groups (LAMMPS: in
:mod:`granel.simulation.engines.lammps_input`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["Block", "SlitSilo", "Pusher"]

_INF = math.inf


@dataclass(frozen=True)
class Block:
    """An axis-aligned block of space, ``lo <= x < hi`` per axis; infinite bounds leave an axis open."""

    lo: tuple[float, float, float] = (-_INF, -_INF, -_INF)
    hi: tuple[float, float, float] = (_INF, _INF, _INF)

    def __post_init__(self):
        lo, hi = tuple(float(v) for v in self.lo), tuple(float(v) for v in self.hi)
        if len(lo) != 3 or len(hi) != 3:
            raise InputError(f"Block: lo and hi need 3 values each, got {self.lo!r} and {self.hi!r}")
        if any(math.isnan(v) for v in lo + hi) or any(a >= b for a, b in zip(lo, hi)):
            raise InputError(f"Block: lo must be below hi on every axis, got lo={lo} hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def below(cls, z: float) -> "Block":
        """Everything with z < ``z``."""
        return cls(hi=(_INF, _INF, z))


@dataclass(frozen=True)
class SlitSilo:
    """A quasi-3D silo: flat frictional side walls and base, periodic in y, a slit |x| < slit_width/2 in the base.

    ``slit_width = 0``: a closed, flat base (the pushing flow, or a packing
    that never drains). The slit is closed until the engine's ``open_slit``.
    """

    width: float
    depth: float
    slit_width: float = 0.0

    def __post_init__(self):
        for name in ("width", "depth"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InputError(f"SlitSilo {name}: expected a positive number of d, got {value!r}")
        if not 0 <= self.slit_width < self.width:
            raise InputError(f"SlitSilo slit_width: must be >= 0 and below the width {self.width}, got {self.slit_width!r}")

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def has_slit(self) -> bool:
        return self.slit_width > 0

    def interior(self, z_lo: float, z_hi: float, margin: float = 0.0) -> Block:
        """The block between the side walls (``margin`` away from them), all of y, from z_lo to z_hi."""
        h = self.half_width - margin
        return Block((-h, 0.0, z_lo), (h, self.depth, z_hi))


@dataclass(frozen=True)
class Pusher:
    """The study's pushing flow: particles below ``frozen_below`` are frozen; those at x >= ``x_from`` move up.

    The moving part rises rigidly at ``speed`` (d/tau) along +z.
    """

    frozen_below: float = 7.5
    speed: float = 0.2
    x_from: float = 0.0

    @property
    def frozen(self) -> Block:
        return Block(hi=(self.x_from, _INF, self.frozen_below))

    @property
    def moving(self) -> Block:
        return Block(lo=(self.x_from, -_INF, -_INF), hi=(_INF, _INF, self.frozen_below))

    @property
    def velocity(self) -> tuple[float, float, float]:
        return (0.0, 0.0, float(self.speed))
