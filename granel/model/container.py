"""Where the container is: the planes of the walls and the base, as opposed to the simulation box.

In LAMMPS and LIGGGHTS the walls are fixes, and the box usually reaches beyond them (a silo's box runs
from z = -4 while its base is at z = 0). Cells aligned with such a box are not aligned with the base,
and the space outside the walls would count as volume the particles could fill. A :class:`Container`
is the axis-aligned region the particles can occupy: on each non-periodic axis a lower and an upper
plane (either may be open). Applied to a frame (:meth:`Container.apply`) it replaces the box's bounds
on those axes, so every later step (cells, packing fraction, tracers, the study) sees the container.

    c = Container.parse("x=-5:5 z=0:")       # walls at x = -5 and 5, the base at z = 0, open above
    frame = c.apply(frame)                   # the box's x and z bounds become the container's
    c.check(frame)                           # refuses a container that cuts through the packing

A run file keeps the container in its metadata (``container``: :meth:`to_dict`), with where it came
from (``source``: given, read from the input script's wall fixes, or inferred from the wall contacts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .frame import Box, Frame
from .surfaces import in_polygon, polygon_distance, surface_from_dict

__all__ = ["Container", "ContainerError", "ContainedRun", "STATIC_SPEED", "CROSSING_ALLOWED", "OUTSIDE_ALLOWED"]

#: d/tau: a particle beyond a plane slower than this is resting there, in the packing (one that falls
#: through a slit, or out of the box, moves faster within a fraction of a d of its fall)
STATIC_SPEED = 0.5
#: how many resting particles beyond a plane (at most; or 0.5 % of the frame's) are taken as rattlers
#: caught at a wall rather than a plane that cuts the packing
CROSSING_ALLOWED = 5
#: a container with more than this share of the first frame's particles wholly outside it, at any
#: speed, is refused (it is not the one they flow in; real dumps: none outside in their first frame,
#: up to 58 % below a draining silo's base in later frames, which are not checked for it)
OUTSIDE_ALLOWED = 0.5


class ContainerError(InputError):
    """A container that does not hold the particles: a plane cuts through the packing."""


def _bound(value) -> float | None:
    if value is None:
        return None
    v = float(value)
    if math.isnan(v):
        raise InputError("container: a plane at NaN; give a number of d or leave the side open")
    return None if math.isinf(v) else v


@dataclass(frozen=True)
class Container:
    """The planes bounding the particles: ``lo[a]`` and ``hi[a]`` on axis a (d; None: open, the box's
    bound stays). ``source`` says where they come from; ``planes`` names each plane's origin."""

    lo: tuple = (None, None, None)
    hi: tuple = (None, None, None)
    source: str = "given"
    planes: dict = field(default_factory=dict)  #: "x lo" -> what put the plane there
    #: walls that are not axis-aligned planes (:class:`granel.model.geometry.InclinedWall`): the cells they
    #: cut hold less space (:func:`granel.measurement.packing.cell_volumes`)
    walls: tuple = ()

    def __post_init__(self):
        lo, hi = tuple(_bound(v) for v in self.lo), tuple(_bound(v) for v in self.hi)
        if len(lo) != 3 or len(hi) != 3:
            raise InputError(f"container: lo and hi need 3 values each (x, y, z), got {self.lo!r} and {self.hi!r}")
        for a in range(3):
            if lo[a] is not None and hi[a] is not None and lo[a] >= hi[a]:
                raise InputError(f"container: on {'xyz'[a]} the lower plane {lo[a]:g} is not below the upper "
                                 f"{hi[a]:g}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "walls", tuple(self.walls))

    @classmethod
    def parse(cls, spec: str, source: str = "given") -> Container:
        """``"x=-5:5 z=0:"``: per axis ``LO:HI`` in d, either side empty for open (also ``,``-separated)."""
        lo, hi = [None] * 3, [None] * 3
        items = [s for s in spec.replace(",", " ").split() if s]
        if not items:
            raise InputError("--container: give the planes as AXIS=LO:HI, e.g. --container 'x=-5:5 z=0:' "
                             "(side walls at x = -5 and 5, the base at z = 0, open above)")
        for item in items:
            axis, eq, bounds = item.partition("=")
            if not eq or axis not in ("x", "y", "z") or ":" not in bounds:
                raise InputError(f"--container {item!r}: expected AXIS=LO:HI with AXIS x, y or z, e.g. x=-5:5 or "
                                 "z=0: (open above)")
            a = "xyz".index(axis)
            parts = bounds.split(":")
            if len(parts) != 2:
                raise InputError(f"--container {item!r}: one colon between the lower and the upper plane")
            try:
                lo[a], hi[a] = (float(p) if p.strip() else None for p in parts)
            except ValueError:
                raise InputError(f"--container {item!r}: the planes must be numbers of d (or empty: open)") from None
        planes = {f"{'xyz'[a]} {side}": source for a in range(3) for side, v in (("lo", lo[a]), ("hi", hi[a]))
                  if v is not None}
        return cls(tuple(lo), tuple(hi), source, planes)

    def to_dict(self) -> dict:
        """The run file's ``container`` record (``walls`` only where there are any: an older granel's
        records, without it, read back the same)."""
        d = {"lo": list(self.lo), "hi": list(self.hi), "source": self.source, "planes": dict(self.planes)}
        if self.walls:
            d["walls"] = [w.to_dict() for w in self.walls]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Container:
        return cls(tuple(d["lo"]), tuple(d["hi"]), d.get("source", "given"), dict(d.get("planes", {})),
                   tuple(surface_from_dict(w) for w in d.get("walls", ())))

    @classmethod
    def stored(cls, run) -> Container | None:
        """The container a run file keeps in its metadata (an imported run's, or a simulated hopper's), or None."""
        d = (getattr(run, "metadata", None) or {}).get("container")
        return cls.from_dict(d) if d else None

    def in_walls(self, x: np.ndarray, margin=0.0) -> np.ndarray:
        """(N,) True where a point (N, 3) lies inside one of :attr:`walls` by more than ``margin`` (d, or
        one per point): a particle wholly inside an inclined wall's solid."""
        x = np.asarray(x, float).reshape(-1, 3)
        out = np.zeros(len(x), bool)
        for w in self.walls:
            p = w.polygon()
            out |= in_polygon(p, x[:, 0], x[:, 2]) & (polygon_distance(p, x[:, 0], x[:, 2]) > margin)
        return out

    def __str__(self) -> str:
        return self.spec + "".join(f" + {w.kind} {w.name}" for w in self.walls)

    @property
    def spec(self) -> str:
        """The ``--container`` text that gives this container's planes again (the inclined walls have none)."""
        parts = []
        for a in range(3):
            if self.lo[a] is None and self.hi[a] is None:
                continue
            lo = "" if self.lo[a] is None else f"{self.lo[a]:g}"
            hi = "" if self.hi[a] is None else f"{self.hi[a]:g}"
            parts.append(f"{'xyz'[a]}={lo}:{hi}")
        return " ".join(parts) or "(open on every axis: the box)"

    def box(self, box: Box) -> Box:
        """``box`` with its bounds on the non-periodic axes replaced by this container's planes (a
        periodic axis keeps its period: a plane there is refused)."""
        lo, hi = np.array(box.lo, float), np.array(box.hi, float)
        for a in range(3):
            if self.lo[a] is None and self.hi[a] is None:
                continue
            if box.periodic[a]:
                raise InputError(f"container: the box is periodic along {'xyz'[a]}, so there is no wall to put there; "
                                 f"leave {'xyz'[a]} out of the container")
            if self.lo[a] is not None:
                lo[a] = self.lo[a]
            if self.hi[a] is not None:
                hi[a] = self.hi[a]
            if lo[a] >= hi[a]:
                raise InputError(f"container: on {'xyz'[a]} the planes leave no space within the box "
                                 f"({lo[a]:g} to {hi[a]:g}; the box runs {box.lo[a]:g} to {box.hi[a]:g})")
        return Box(lo, hi, box.periodic)

    def apply(self, frame: Frame) -> Frame:
        """The frame with :meth:`box` as its box (particles, contacts and ids unchanged)."""
        return frame.with_box(self.box(frame.box))

    def crossing(self, frame: Frame) -> list[tuple[str, int, int]]:
        """The planes that cut through the packing in ``frame``: (plane, resting particles beyond it by
        more than their radius, all particles beyond it). A particle beyond a plane and slower than
        :data:`STATIC_SPEED` rests there; a few such (:data:`CROSSING_ALLOWED`, or 0.5 % of the
        particles) are taken as rattlers, more as a plane inside the packing."""
        speed = np.linalg.norm(frame.v, axis=1)
        out = []
        allowed = max(CROSSING_ALLOWED, int(0.005 * len(frame)))
        for a in range(3):
            for side, value in (("lo", self.lo[a]), ("hi", self.hi[a])):
                if value is None:
                    continue
                beyond = (frame.x[:, a] < value - frame.radius) if side == "lo" else (frame.x[:, a] > value + frame.radius)
                resting = int(np.count_nonzero(beyond & (speed < STATIC_SPEED)))
                if resting > allowed:
                    out.append((f"{'xyz'[a]} = {value:g} ({side})", resting, int(np.count_nonzero(beyond))))
        return out

    def outside(self, frame: Frame) -> tuple[int, list[str]]:
        """The particles wholly outside the container in ``frame`` (beyond one of its planes by more
        than their radius), at any speed, and the planes with particles beyond them."""
        out = np.zeros(len(frame), bool)
        planes = []
        for a in range(3):
            for side, value in (("lo", self.lo[a]), ("hi", self.hi[a])):
                if value is None:
                    continue
                beyond = (frame.x[:, a] < value - frame.radius) if side == "lo" else (frame.x[:, a] > value + frame.radius)
                if beyond.any():
                    planes.append(f"{'xyz'[a]} = {value:g} ({side}): {int(np.count_nonzero(beyond))}")
                out |= beyond
        walled = self.in_walls(frame.x, frame.radius)
        if walled.any():
            planes.append(f"the inclined walls: {int(np.count_nonzero(walled))}")
        out |= walled
        return int(np.count_nonzero(out)), planes

    def check(self, frame: Frame, where: str = "", outside: bool = True) -> None:
        """Refuse (:class:`ContainerError`) a container one of whose planes cuts through the packing, or,
        with ``outside`` (for the frame that chose the container: a draining silo's later frames may
        hold most of their particles below the base, on their way out), one that leaves out most of the
        particles (:data:`OUTSIDE_ALLOWED`, whatever their speed: a moving block rests nowhere)."""
        left, planes = self.outside(frame)
        if outside and len(frame) and left > OUTSIDE_ALLOWED * len(frame):
            raise ContainerError(
                f"{where + ': ' if where else ''}the container {self} ({self.source}) leaves out {left} of the "
                f"{len(frame)} particles (more than {OUTSIDE_ALLOWED:.0%}, at any speed; beyond {'; '.join(planes)}): "
                "it is not the container they are in. Give the planes the walls and base are at (--container "
                "'x=LO:HI z=BASE:'), or leave the side open")
        bad = self.crossing(frame)
        if bad:
            plane, resting, total = bad[0]
            source = self.planes.get(f"{plane[0]} {'lo' if '(lo)' in plane else 'hi'}", self.source)
            raise ContainerError(
                f"{where + ': ' if where else ''}the container's plane {plane} (from {source}) cuts through the "
                f"packing: {resting} particles rest beyond it (slower than {STATIC_SPEED:g} d/tau; {total} in all, "
                f"of {len(frame)}). Give the planes the walls and base are at (--container 'x=LO:HI z=BASE:'), "
                "or leave the side open")


class ContainedRun:
    """A run (or any sequence of Frames) seen through a container: every frame it gives has the
    container's planes as its box (:meth:`Container.apply`), its metadata the container
    (``container``), as a run imported with it would. Closing it closes the run."""

    def __init__(self, run, container: Container):
        self._run, self.container = run, container

    def __len__(self) -> int:
        return len(self._run)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self.container.apply(f) for f in self._run[k]]
        return self.container.apply(self._run[k])

    def __iter__(self):
        for frame in self._run:
            yield self.container.apply(frame)

    def __getattr__(self, name):  # times, particle_counts, path, index_digest...: the run's
        return getattr(self._run, name)

    @property
    def metadata(self) -> dict:
        return {**getattr(self._run, "metadata", {}), "container": self.container.to_dict()}

    def close(self) -> None:
        if hasattr(self._run, "close"):
            self._run.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
