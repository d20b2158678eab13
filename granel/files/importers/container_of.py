"""Finding an imported run's container: from the planes of its input script's walls, or from where its
wall contacts lie (:class:`granel.model.container.Container`).

Both give candidate planes on each non-periodic axis; the particles tell which are the container's. On
the lower side of an axis the container's plane is the highest candidate at or below the particles that
rest there (slower than :data:`granel.model.container.STATIC_SPEED`: a particle falling through a slit
or out of the box is not in the packing), on the upper side the lowest at or above them; a side
without such a candidate stays open (the box's bound).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ...errors import InputError
from ...model.container import STATIC_SPEED, Container
from ...model.frame import Frame

__all__ = ["container_from_planes", "container_from_contacts", "wall_contact_planes", "resolve_container", "TOUCH",
           "PLANE_SHARE", "PLANE_AGREE", "plane_disagreements", "check_planes_against_contacts"]

#: d: how far a resting particle's surface may reach past a wall it presses on (its overlap, which is
#: below 1e-2 d for the study's stiffness) for the wall still to count as below it
TOUCH = 0.05
#: a coordinate shared (to 1e-3 d) by at least this fraction of the wall contacts (and by 5 or more) is
#: a plane of the walls
PLANE_SHARE = 0.02
#: d: a container's plane and a plane of the wall contacts this close (plus 1e-5 of the coordinate: six
#: printed digits) are the same wall
PLANE_AGREE = 0.01


def _extent(frame: Frame, axis: int) -> tuple[float, float] | None:
    """Lowest and highest surface point along ``axis`` of the particles resting in ``frame`` (all of
    them where none rests)."""
    if len(frame) == 0:
        return None
    resting = np.linalg.norm(frame.v, axis=1) < STATIC_SPEED
    keep = resting if resting.any() else np.ones(len(frame), bool)
    x, r = frame.x[keep, axis], frame.radius[keep]
    return float(np.min(x - r)), float(np.max(x + r))


def _all_at(candidates, value) -> str:
    """What put a plane at ``value``: every candidate there, once each."""
    return "; ".join(dict.fromkeys(w for v, w in candidates if v == value))


def container_from_planes(planes: dict, frame: Frame, source: str) -> Container:
    """The container the candidate ``planes`` ((axis, "lo" | "hi" | "any") -> [(position, what)], as
    :meth:`granel.files.importers.lammps_script.Script.container_planes` gives them) make around the
    particles of ``frame``."""
    lo, hi, named = [None] * 3, [None] * 3, {}
    for axis in range(3):
        if frame.box.periodic[axis]:
            continue
        extent = _extent(frame, axis)
        if extent is None:
            continue
        low, high = extent
        below = [(v, w) for side in ("lo", "any") for v, w in planes.get((axis, side), []) if v <= low + TOUCH]
        above = [(v, w) for side in ("hi", "any") for v, w in planes.get((axis, side), []) if v >= high - TOUCH]
        if below:
            v = max(v for v, _ in below)
            if v > frame.box.lo[axis]:
                lo[axis], named[f"{'xyz'[axis]} lo"] = v, _all_at(below, v)
        if above:
            v = min(v for v, _ in above)
            if v < frame.box.hi[axis]:
                hi[axis], named[f"{'xyz'[axis]} hi"] = v, _all_at(above, v)
    return Container(tuple(lo), tuple(hi), source, named)


def wall_contact_planes(frames: Sequence[Frame]) -> dict:
    """Candidate planes where the wall contacts of ``frames`` lie: each coordinate (rounded to 1e-3 d)
    that :data:`PLANE_SHARE` of the contact points share, (axis, "any") -> [(position, what)]."""
    points = [f.contacts.point[f.contacts.j < 0] for f in frames if len(f.contacts)]
    points = np.concatenate(points) if points else np.zeros((0, 3))
    out = {}
    for axis in range(3):
        if len(points) == 0:
            break
        values, counts = np.unique(np.round(points[:, axis], 3), return_counts=True)
        share = counts >= max(5, PLANE_SHARE * len(points))
        out[(axis, "any")] = [(float(v), f"{int(c)} of {len(points)} wall contacts at {'xyz'[axis]} = {v:g}")
                              for v, c in zip(values[share], counts[share])]
    return out


def container_from_contacts(frames: Sequence[Frame]) -> Container:
    """The container the wall contacts of ``frames`` show (their planes, :func:`wall_contact_planes`),
    around the particles of the first frame; open on a side where the contacts show no plane."""
    n = sum(int(np.count_nonzero(f.contacts.j < 0)) for f in frames)
    return container_from_planes(wall_contact_planes(frames), frames[0],
                                 f"inferred from {n} wall contacts in {len(frames)} frames")


def plane_disagreements(planes: dict, frames: Sequence[Frame]) -> list[str]:
    """Where the container the candidate ``planes`` make (:func:`container_from_planes` around the
    particles of ``frames[0]``) puts a plane on a side where the wall contacts of ``frames`` lie on
    other planes (:func:`wall_contact_planes`, beyond the resting particles on that side) and none on
    it: one line per such side, naming both."""
    if not frames:
        return []
    container = container_from_planes(planes, frames[0], "candidate planes")
    contact = wall_contact_planes(frames)
    out = []
    for axis in range(3):
        extent = _extent(frames[0], axis)
        if extent is None:
            continue
        low, high = extent
        for side, value in (("lo", container.lo[axis]), ("hi", container.hi[axis])):
            if value is None:
                continue
            there = [(v, w) for v, w in contact.get((axis, "any"), [])
                     if (v <= low + TOUCH if side == "lo" else v >= high - TOUCH)]
            if not there or any(abs(v - value) <= PLANE_AGREE + 1e-5 * abs(value) for v, _ in there):
                continue
            name = "xyz"[axis]
            out.append(f"the {name} {side} plane at {name} = {value:g} "
                       f"({container.planes.get(f'{name} {side}', 'the script')}) holds no wall contact, while "
                       + "; ".join(w for _, w in there))
    return out


def check_planes_against_contacts(planes: dict, frames: Sequence[Frame], source: str = "the input script") -> None:
    """Refuse (:class:`~granel.errors.InputError`, one line) candidate ``planes`` ((axis, side) ->
    [(position, what)], as the script reader gives them) whose container disagrees with where the wall
    contacts of ``frames`` lie (:func:`plane_disagreements`), naming both and the container the
    contacts show."""
    bad = plane_disagreements(planes, frames)
    if bad:
        shown = container_from_contacts(frames)
        raise InputError(
            f"{source}: its walls disagree with the dumps' wall contacts in the first {len(frames)} frames: "
            + "; ".join(bad) + f". The script is not the one that wrote the dumps, or granel misread it: give "
            f"the container (--container '{shown.spec}', where the contacts lie) or the script that ran")


def resolve_container(spec: str | None, run, frames=None) -> Container | None:
    """``--container``: None, the planes it gives (:meth:`Container.parse`), or ``infer``
    (:func:`container_from_contacts` on the first 10 of ``frames``, default the run's). None gives the
    run's own container where it has inclined walls (a hopper's: the cells they cut hold less space,
    which the frames' boxes do not show), else None (the frames' boxes)."""
    if spec is None:
        stored = Container.stored(run)
        return stored if stored is not None and stored.walls else None
    if spec.strip() == "infer":
        chosen = list(range(len(run)) if frames is None else frames)[:10]
        return container_from_contacts([run[int(k)] for k in chosen])
    return Container.parse(spec, source="--container")


def inclined_walls(script) -> list:
    """The container's inclined walls in a LAMMPS script
    (:class:`granel.files.importers.lammps_script.Script`): each wall fix on a fixed ``region prism ...
    side out`` tilted in xz only (``xy`` = ``yz`` = 0), as a :class:`granel.model.geometry.InclinedWall`
    named after its region (a wedge hopper's; the script's ``container_planes`` names them among the
    other walls)."""
    regions = script.dumped_runs()[-1].regions
    out = []
    for c in script.wall_fixes().values():
        w = list(c.words)
        if c.words[3] == "wall/gran" or "region" not in w[4:] or w.index("region", 4) + 1 >= len(w):
            continue
        rid = w[w.index("region", 4) + 1]
        wall = _prism_wall(rid, regions.get(rid))
        if wall is not None:
            out.append(wall)
    return out


def _prism_wall(rid: str, region):
    """The :class:`granel.model.geometry.InclinedWall` a fixed ``prism`` region with ``side out`` and only
    an xz tilt is (box units), or None."""
    from ...model.geometry import InclinedWall  # noqa: PLC0415
    from .lammps_expression import evaluate  # noqa: PLC0415

    if region is None or region.style != "prism" or not region.side_out or region.moving or region.scale is None:
        return None
    values = [evaluate(v) if isinstance(v, str) else v for v in region.args[:9]]
    if len(values) < 9 or any(v is None or not math.isfinite(v) for v in values[:2] + values[4:]) or values[6] \
            or values[8]:
        return None
    sx, _, sz = region.scale
    return InclinedWall(name=rid, xlo=values[0] * sx, xhi=values[1] * sx, zlo=values[4] * sz, zhi=values[5] * sz,
                        tilt=values[7] * sx)
