"""What the frames of an imported run must satisfy as a granular run does (docs/import.md, "What granel
checks in the data"): every wall contact point on its sphere's surface (:func:`check_wall_points`), and,
across snapshots (:class:`DataChecks`), normal forces that push the pairs apart (else swapped atom columns)
and displacements that fit the velocities (else renumbered ids). Each refusal is a
:class:`~granel.files.importers.snapshot.DumpError` naming the snapshot."""

from __future__ import annotations

import numpy as np

from ...model.frame import Box, Frame
from ..lammps_convert import SAFETY
from .snapshot import DumpError

__all__ = ["DataChecks", "ATTRACTIVE_SHARE", "ATTRACTIVE_ROWS", "WALL_OVERLAP", "JUMP_SHARE", "JUMP_COUNT", "JUMP_FLOOR",
           "GRAVITY", "check_wall_points"]

#: a contact snapshot (counted over the snapshots so far) with more than this share of its normal forces
#: pulling the pairs together is refused as swapped atom columns (real dumps: at most 3.6 %)
ATTRACTIVE_SHARE = 0.5
#: ... once that many attractive rows are in (a pour's first snapshots hold one or two contacts)
ATTRACTIVE_ROWS = 10
#: a wall contact point deeper inside its sphere than this fraction of the radius is not a contact
#: (real dumps: 1.4 % at most, in a pour's impacts)
WALL_OVERLAP = 0.5
#: a snapshot in which more than this share of the particles moved further than their velocities
#: allow since the snapshot before is refused as renumbered ids (and at least :data:`JUMP_COUNT`)
JUMP_SHARE = 0.05
JUMP_COUNT = 3
#: radii: what any particle may move between two snapshots, whatever its velocities
JUMP_FLOOR = 0.2
#: gravity in the dump's units (d/tau^2 for granel's runs and LAMMPS's lj units)
GRAVITY = 1.0


def check_wall_points(walls: dict, ids, x, radius, box: Box, where: str, rounding: dict,
                      position_error: float) -> None:
    """Refuse wall contacts whose points do not lie on their sphere's surface.

    A wall fix's contact point (``f_ID[5..7]``) is the point of the wall the sphere touches: at R - delta
    from its centre, delta its overlap with the wall. Allowed: from (1 - :data:`WALL_OVERLAP`) R to R,
    widened by the rounding of the printed point, centre and radius (times the checks' safety factor).
    A point outside is another atom's or another snapshot's (a ``--walls`` dump of another run, columns
    of another fix).

    Parameters
    ----------
    walls : dict
        Fix id -> (N, 8) ``contacts`` array in the rows of ``ids``.
    ids, x, radius : ndarray
        The particles: ids, positions wrapped into ``box``, radii.
    box : Box
        The box; contact points are compared with the centres through the nearest periodic image.
    where : str
        The snapshot, for the message.
    rounding : dict
        Fix id -> (the rounding of its printed points in d, the relative rounding of its numbers).
    position_error : float
        The rounding of the printed centres (d).
    """
    for fix, arr in walls.items():
        rows = np.flatnonzero(arr[:, 0] > 0.5)
        if rows.size == 0:
            continue
        R = radius[rows]
        dist = np.linalg.norm(box.minimum_image(arr[rows, 4:7] - x[rows]), axis=1)
        point_error, rel = rounding.get(fix, (0.0, 0.0))
        slack = SAFETY * (point_error + position_error + rel * R) + 1e-9 * R
        high = R + slack
        low = R * (1.0 - WALL_OVERLAP) - slack
        bad = np.flatnonzero((dist > high) | (dist < low))
        if bad.size:
            k = int(bad[np.argmax(np.abs(dist[bad] - R[bad]))])
            row = int(rows[k])
            raise DumpError(
                f"{where}: {bad.size} of the {rows.size} wall contacts of fix {fix} do not lie on their sphere's "
                f"surface: atom {int(ids[row])}'s contact point ({', '.join(f'{v:g}' for v in arr[row, 4:7])}) "
                f"is {dist[k]:.4g} d from its centre, radius {R[k]:g} (allowed {low[k]:.4g} to {high[k]:.6g} d "
                f"at the printed precision); columns f_{fix}[5..7] are not this fix's contact points of these "
                "atoms: a --walls dump of another snapshot or run, or another fix's columns")


class DataChecks:
    """What a stream of frames must satisfy across snapshots, and the state it needs from those before.

    * **Normal forces push pairs apart** (:meth:`contact_signs`): a granular pair style's normal force on
      atom 1 points along x_1 - x_2, but for damping, which pulls a separating pair slightly together
      (PHYSICS.md). Counted over the snapshots so far, more than :data:`ATTRACTIVE_SHARE` of the normal
      forces pulling (once :data:`ATTRACTIVE_ROWS` do) is refused: the atom columns are swapped.
    * **Displacements fit the velocities** (:meth:`displacements`): a particle found in two snapshots
      T apart moved at most 2 T (max(|v0|, |v1|) + g T) (twice what the faster of its velocities at the
      two ends and gravity over T carry it) plus :data:`JUMP_FLOOR` radii plus twice the positions'
      rounding; along a periodic axis through the nearest image (not checked where the bound reaches
      half the period). More than :data:`JUMP_SHARE` of the particles beyond (and
      :data:`JUMP_COUNT`) is refused: the ids were renumbered.

    ``position_error`` (d) is the rounding of the positions as printed (the reader sets it per snapshot;
    None: six digits of the box's largest coordinate, LAMMPS's and LIGGGHTS's ``%g``). ``pair_columns``:
    the columns patom1 and patom2 were read from, named in the message.
    """

    def __init__(self):
        self.rows = 0
        self.attractive = 0
        self.previous: tuple[Frame, str] | None = None
        self.position_error: float | None = None
        self.pair_columns: tuple[str, str] | None = None

    def after(self, frame: Frame, where: str) -> None:
        """Check ``frame`` (at ``where``) against the frames before; keep it for the next only if it passes."""
        self.displacements(frame, where)
        counts = self.contact_signs(frame, where)
        self.rows, self.attractive = counts
        self.previous = (frame, where)

    def contact_signs(self, frame: Frame, where: str) -> tuple[int, int]:
        """The normal forces' count so far (rows with a normal force, of them attractive), with those of
        ``frame``; refuse (:class:`DumpError`) when most pull the pairs together."""
        c = frame.contacts
        pair = np.flatnonzero(c.j >= 0)
        if pair.size == 0:
            return self.rows, self.attractive
        d = frame.box.minimum_image(frame.x[c.i[pair]] - frame.x[c.j[pair]])
        along = np.einsum("ij,ij->i", c.force[pair], d)
        pulling = np.flatnonzero(along < 0)
        rows = self.rows + int(np.count_nonzero(along))
        attractive = self.attractive + pulling.size
        if attractive >= ATTRACTIVE_ROWS and attractive > ATTRACTIVE_SHARE * rows:
            examples = ", ".join(f"{int(k)} (atoms {int(frame.ids[c.i[pair[k]]])}, {int(frame.ids[c.j[pair[k]]])})"
                                 for k in pulling[:3])
            if self.pair_columns is not None:
                one, two = self.pair_columns
                fix = (f"patom1 is read from {one} and patom2 from {two}: swap them (--columns patom1={two} "
                       f"patom2={one}, or compute property/local patom1 patom2 in that order)")
            else:
                fix = "swap the two atom columns of the contact dump"
            raise DumpError(
                f"{where}: {attractive} of {rows} contact normal forces are attractive (they pull atom 1 towards "
                f"atom 2, against x_1 - x_2; this snapshot's rows {examples}, ...): a granular pair style pushes "
                f"touching spheres apart, and its damping pulls only a few separating pairs (at most "
                f"{ATTRACTIVE_SHARE:.0%} allowed), so the atom columns are likely swapped: {fix}")
        return rows, attractive

    def displacements(self, frame: Frame, where: str) -> None:
        """Refuse (:class:`DumpError`) ``frame`` when many particles moved further since the snapshot
        before than their velocities allow (ids renumbered between them)."""
        if self.previous is None:
            return
        before, before_where = self.previous
        common, a, b = np.intersect1d(before.ids, frame.ids, return_indices=True)
        if common.size == 0:
            return
        T = abs(float(frame.time) - float(before.time))
        box = frame.box
        error = self.position_error
        if error is None:
            error = 5e-6 * float(np.linalg.norm(np.maximum(np.abs(box.lo), np.abs(box.hi))))
        speed = np.maximum(np.linalg.norm(before.v[a], axis=1), np.linalg.norm(frame.v[b], axis=1))
        bound = 2.0 * T * (speed + GRAVITY * T) + JUMP_FLOOR * frame.radius[b] + 2.0 * SAFETY * error
        dx = frame.x[b] - before.x[a]
        for axis in np.flatnonzero(box.periodic):
            L = float(box.hi[axis] - box.lo[axis])
            dx[:, axis] -= L * np.round(dx[:, axis] / L)
            dx[bound >= 0.5 * L, axis] = 0.0  # it may have gone round: this axis tells nothing
        moved = np.linalg.norm(dx, axis=1)
        jumped = np.flatnonzero(moved > bound)
        if jumped.size >= JUMP_COUNT and jumped.size > JUMP_SHARE * common.size:
            k = int(jumped[np.argmax(moved[jumped] / bound[jumped])])
            raise DumpError(
                f"{where}: {jumped.size} of {common.size} particles moved further since the snapshot before "
                f"({before_where}) than their velocities allow (id {int(common[k])}: {moved[k]:.3g} d in "
                f"{T:.3g} time units, its speed at most {speed[k]:.3g} at either end, so at most {bound[k]:.3g} d): "
                "the atom ids were renumbered between these snapshots (LAMMPS reset_atoms id, or the dumps of "
                "two runs), and granel follows particles by id; import the snapshots before and after the "
                "renumbering as two runs, or dump a run that keeps its ids")
