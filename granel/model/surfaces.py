"""The typed wall surfaces a container is made of (side planes, flat base, base block, inclined wall,
cylinder), their records, and the geometry of the inclined walls' solids in the xz plane.

:class:`granel.model.geometry.Walls` (the simulated container) and
:class:`granel.model.container.Container` (the measured one, of a simulated or an imported run) both
hold these surfaces; the kinds and how each engine builds them are in :mod:`granel.model.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import InputError

__all__ = ["Surface", "SidePlanes", "PeriodicSides", "FlatBase", "BaseBlock", "InclinedWall", "Cylinder", "SURFACE_KINDS",
           "surface_from_dict", "in_polygon", "polygon_distance"]


@dataclass(frozen=True, kw_only=True)
class Surface:
    """One wall of a container. ``name``: the engine's id for it (LAMMPS's fix and region id), unique in
    the container; ``part``: the removable part it belongs to (None: always there)."""

    kind: ClassVar[str] = ""
    name: str
    part: str | None = None

    def to_dict(self) -> dict:
        from dataclasses import asdict  # noqa: PLC0415

        return {"kind": self.kind, **asdict(self)}


@dataclass(frozen=True, kw_only=True)
class SidePlanes(Surface):
    """The side walls x = ``lo`` and x = ``hi``; a particle feels only the nearer (LAMMPS's ``xplane``)."""

    kind: ClassVar[str] = "planes"
    lo: float
    hi: float


@dataclass(frozen=True, kw_only=True)
class PeriodicSides(Surface):
    """No wall across x: the container is periodic along x, with period ``hi - lo`` (an inclined chute,
    whose flow runs along x). It takes the side planes' place, first in a container; no engine builds a
    wall for it (LAMMPS: ``boundary p p fm``)."""

    kind: ClassVar[str] = "period"
    lo: float
    hi: float


@dataclass(frozen=True, kw_only=True)
class FlatBase(Surface):
    """A flat base z = ``z``, particles above it."""

    kind: ClassVar[str] = "floor"
    z: float = 0.0


@dataclass(frozen=True, kw_only=True)
class BaseBlock(Surface):
    """A solid piece of base: xlo <= x <= xhi, z <= ztop, all of y; particles outside it (``side out``)."""

    kind: ClassVar[str] = "block"
    xlo: float
    xhi: float
    ztop: float = 0.0


@dataclass(frozen=True, kw_only=True)
class InclinedWall(Surface):
    """An inclined wall: the solid parallelogram in xz whose bottom edge runs from (xlo, zlo) to (xhi, zlo)
    and whose top edge is that edge moved by (``tilt``, zhi - zlo), all of y (LAMMPS's ``region prism``
    with xz tilt ``tilt``, ``side out``). Its faces x = xlo + tilt s and x = xhi + tilt s (s = (z - zlo) /
    (zhi - zlo)) are the inclined ones."""

    kind: ClassVar[str] = "prism"
    xlo: float
    xhi: float
    zlo: float
    zhi: float
    tilt: float

    def __post_init__(self):
        if not (self.xlo < self.xhi and self.zlo < self.zhi) or not all(
                math.isfinite(v) for v in (self.xlo, self.xhi, self.zlo, self.zhi, self.tilt)):
            raise InputError(f"InclinedWall {self.name}: needs finite xlo < xhi and zlo < zhi, got {self}")

    def polygon(self) -> np.ndarray:
        """(4, 2) its corners in xz, counter-clockwise."""
        return np.array([(self.xlo, self.zlo), (self.xhi, self.zlo), (self.xhi + self.tilt, self.zhi),
                         (self.xlo + self.tilt, self.zhi)], dtype=float)


@dataclass(frozen=True, kw_only=True)
class Cylinder(Surface):
    """A cylinder of ``radius`` along y through (x, z) = ``centre``; ``inside``: particles fill it (a
    drum), else they flow around it (an obstacle). No engine builds it yet: they refuse it."""

    kind: ClassVar[str] = "cylinder"
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    inside: bool = False


SURFACE_KINDS: dict[str, type[Surface]] = {c.kind: c for c in (SidePlanes, PeriodicSides, FlatBase, BaseBlock,
                                                                InclinedWall, Cylinder)}


def surface_from_dict(d: dict) -> Surface:
    d = dict(d)
    kind = SURFACE_KINDS.get(d.pop("kind", None))
    if kind is None:
        raise InputError(f"container: unknown wall kind in {d!r}; kinds are {', '.join(SURFACE_KINDS)}")
    if "centre" in d:
        d["centre"] = tuple(d["centre"])
    return kind(**d)


def in_polygon(p: np.ndarray, x, z) -> np.ndarray:
    """Inside (or on) the convex counter-clockwise polygon ``p``."""
    inside = np.ones(np.broadcast(x, z).shape, bool)
    for k in range(len(p)):
        (ax, az), (bx, bz) = p[k], p[(k + 1) % len(p)]
        inside &= (bx - ax) * (z - az) - (bz - az) * (x - ax) >= 0
    return inside


def polygon_distance(p: np.ndarray, x, z) -> np.ndarray:
    """Distance from (x, z) to the boundary of polygon ``p``."""
    best = np.full(np.broadcast(x, z).shape, np.inf)
    for k in range(len(p)):
        (ax, az), (bx, bz) = p[k], p[(k + 1) % len(p)]
        ex, ez = bx - ax, bz - az
        s = np.clip(((x - ax) * ex + (z - az) * ez) / (ex * ex + ez * ez), 0.0, 1.0)
        best = np.minimum(best, np.hypot(x - ax - s * ex, z - az - s * ez))
    return best
