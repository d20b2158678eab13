"""A LAMMPS text dump for OVITO of a run's frames at the records of a fields file, each particle with
``id type radius mass x y z vx vy vz`` (names OVITO maps to its standard properties) and the columns its
caller computes (:func:`granel.measurement.per_particle.particles_dump`: the particle's cell's fields and
its own stress). OVITO's ``import_file`` reads it; so does :func:`granel.files.importers.read_lammps`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import InputError, OutputExistsError

__all__ = ["PARTICLE_COLUMNS", "write_particles_dump"]

#: the columns every particle has, first
PARTICLE_COLUMNS = ("id", "type", "radius", "mass", "x", "y", "z", "vx", "vy", "vz")


def _rows(frame, names, values) -> tuple[list[str], np.ndarray]:
    """The dump's column names and rows: :data:`PARTICLE_COLUMNS`, then ``names`` with ``values``."""
    n = len(frame)
    data = np.column_stack([frame.ids, np.ones(n), frame.radius, frame.mass, frame.x, frame.v, values])
    return [*PARTICLE_COLUMNS, *names], data


def _refuse_replacing(out: Path, overwrite: bool) -> None:
    """An existing ``out`` is replaced only with ``overwrite``, and only if it is a text dump (a run file,
    fields or anything else is never replaced by a dump)."""
    if not out.exists():
        return
    if not overwrite:
        raise OutputExistsError(f"{out} exists; give --overwrite to replace it, or another --out")
    if not out.is_file():
        raise InputError(f"--out {out} is not a file; give the dump's file name")
    with open(out, "rb") as fh:
        head = fh.read(5)
    if head != b"ITEM:":
        raise InputError(f"--out {out} exists and is not a LAMMPS text dump (it starts {head!r}): --overwrite replaces "
                         "only a dump this command wrote; give another --out")


def write_particles_dump(run, ds, out, columns, overwrite: bool = False) -> int:
    """Write the dump of ``run`` (a path or an open run) at the records of ``ds`` (fields, open); returns
    the number of snapshots. ``columns(frame, k)``: the names and the (N, m) values of the columns each
    particle of ``frame`` (the run's frame at record ``k``) carries after :data:`PARTICLE_COLUMNS`. An
    existing ``out`` is replaced only with ``overwrite`` and only if it is a text dump; the dump is written
    to an exclusive temporary beside it and moved into place complete. Fields with provenance must be
    this run's (:func:`granel.files.fields.check_fields_match_run`); their records are matched to the
    frames they name."""
    from ..fields import check_fields_match_run  # noqa: PLC0415
    from ..publish import publish, temporary_beside  # noqa: PLC0415
    from ..runfile import load  # noqa: PLC0415

    out = Path(out)
    _refuse_replacing(out, overwrite)
    own = isinstance(run, (str, Path))
    source = load(run) if own else run
    tmp = None
    try:
        frames = check_fields_match_run(ds, source) if hasattr(source, "index_digest") else None
        if frames is not None and len(frames) != ds.sizes["time"]:
            raise InputError("the fields were measured with a time window: each snapshot needs its own record; "
                             "measure the run without --window")
        times = np.asarray(source.times, dtype=np.float64)
        written = 0
        tmp = temporary_beside(out)
        with open(tmp, "w") as fh:
            for k, t in enumerate(np.asarray(ds.time.values, dtype=np.float64)):
                match = np.flatnonzero(np.abs(times - t) <= 1e-9 * max(1.0, abs(t))) if frames is None else \
                    np.array([frames[k]])
                if not match.size:
                    raise InputError(f"the fields' record at t = {t:g} tau has no frame in the run file (its frames: "
                                     f"{times[0]:g} to {times[-1]:g} tau): give the run the fields were measured on")
                frame = source[int(match[0])]
                names, data = _rows(frame, *columns(frame, k))
                box = frame.box
                flags = " ".join("pp" if p else "ff" for p in box.periodic)
                fh.write(f"ITEM: TIME\n{float(t)!r}\nITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n{len(frame)}\n"
                         f"ITEM: BOX BOUNDS {flags}\n")
                for a in range(3):
                    fh.write(f"{float(box.lo[a])!r} {float(box.hi[a])!r}\n")
                fh.write("ITEM: ATOMS " + " ".join(names) + "\n")
                ints = 2  # id and type as integers
                for row in data:
                    fh.write(" ".join([str(int(v)) for v in row[:ints]] + [repr(float(v)) for v in row[ints:]]) + "\n")
                written += 1
        try:
            publish(tmp, out, overwrite)
        except OutputExistsError:
            tmp = None  # another writer got there first: this result stays in the temporary, as the error says
            raise
        tmp = None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if own:
            source.close()
    return written
