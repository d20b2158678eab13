"""Snapshots of a running, in-process LAMMPS simulation as :class:`granel.Frame`.

The conversion happens at the boundary: every array is copied out of LAMMPS
(here) and handed to the pure-numpy :func:`~granel.simulation.engines.lammps_convert.build_frame`,
so nothing downstream depends on LAMMPS or on its memory staying alive.


What LAMMPS must provide
------------------------
Particle-particle contacts come from two local computes that loop over the
same neighbour list, row for row (the helper :func:`define_contact_computes`
issues both)::

    compute gpair     all pair/local p1 p2 p3 fx fy fz dist cutoff radius
    compute gpair_ids all property/local patom1 patom2 cutoff radius

* For ``pair_style gran/*`` the columns of ``compute pair/local`` are:
  ``fx fy fz`` the *normal* force on atom 1 (elastic plus damping),
  ``p1 p2 p3`` the *tangential* force on atom 1 (after the Coulomb limit),
  ``dist`` the centre distance.  The full contact force on atom 1 is
  ``(fx, fy, fz) + (p1, p2, p3)``; on atom 2 it is the opposite.
* ``compute pair/local`` cannot report which atoms a row belongs to;
  ``compute property/local patom1 patom2`` does (atom ids).  With the same
  ``cutoff radius`` it walks the same half neighbour list with the same
  filter, so its rows match.  The match is verified on every call: the
  distance of the two atoms (minimum image) must equal ``dist``, the normal
  force must lie along the line of centres and the tangential force across
  it; otherwise :class:`LammpsFrameError` is raised.
* ``cutoff radius`` keeps touching pairs only (``r < R_i + R_j``); without it
  pairs within the neighbour cut-off come as zero rows.
* The compute re-evaluates the forces at output time with the end-of-step
  positions and *full-step* velocities and the stored shear history, which it
  does not change (the forces applied in the step used half-step velocities).
  The two differ by O(dt) in the damping terms: negligible in a static packing,
  a small, known error in a fast flow (see docs/lammps.md).

Wall contacts come from the per-atom array of each ``fix wall/gran`` given the
``contacts`` keyword, e.g. ::

    fix base all wall/gran granular hooke 2e5 50 tangential linear_history
        57142.857 1 0.5 damping mass_velocity zplane 0 NULL contacts

Its columns (LAMMPS 22Jul2025, src/GRANULAR/fix_wall_gran.cpp; re-zeroed at
every ``post_force``) are

====  ========================================================================
 1    1.0 if the particle touches this wall in this step, else 0.0
 2-4  force exerted *by the wall on the particle* (normal + tangential), the
      same vector that is added to the particle's ``f``
 5-7  contact point: the foot of the perpendicular from the particle's centre
      on the wall plane (x - d, with d the signed distance to the wall)
 8    radius of the particle
====  ========================================================================

For an ``xplane lo hi`` (or y/z) pair of planes only the nearer plane acts, so
one fix yields at most one contact per particle.  Each becomes a contact with
``j = -1``, ``force`` the force on the particle and ``point`` the wall point.
The wall forces of a fix are those applied during the last step (half-step
velocities), not re-evaluated.

Region walls (``fix wall/gran/region``)
---------------------------------------
A base that opens (a slit in a silo floor) is built from pieces, each a block
region with ``side out`` and its own ``fix wall/gran/region``, so that the
slit opens by ``unfix`` of its piece::

    region baseL block INF -3 INF INF INF 0 side out units box
    fix baseL all wall/gran/region granular hooke 2e5 50 tangential
        linear_history 57142.857 1 0.5 damping mass_velocity region baseL contacts

These fixes fill the same 8-column per-atom array
(src/GRANULAR/fix_wall_gran_region.cpp): flag, force on the particle, contact
point ``x - dx`` with ``dx`` the vector from the region's nearest surface point
to the centre, radius.  They are read exactly like plane walls, and found by
:func:`wall_gran_fix_ids` along with them; a fix that has been ``unfix``-ed
no longer exists and contributes nothing.

**Limitation: one stored contact per particle per fix.**  The fix computes
every contact a particle has with its region (``region->surface()`` may return
several, e.g. two faces of a concave corner) and applies all their forces to
``f``, but it writes each one into the same row of the array, so only the
*last* survives.  Whether that can happen depends on the region:

* the exterior of a block (``side out``) yields at most one contact
  (RegBlock::surface_exterior returns the single nearest surface point, which
  may lie on an edge; tmax = 1): nothing is lost.  A particle at the slit's
  edge touches the edge line, one contact;
* the interior of a block (``side in``: tmax = 3; a particle in a corner
  touches two or three faces) loses all but one (checked in
  tests/test_region_walls.py); other styles (cylinders, cones, ``union``,
  ``intersect``) may report several too: look up their ``tmax`` before
  relying on their arrays.

The array cannot tell, so the converter cannot detect the loss by itself.
Give each such surface its own fix (one convex ``side out`` piece per fix),
or check with :func:`wall_force_residual`: LAMMPS's per-atom ``f`` minus the
frame's contact forces and gravity, which is round-off plus the O(dt)
difference between pair forces applied in the step and re-evaluated by
``compute pair/local`` unless a contact is missing (then it is of the order of
that contact's force).

Seams of a pieced base: where two pieces meet (x = -3 above, with the slit
piece still in place) a particle within about sqrt(2 R delta) of the seam
touches the face of one piece *and* the edge of the other: two contacts from
two fixes, both applied by LAMMPS and both in the frame.  The edge contact
adds a small horizontal force; it is what LAMMPS simulates, not an artefact
of the conversion.

Single MPI rank: :func:`frame_from_lammps` reads the calling process's local
atoms and compute rows, so with more ranks it raises
:class:`~granel.simulation.engines.lammps_convert.LammpsFrameError` instead of returning
a partial frame; :func:`snapshot_via_dumps` gathers a frame on rank 0 from
dump files that LAMMPS writes collectively.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from ...model.frame import Box, Frame
from ...files.lammps_convert import LammpsFrameError, build_frame
from .lammps_input import CONTACT_COLUMNS, contact_compute_commands

__all__ = [
    "WALL_GRAN_STYLES",
    "define_contact_computes",
    "frame_from_lammps",
    "snapshot_via_dumps",
    "wall_force_residual",
    "wall_gran_fix_ids",
    "wall_gran_fixes",
]


def define_contact_computes(lmp, pair_compute: str = "gpair", group: str = "all") -> None:
    """Issue :func:`contact_compute_commands` on ``lmp``.

    Define them before the last ``run`` preceding the snapshot (they request
    an occasional neighbour list at initialisation).
    """
    for cmd in contact_compute_commands(pair_compute, group):
        lmp.command(cmd)


_INFO_FIX = re.compile(r"^Fix\[\s*\d+\]:\s*(\S+?),\s*style\s*=\s*(\S+?),")

#: Fix styles whose ``contacts`` per-atom array :func:`frame_from_lammps` reads
#: (accelerator suffixes such as ``/omp`` or ``/kk`` are accepted too).
WALL_GRAN_STYLES = ("wall/gran", "wall/gran/region")


def _is_wall_gran_style(style: str) -> bool:
    base = re.sub(r"/(omp|kk|kk/host|kk/device|gpu|intel|opt)$", "", style)
    return base in WALL_GRAN_STYLES


def wall_gran_fixes(lmp) -> dict[str, str]:
    """``{fix ID: style}`` of every ``fix wall/gran`` and ``fix wall/gran/region`` of ``lmp``.

    In definition order (read from ``info fixes``).
    """
    fd, path = tempfile.mkstemp(prefix="granel_info_", suffix=".txt")
    os.close(fd)
    try:
        lmp.command(f"info fixes out overwrite {path}")
        with open(path) as fh:
            lines = fh.read().splitlines()
    finally:
        os.unlink(path)
    fixes = {}
    for line in lines:
        m = _INFO_FIX.match(line.strip())
        if not m:
            continue
        fid, style = m.groups()
        if _is_wall_gran_style(style):
            fixes[fid] = style
    return fixes


def wall_gran_fix_ids(lmp) -> list[str]:
    """IDs of all ``fix wall/gran`` and ``fix wall/gran/region`` of ``lmp``, in definition order."""
    return list(wall_gran_fixes(lmp))


# ---------------------------------------------------------------------------
# the conversion


def _nlocal_rows(arr, n: int, name: str) -> np.ndarray:
    if arr is None:
        raise LammpsFrameError(f"LAMMPS has no per-atom property {name!r} (atom_style sphere provides it)")
    return np.array(arr[:n], copy=True)


def _local_array(lmp, cid: str, ncols: int, what: str, pair_compute: str) -> np.ndarray:
    from lammps import LMP_SIZE_COLS, LMP_STYLE_LOCAL, LMP_TYPE_ARRAY  # noqa: PLC0415

    if not lmp.has_id("compute", cid):
        cmds = "\n  ".join(contact_compute_commands(pair_compute))
        raise LammpsFrameError(
            f"LAMMPS has no compute {cid!r}; define the contact computes before the last run:\n  {cmds}"
        )
    # The array must be requested first: that is what invokes a local compute
    # this step; asking for its size first reports the rows of an older call.
    arr = lmp.numpy.extract_compute(cid, LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    have = lmp.extract_compute(cid, LMP_STYLE_LOCAL, LMP_SIZE_COLS)
    if have != ncols:
        want = " ".join(CONTACT_COLUMNS) if what == "pair" else "patom1 patom2"
        raise LammpsFrameError(f"compute {cid} has {have} columns; granel needs exactly: {want}")
    if arr is None:  # no rows (the numpy wrapper returns None for an empty array)
        return np.zeros((0, ncols))
    return np.array(arr, dtype=np.float64, copy=True).reshape(-1, ncols)


def _particle_arrays(lmp, n: int):
    """(ids, x, v, omega, radius, mass) of the ``n`` local atoms, copied (per-type masses where LAMMPS keeps
    no per-atom ones)."""
    ex = lmp.numpy.extract_atom  # arrays of nmax rows: the first nlocal are the atoms
    ids = _nlocal_rows(ex("id"), n, "id").astype(np.int64).reshape(n)
    x = _nlocal_rows(ex("x"), n, "x").reshape(n, 3)
    v = _nlocal_rows(ex("v"), n, "v").reshape(n, 3)
    om = ex("omega")
    omega = np.zeros((n, 3)) if om is None else np.array(om[:n], copy=True).reshape(n, 3)
    radius = _nlocal_rows(ex("radius"), n, "radius").reshape(n)
    rm = ex("rmass")
    if rm is not None and lmp.extract_setting("rmass_flag"):
        mass = np.array(rm[:n], copy=True).reshape(n)
    else:  # per-type masses
        types = _nlocal_rows(ex("type"), n, "type").reshape(n)
        mtype = np.asarray(ex("mass")).reshape(-1)
        mass = mtype[types]
    return ids, x, v, omega, radius, mass


def _wall_arrays(lmp, wall_fixes, n: int) -> dict:
    """fix id -> (n, columns) per-atom contact array of each wall fix (default: every wall/gran fix)."""
    from lammps import LMP_SIZE_COLS, LMP_STYLE_ATOM, LMP_TYPE_ARRAY  # noqa: PLC0415

    if wall_fixes is None:
        wall_fixes = wall_gran_fix_ids(lmp)
    elif isinstance(wall_fixes, str):
        wall_fixes = (wall_fixes,)
    walls = {}
    for fid in wall_fixes:
        if not lmp.has_id("fix", fid):
            raise LammpsFrameError(f"LAMMPS has no fix {fid!r}")
        try:  # LAMMPS raises (not returns 0) for a fix without per-atom data
            ncols = lmp.extract_fix(fid, LMP_STYLE_ATOM, LMP_SIZE_COLS)
            arr = lmp.numpy.extract_fix(fid, LMP_STYLE_ATOM, LMP_TYPE_ARRAY) if ncols else None
        except Exception:  # noqa: BLE001 - the lammps module raises a bare Exception
            ncols, arr = 0, None
        if not ncols or ncols < 8 or arr is None:
            raise LammpsFrameError(
                f"fix {fid} has no per-atom contact array: give the fix wall/gran (or wall/gran/region) "
                "the `contacts` keyword"
            )
        walls[fid] = np.array(arr[:n], dtype=np.float64, copy=True).reshape(n, ncols)
    return walls


def frame_from_lammps(
    lmp,
    time: float | None = None,
    pair_compute: str | None = "gpair",
    wall_fixes=None,
    box_periodic=None,
    ids_compute: str | None = None,
) -> Frame:
    """Convert the current state of the LAMMPS instance ``lmp`` into a Frame.

    Parameters
    ----------
    lmp : lammps.lammps
        An in-process instance on a single MPI rank, after a ``run``.
    time : float, optional
        Simulated time of the snapshot, in tau; defaults to LAMMPS's elapsed
        simulated time (``atime``), which equals tau under ``units lj`` with
        d = m = g = 1.
    pair_compute : str or None
        ID of the ``compute pair/local p1 p2 p3 fx fy fz dist cutoff radius``
        (see :func:`contact_compute_commands`); ``None`` gives a frame without
        particle-particle contacts.
    wall_fixes : sequence of str, optional
        IDs of the ``fix wall/gran ... contacts`` and ``fix wall/gran/region
        ... contacts`` whose contacts to include; default: every such fix of
        ``lmp``.  ``()`` includes none.  A region fix stores at most one
        contact per particle (module docstring); see
        :func:`wall_force_residual`.
    box_periodic : 3 bools, optional
        Override LAMMPS's periodicity flags of the box.
    ids_compute : str, optional
        ID of the ``compute property/local patom1 patom2 cutoff radius``;
        default ``pair_compute + "_ids"``.

    Returns
    -------
    granel.Frame
        See the module docstring for the conventions (rows, contact points,
        signs).  See it also for what LAMMPS must have been told.

    Raises
    ------
    LammpsFrameError
        More than one MPI rank, a missing compute or ``contacts`` keyword, a
        compute with other columns, or rows of the two computes that do not
        correspond.
    """
    nprocs = lmp.extract_setting("world_size")
    if nprocs != 1:
        raise LammpsFrameError(
            f"frame_from_lammps reads one rank's atoms and contacts; this LAMMPS runs on {nprocs} ranks"
        )
    n = int(lmp.extract_global("nlocal"))
    if n != lmp.get_natoms():
        raise LammpsFrameError(f"{lmp.get_natoms()} atoms in total but {n} local ones")

    ids, x, v, omega, radius, mass = _particle_arrays(lmp, n)

    boxlo, boxhi, xy, yz, xz, periodicity, _ = lmp.extract_box()
    if xy or yz or xz:
        raise LammpsFrameError("triclinic LAMMPS boxes are not supported (granel.Box is axis-aligned)")
    periodic = np.asarray(periodicity, dtype=bool) if box_periodic is None else np.asarray(box_periodic, bool)
    box = Box(np.asarray(boxlo, float), np.asarray(boxhi, float), periodic)

    pair_ids = pair_values = None
    if pair_compute is not None:
        ids_compute = ids_compute or f"{pair_compute}_ids"
        pair_values = _local_array(lmp, pair_compute, len(CONTACT_COLUMNS), "pair", pair_compute)
        pair_ids = _local_array(lmp, ids_compute, 2, "ids", pair_compute)

    walls = _wall_arrays(lmp, wall_fixes, n)

    if time is None:
        time = float(lmp.extract_global("atime"))
    return build_frame(time, ids, x, v, omega, radius, mass, box, pair_ids, pair_values, walls,
                       names=(pair_compute, ids_compute))



def wall_force_residual(lmp, frame: Frame, gravity=1.0) -> np.ndarray:
    """Per-particle force that LAMMPS applied but the frame's contacts do not explain.

    ``f_lammps - (sum of the frame's contact forces on the particle + m g)``,
    shape ``(n, 3)``, rows as ``frame``'s.  It detects wall contacts that a
    ``fix wall/gran/region`` computed but could not store (one row per
    particle per fix, module docstring), or a wall fix left out of the frame.

    Parameters
    ----------
    lmp : lammps.lammps
        The instance the frame was taken from, with nothing run in between
        (LAMMPS's ``f`` is read now, and must be the step the frame describes).
    frame : granel.Frame
        From :func:`frame_from_lammps` with particle contacts (a
        ``pair_compute``) and every wall fix (the default).
    gravity : float or 3 floats
        The acceleration of gravity: a number g means ``(0, 0, -g)`` (granel's
        convention, g = 1); a vector is used as given; 0 when there is none.

    Returns
    -------
    numpy.ndarray of float64, shape (n, 3)

    What it means: LAMMPS's ``f`` is the sum of gravity, pair forces and wall
    forces applied in the last step, so the residual is (a) round-off, (b) the
    difference between the pair forces applied (damping with the half-step
    velocities v_(n-1/2)) and those ``compute pair/local`` re-evaluates (with
    v_n = v_(n-1/2) + (dt/2) f_n/m): per contact at most
    ``(1 + mu) m_eff gamma (dt/2) (|a_i - a_j| + |R_i alpha_i + R_j alpha_j|)``
    for gamma_n = gamma_t = gamma, with ``a = f/m`` and ``alpha = torque/I``
    (the factor 1 + mu where the Coulomb limit follows the changed normal
    force): about 1e-7 of the contact forces in a settled packing, below 1e-2
    of max(sum |F_k|, m g) in the slit flow of ``tests/test_region_walls.py``;
    wall forces are stored, not re-evaluated, and add nothing; and (c) any
    contact force missing from the frame, of the order of that contact's
    force.  Other fixes that change ``f`` (``freeze``,
    ``setforce``, ``addforce``, ``viscous``...) show up as residual too: mask
    the particles they act on.
    """
    g = np.asarray(gravity, dtype=np.float64)
    if g.ndim == 0:
        g = np.array([0.0, 0.0, -float(g)])
    elif g.shape != (3,):
        raise ValueError(f"gravity: a number or 3 components, got shape {g.shape}")
    n = len(frame)
    nloc = int(lmp.extract_global("nlocal"))
    ids = np.asarray(lmp.numpy.extract_atom("id")[:nloc], dtype=np.int64).reshape(nloc)
    if nloc != n or not np.array_equal(ids, frame.ids):
        raise LammpsFrameError(
            "LAMMPS's atoms are not the frame's (a run or a re-sort since the frame was taken?); "
            "take the frame and the residual at the same instant"
        )
    f = np.array(lmp.numpy.extract_atom("f")[:n], dtype=np.float64, copy=True).reshape(n, 3)
    c = frame.contacts
    explained = frame.mass[:, None] * g[None, :]
    np.add.at(explained, c.i, c.force)
    pp = ~c.is_wall
    np.add.at(explained, c.j[pp], -c.force[pp])
    return f - explained


# ---------------------------------------------------------------------------
# several MPI ranks: snapshots through dump files

_ATOM_COLUMNS = "id radius mass x y z vx vy vz omegax omegay omegaz"


def _read_dump(path: Path, n_cols: int) -> np.ndarray:
    """The rows of a LAMMPS text dump (custom or local) after its 9 header lines."""
    with open(path) as fh:
        for _ in range(9):
            fh.readline()
        data = np.loadtxt(fh, ndmin=2)
    return data.reshape(-1, n_cols)


def snapshot_via_dumps(lmp, time_tau: float, folder: Path, wall_fixes, contacts: bool):
    """A Frame of a LAMMPS run on several MPI ranks, through dump files LAMMPS gathers on rank 0.

    ``write_dump`` is collective: every rank calls this; rank 0 reads the
    files (atoms sorted by id, with the wall fixes' ``contacts`` columns;
    the pair computes' rows) and returns the Frame, the others return None.
    Numbers are written with 17 significant digits, so nothing is lost.
    """
    rank = int(lmp.extract_setting("world_rank"))
    if rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
    atoms = folder / "atoms.txt"
    pairs = folder / "pairs.txt"
    wall_cols = " ".join(f"f_{fid}[{k}]" for fid in wall_fixes for k in range(1, 9))
    lmp.command(f"write_dump all custom {atoms} {_ATOM_COLUMNS} {wall_cols} modify sort id format float %.17g")
    if contacts:
        cols = " ".join([f"c_gpair_ids[{k}]" for k in (1, 2)] + [f"c_gpair[{k}]" for k in range(1, len(CONTACT_COLUMNS) + 1)])
        lmp.command(f"write_dump all local {pairs} {cols} modify format float %.17g")
    if rank != 0:
        return None
    a = _read_dump(atoms, 12 + 8 * len(wall_fixes))
    boxlo, boxhi, _, _, _, periodicity, _ = lmp.extract_box()
    box = Box(np.asarray(boxlo, float), np.asarray(boxhi, float), np.asarray(periodicity, bool))
    walls = {fid: a[:, 12 + 8 * k : 20 + 8 * k] for k, fid in enumerate(wall_fixes)}
    pair_ids = pair_values = None
    if contacts:
        p = _read_dump(pairs, 2 + len(CONTACT_COLUMNS))
        pair_ids, pair_values = p[:, :2], p[:, 2:]
    frame = build_frame(time_tau, a[:, 0].astype(np.int64), a[:, 3:6], a[:, 6:9], a[:, 9:12], a[:, 1], a[:, 2], box,
                        pair_ids, pair_values, walls)
    for f in (atoms, pairs):
        f.unlink(missing_ok=True)
    return frame
