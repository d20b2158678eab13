"""Each particle's share of a measurement, for OVITO: the fields of the cell holding its centre and its
own contact stress, written by :func:`particles_dump` as a LAMMPS text dump.

``granel export particles RUN.h5 --fields FIELDS.nc --out particles.dump`` writes one snapshot per
record of the fields file (the run's frame at the record's time), with the columns

``id type radius mass x y z vx vy vz`` (names OVITO maps to its standard properties), then the
fields of the cell holding the particle's centre, ``phi p mu_mc d0_norm i0`` (granel's phi, p, mu,
D0_norm, I0; NaN where the cell has none), then the particle's own contact stress sum ``stress_xx
stress_xy ... stress_zz`` (row-major):
sum over its contacts, walls included, of (contact point - centre) x (force on it), in m g d (stress
times volume, tension positive; divided by a cell's volume and summed over its particles it is the
cell's T). OVITO's ``import_file`` reads it; so does :func:`granel.files.importers.read_lammps`. The
dump itself (matching records to frames, never replacing another kind of file) is
:func:`granel.files.exporters.particles.write_particles_dump`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files.exporters.vtk import cell_edges
from .kernels import assign_cells
from .registry import exported_with_particles

__all__ = ["CELL_COLUMNS", "CELL_FIELDS", "particles_dump", "particle_stress"]

#: the cell fields each particle carries, and their column names in the dump (the registry's dump
#: column): lower case, and mu as mu_mc (OVITO lower-cases column names and reads a column named mu as
#: LAMMPS's dipole magnitude)
CELL_FIELDS = tuple(name for name, _ in exported_with_particles())
CELL_COLUMNS = tuple(column for _, column in exported_with_particles())
_STRESS = tuple(f"stress_{a}{b}" for a in "xyz" for b in "xyz")


def particle_stress(frame) -> np.ndarray:
    """(N, 3, 3): each particle's sum over its contacts of (point - centre) x (force on it), m g d."""
    c = frame.contacts
    out = np.zeros((len(frame), 3, 3))
    if len(c) == 0:
        return out
    arm_i = frame.box.minimum_image(c.point - frame.x[c.i])
    np.add.at(out, c.i, np.einsum("ka,kb->kab", arm_i, c.force))
    pairs = ~c.is_wall
    arm_j = frame.box.minimum_image(c.point[pairs] - frame.x[c.j[pairs]])
    np.add.at(out, c.j[pairs], -np.einsum("ka,kb->kab", arm_j, c.force[pairs]))
    return out


def _grid_of(ds):
    """(lo, cell, shape) of the fields' grid, for :func:`assign_cells`."""
    edges = cell_edges(ds)
    lo = np.array([e[0] for e in edges])
    size = np.array([e[1] - e[0] for e in edges])
    return lo, size, np.array([len(e) - 1 for e in edges], dtype=np.int64)


def _columns(frame, ds, k, lo, size, shape) -> tuple[list[str], np.ndarray]:
    """The columns each particle of ``frame`` carries beyond its own state: its cell's fields at record
    ``k`` of ``ds``, and its stress."""
    box = frame.box
    cell_of, _ = assign_cells(frame.x, lo, size, shape, box.lengths, box.periodic)
    n = len(frame)
    cells = []
    for name in CELL_FIELDS:
        values = np.asarray(ds[name].isel(time=k).values, dtype=np.float64).reshape(-1)
        got = np.full(n, np.nan)
        inside = cell_of >= 0
        got[inside] = values[cell_of[inside]]
        cells.append(got)
    return [*CELL_COLUMNS, *_STRESS], np.column_stack([*cells, particle_stress(frame).reshape(n, 9)])


def particles_dump(run, fields, out, overwrite: bool = False) -> int:
    """Write the dump; returns the number of snapshots. ``run``, ``fields``: paths or open objects. An
    existing ``out`` is replaced only with ``overwrite`` and only if it is a text dump; the dump is written
    to an exclusive temporary beside it and moved into place complete. Fields with provenance must be
    this run's (:func:`granel.files.fields.check_fields_match_run`); their records are matched to the
    frames they name."""
    from ..files.exporters.particles import write_particles_dump  # noqa: PLC0415
    from ..files.fields import load_fields  # noqa: PLC0415

    ds = load_fields(fields) if isinstance(fields, (str, Path)) else fields
    missing = [n for n in CELL_FIELDS if n not in ds.data_vars]
    if missing:
        raise InputError(f"{fields}: no {', '.join(missing)} in the fields file")
    lo, size, shape = _grid_of(ds)
    return write_particles_dump(run, ds, out, lambda frame, k: _columns(frame, ds, k, lo, size, shape), overwrite)
