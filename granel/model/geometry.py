"""Containers as data: typed wall surfaces with named removable parts, the pusher, and blocks of space.

Coordinates (docs/physics.md): side walls at x = -width/2 and +width/2, the
base at z = 0, periodic in y with period ``depth``; gravity along -z. A
:class:`Walls` is the container: a tuple of typed surfaces, the first the side
planes. A surface may belong to a named *part* (the slit silo's plug, ``"slit"``)
that a flow removes and restores (``Engine.remove_part`` / ``restore_part``).
Each engine maps the surface kinds to its own walls in one place (LAMMPS:
:func:`granel.simulation.engines.lammps_input.wall_commands`; the native
engine: its wall table, :meth:`granel.simulation.engines.native.engine.NativeEngine._geometry`).

Surface kinds (``Surface.kind``):

========  ==============================================================  ==============================
kind      the surface                                                     LAMMPS
========  ==============================================================  ==============================
planes    two parallel walls x = lo and x = hi (only the nearer acts)      ``wall/gran ... xplane lo hi``
period    no wall: x periodic from lo to hi (in the side planes' place)    ``boundary p p fm``
floor     the plane z = z, particles above it                             ``wall/gran ... zplane z NULL``
block     the solid xlo <= x <= xhi, z <= ztop, all of y (``side out``)    ``region block``, wall/gran/region
prism     a solid parallelogram in xz, all of y (an inclined wall)        ``region prism``, wall/gran/region
cylinder  a cylinder along y (room for one: no engine builds it yet)      --
========  ==============================================================  ==============================

The contact of a solid (block, prism) is with its nearest point (a face, an edge or a corner), as
LAMMPS's ``surface_exterior`` of region_block.cpp and region_prism.cpp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .surfaces import (SURFACE_KINDS, BaseBlock, Cylinder, FlatBase, InclinedWall, PeriodicSides, SidePlanes,
                       Surface, in_polygon, polygon_distance, surface_from_dict)

__all__ = ["Block", "Surface", "SidePlanes", "PeriodicSides", "FlatBase", "BaseBlock", "InclinedWall", "Cylinder",
           "Walls", "SlitSilo", "WedgeHopper", "InclinedChute", "Pusher", "SplitDrive", "ChuteDrive", "tilted_gravity",
           "SURFACE_KINDS", "SLIT"]

_INF = math.inf
#: the part name of the slit's plug: the piece of base under the slit a drainage removes
SLIT = "slit"


@dataclass(frozen=True)
class Block:
    """An axis-aligned block of space, ``lo <= x <= hi`` per axis (both bounds included, as every engine's
    selection of the particles in it: LAMMPS's region block, the native engine's test); infinite bounds
    leave an axis open."""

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


# ---------------------------------------------------------------------- the container


@dataclass(frozen=True)
class Walls:
    """A quasi-3D container, periodic in y with period ``depth``, between side walls ``width`` apart:
    its typed ``surfaces``, the first the side planes (:class:`SidePlanes` at x = -width/2, width/2), or
    :class:`PeriodicSides` for a container periodic in x too, with period ``width`` (:attr:`periodic_x`).

    Build the study's with :func:`SlitSilo`, the worked example's with :func:`WedgeHopper`, an inclined
    chute's with :func:`InclinedChute`.
    """

    width: float
    depth: float
    surfaces: tuple = field(default=())
    #: the width of the slit under the plug (d; 0: none), for the code that asks where a drainage leaves
    slit_width: float = 0.0

    def __post_init__(self):
        _check_size(self.width, self.depth, self.slit_width)
        surfaces = tuple(self.surfaces)
        if not surfaces or not isinstance(surfaces[0], (SidePlanes, PeriodicSides)):
            raise InputError("container: its first surface must be the side planes (SidePlanes), or PeriodicSides "
                             "for a container periodic in x")
        if any(isinstance(s, (SidePlanes, PeriodicSides)) for s in surfaces[1:]):
            raise InputError("container: the side planes or PeriodicSides come once, first")
        names = [s.name for s in surfaces]
        if len(set(names)) != len(names):
            raise InputError(f"container: surface names must be unique, got {names}")
        object.__setattr__(self, "surfaces", surfaces)

    @property
    def half_width(self) -> float:
        return 0.5 * self.width

    @property
    def periodic_x(self) -> bool:
        """No side walls: x is periodic with period ``width`` (:class:`PeriodicSides`)."""
        return isinstance(self.surfaces[0], PeriodicSides)

    @property
    def parts(self) -> tuple[str, ...]:
        """The names of the removable parts, in the order of their surfaces."""
        return tuple(dict.fromkeys(s.part for s in self.surfaces if s.part is not None))

    def has_part(self, part: str) -> bool:
        return part in self.parts

    @property
    def has_slit(self) -> bool:
        return self.has_part(SLIT)

    def of_part(self, part: str) -> tuple[Surface, ...]:
        return tuple(s for s in self.surfaces if s.part == part)

    def check_part(self, part: str, what: str) -> None:
        from ..errors import EngineError  # noqa: PLC0415

        if not self.has_part(part):
            raise EngineError(f"{what}: this container has no part {part!r} (its parts: "
                              f"{', '.join(self.parts) or 'none'})")

    @property
    def inclined(self) -> tuple[InclinedWall, ...]:
        return tuple(s for s in self.surfaces if isinstance(s, InclinedWall))

    @property
    def open_above(self) -> float:
        """The height (d) above which only the side walls bound the interior: 0 for a silo, the top of the
        inclined walls' faces inside the side walls for a hopper (a fill's gas starts there)."""
        top = 0.0
        for w in self.inclined:
            top = max(top, _face_top_inside(w, self.half_width))
        return top

    def interior(self, z_lo: float, z_hi: float, margin: float = 0.0) -> Block:
        """The block between the side walls (``margin`` away from them), all of y, from z_lo to z_hi."""
        h = self.half_width - margin
        return Block((-h, 0.0, z_lo), (h, self.depth, z_hi))

    def cross_section(self, z: float) -> float:
        """Width (d) of the interior at height ``z`` >= 0: between the side walls, less the inclined walls."""
        x = np.linspace(-self.half_width, self.half_width, 4001)
        free = ~self.in_solid(x, np.full_like(x, z))
        return float(np.mean(free) * self.width)

    def in_solid(self, x, z) -> np.ndarray:
        """True where (x, z) lies inside one of the inclined walls."""
        x, z = np.asarray(x, float), np.asarray(z, float)
        out = np.zeros(np.broadcast(x, z).shape, bool)
        for w in self.inclined:
            out |= in_polygon(w.polygon(), x, z)
        return out

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """(N,) distance (d) from each point (N, 3) to the nearest side wall or inclined wall, negative
        inside one (beyond a side wall, or in an inclined wall's solid)."""
        x = np.asarray(x, float).reshape(-1, 3)
        if self.periodic_x:  # no side walls
            d = np.full(len(x), np.inf)
        else:
            d = np.minimum(x[:, 0] + self.half_width, self.half_width - x[:, 0])
        for w in self.inclined:
            dist = polygon_distance(w.polygon(), x[:, 0], x[:, 2])
            d = np.minimum(d, np.where(in_polygon(w.polygon(), x[:, 0], x[:, 2]), -dist, dist))
        return d

    def container(self, source: str = "the scenario's walls"):
        """This container as the measurement's and importer's :class:`granel.model.container.Container`:
        the side walls' and the base's planes, and the inclined walls."""
        from .container import Container  # noqa: PLC0415

        h = self.half_width
        if self.periodic_x:
            return Container((None, None, 0.0), (None, None, None), source, {"z lo": source}, walls=self.inclined)
        planes = {"x lo": source, "x hi": source, "z lo": source}
        return Container((-h, None, 0.0), (h, None, None), source, planes, walls=self.inclined)

    def to_dict(self) -> dict:
        return {"width": self.width, "depth": self.depth, "slit_width": self.slit_width,
                "surfaces": [s.to_dict() for s in self.surfaces]}

    @classmethod
    def from_dict(cls, d: dict) -> "Walls":
        return cls(float(d["width"]), float(d["depth"]), tuple(surface_from_dict(s) for s in d["surfaces"]),
                   float(d.get("slit_width", 0.0)))


def SlitSilo(width: float, depth: float, slit_width: float = 0.0) -> Walls:  # noqa: N802 - the study's container
    """The study's quasi-3D silo: flat frictional side walls and base, periodic in y, a slit
    |x| < slit_width/2 in the base whose plug (part :data:`SLIT`) a drainage removes.

    ``slit_width = 0``: a closed, flat base (the pushing flow, or a packing that never drains). Surface
    names are the LAMMPS ids granel has always used (``walls``; ``base`` or ``base_left``,
    ``base_slit``, ``base_right``).
    """
    _check_size(width, depth, slit_width)
    h = 0.5 * width
    surfaces = [SidePlanes(name="walls", lo=-h, hi=h)]
    if slit_width > 0:
        w = 0.5 * slit_width
        surfaces += [BaseBlock(name="base_left", xlo=-_INF, xhi=-w), BaseBlock(name="base_slit", xlo=-w, xhi=w,
                     part=SLIT), BaseBlock(name="base_right", xlo=w, xhi=_INF)]
    else:
        surfaces.append(FlatBase(name="base"))
    return Walls(float(width), float(depth), tuple(surfaces), float(slit_width))


#: d: how far the inclined walls' solids reach behind the side walls (beyond a particle's reach)
_BEHIND = 2.0


def WedgeHopper(width: float, depth: float, slit_width: float = 6.0, angle: float = 30.0) -> Walls:  # noqa: N802
    """A quasi-3D wedge hopper: two inclined walls at ``angle`` degrees from vertical converge on the slit
    |x| < slit_width/2 at z = 0, meeting the vertical side walls x = -width/2, width/2 at
    z = (width - slit_width) / (2 tan(angle)); periodic in y. The slit's plug (part :data:`SLIT`) is a
    block below z = 0 between the walls' lower edges.

    Each inclined wall is a solid parallelogram (a LAMMPS ``prism``) with a horizontal bottom at z = 0 and
    top above the junction, reaching :data:`_BEHIND` d behind the side wall so that a particle inside
    touches only its inclined face (and, at the junction, the side wall too); below z = 0 it ends, so a
    particle that has fallen through the slit is never trapped.
    """
    _check_size(width, depth, slit_width)
    if not (isinstance(angle, (int, float)) and 0 < angle < 90):
        raise InputError(f"WedgeHopper angle: degrees from vertical between 0 and 90, got {angle!r}")
    if not slit_width > 0:
        raise InputError("WedgeHopper slit_width: a hopper needs a slit (> 0 d)")
    h, w = 0.5 * width, 0.5 * slit_width
    t = math.tan(math.radians(angle))
    top = (h - w) / t + _BEHIND  # the face passes x = -h at (h - w) / t and ends _BEHIND d higher
    tilt = top * t
    left = InclinedWall(name="hopper_left", xlo=-h - _BEHIND, xhi=-w, zlo=0.0, zhi=top, tilt=-tilt)
    right = InclinedWall(name="hopper_right", xlo=w, xhi=h + _BEHIND, zlo=0.0, zhi=top, tilt=tilt)
    plug = BaseBlock(name="base_slit", xlo=-w, xhi=w, part=SLIT)
    return Walls(float(width), float(depth), (SidePlanes(name="walls", lo=-h, hi=h), left, right, plug),
                 float(slit_width))


def InclinedChute(width: float, depth: float) -> Walls:  # noqa: N802 - a container, as SlitSilo
    """A chute's container: periodic in x (the flow's direction, period ``width``) and in y (``depth``),
    a flat frictional base at z = 0 (under the rough layer of held particles a chute flow makes,
    :class:`ChuteDrive`). The chute's angle is gravity's tilt, not the container's
    (``Engine.tilt_gravity``)."""
    _check_size(width, depth, 0.0)
    h = 0.5 * width
    return Walls(float(width), float(depth), (PeriodicSides(name="period", lo=-h, hi=h), FlatBase(name="base")))


def _check_size(width, depth, slit_width):
    for name, value in (("width", width), ("depth", depth)):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise InputError(f"container {name}: expected a positive number of d, got {value!r}")
    if not 0 <= slit_width < width:
        raise InputError(f"container slit_width: must be >= 0 and below the width {width}, got {slit_width!r}")


def _face_top_inside(w: InclinedWall, half_width: float) -> float:
    """The height where the wall's inner inclined face reaches a side wall (its top if it never does)."""
    p = w.polygon()
    inner = (p[1], p[2]) if abs(p[1][0]) < abs(p[0][0]) else (p[0], p[3])  # the face nearer the centre
    (x0, z0), (x1, z1) = inner
    target = half_width if x1 > x0 else -half_width
    if x1 == x0:
        return float(z1)
    s = (target - x0) / (x1 - x0)
    return float(z0 + min(max(s, 0.0), 1.0) * (z1 - z0))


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


@dataclass(frozen=True)
class SplitDrive:
    """The linear split-bottom cell's drive (the periodic, linear version of the split-bottom cell: Ries,
    Unger & Wolf, arXiv 0704.2392): a rough layer of the packing's own particles held rigidly, on the
    base (centres below ``rough_layer``) and along each side wall (centres within ``rough_layer`` of it);
    the half with x >= ``split_at`` slides along +y (the periodic axis) at ``speed`` d/tau, the other half
    stays where it is. The side walls' layers move with their halves, so the walls shear nothing but the
    zone above the split.

    :meth:`held` gives the four blocks and their velocities (each held with ``Engine.move``: a zero
    velocity holds a block in place, as LAMMPS's ``fix move linear 0 0 0``; LAMMPS allows one ``fix
    freeze`` only)."""

    width: float
    rough_layer: float = 1.5
    speed: float = 0.5
    split_at: float = 0.0

    def held(self) -> tuple[tuple[Block, tuple[float, float, float]], ...]:
        """(block, velocity) of each held layer: the base's halves first (static, then sliding), then the
        side walls' layers (the left static, the right sliding)."""
        h, r, x0 = 0.5 * self.width, float(self.rough_layer), float(self.split_at)
        still, sliding = (0.0, 0.0, 0.0), (0.0, float(self.speed), 0.0)
        return ((Block(hi=(x0, _INF, r)), still),
                (Block(lo=(x0, -_INF, -_INF), hi=(_INF, _INF, r)), sliding),
                (Block(hi=(-h + r, _INF, _INF)), still),
                (Block(lo=(h - r, -_INF, -_INF)), sliding))


@dataclass(frozen=True)
class ChuteDrive:
    """The inclined chute's drive (Silbert et al., PRE 64, 051302, 2001: a rough base of fixed spheres, x
    and y periodic, gravity tilted): the particles with centres below ``rough_layer`` are frozen, a rough
    base made of the packing's own bottom layer, and gravity is tilted by ``angle`` degrees from -z towards
    +x, so that the layer flows along +x."""

    angle: float
    rough_layer: float = 1.2

    @property
    def rough_base(self) -> Block:
        return Block.below(float(self.rough_layer))

    @property
    def gravity_direction(self) -> tuple[float, float, float]:
        """The unit vector of gravity: (sin angle, 0, -cos angle) (:func:`tilted_gravity`)."""
        return tilted_gravity(self.angle)


def tilted_gravity(angle: float) -> tuple[float, float, float]:
    """The unit vector of gravity tilted ``angle`` degrees from -z towards +x: (sin, 0, -cos); (0, 0, -1)
    untilted. Every engine's tilt (``Engine.tilt_gravity``) is this vector."""
    a = math.radians(float(angle))
    return (math.sin(a), 0.0, -math.cos(a))
