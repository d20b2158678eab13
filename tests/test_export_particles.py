"""Particles for OVITO: OVITO's own import_file opens the dump and the properties arrive with their names;
each particle carries its cell's fields, and its stresses summed over a cell give the cell's T."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pytest

import granel
from granel.cli import main
from granel.measurement.per_particle import CELL_COLUMNS, CELL_FIELDS
from granel.files.fields import load_fields
from granel.files.importers import read_lammps

EXAMPLE = files("granel") / "data/example-push.h5"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ovito")
    assert main(["measure", str(EXAMPLE), "--out", str(folder / "f.nc"), "--frames", "0:3", "--quiet"]) == 0
    assert main(["export", "particles", str(EXAMPLE), "--fields", str(folder / "f.nc"), "--out",
                 str(folder / "p.dump")]) == 0
    return folder


def test_the_dump_carries_cell_fields_and_stresses_that_add_up(exported):
    ds = load_fields(exported / "f.nc")
    frames = list(read_lammps(exported / "p.dump"))  # granel's own reader: the dump is a LAMMPS dump
    assert [f.time for f in frames] == list(ds.time.values)
    from granel.files.importers.lammps_text import iter_dump

    snaps = list(iter_dump(exported / "p.dump"))
    with granel.load(EXAMPLE) as run:
        frame = run[1]
    snap = snaps[1]
    ids = snap.column("id").astype(np.int64)
    assert np.array_equal(np.sort(ids), np.sort(frame.ids))
    # a particle in the cell nearest the middle of the packing carries that cell's fields
    grid_x, grid_z = ds.x.values, ds.z.values
    x, z = snap.column("x"), snap.column("z")
    kx = np.clip(np.floor((x - (grid_x[0] - 1.25)) / 2.5).astype(int), 0, len(grid_x) - 1)
    kz = np.clip(np.floor((z - (grid_z[0] - 1.25)) / 2.5).astype(int), 0, len(grid_z) - 1)
    for name, column in zip(CELL_FIELDS, CELL_COLUMNS):
        want = ds[name].isel(time=1).values[kx, 0, kz]
        assert np.array_equal(snap.column(column), want, equal_nan=True), name
    # stresses of a cell's particles, summed, over its volume, are the cell's T
    stress = np.stack([snap.column(f"stress_{a}{b}") for a in "xyz" for b in "xyz"], axis=1).reshape(-1, 3, 3)
    cell = (kx == 1) & (kz == 3)
    T = stress[cell].sum(axis=0) / (2.5 * 8.0 * 2.5)
    assert np.allclose(T, ds["T"].isel(time=1).values[1, 0, 3], rtol=1e-12, atol=1e-12)


def test_ovito_opens_it(exported):
    ovito_io = pytest.importorskip("ovito.io", reason="OVITO's Python module is the client (pip install ovito)")
    pipeline = ovito_io.import_file(str(exported / "p.dump"))
    assert pipeline.source.num_frames == 3
    data = pipeline.compute(1)
    names = set(data.particles.keys())
    assert {"Particle Identifier", "Position", "Radius", "Mass", "Velocity"} <= names
    assert set(CELL_COLUMNS) <= names and {f"stress_{a}{b}" for a in "xyz" for b in "xyz"} <= names
    with granel.load(EXAMPLE) as run:
        frame = run[1]
    order = np.argsort(np.asarray(data.particles["Particle Identifier"]))
    # OVITO parses the decimal text itself: to the last bits (3.6e-15 d here)
    assert np.allclose(np.asarray(data.particles["Position"])[order], frame.x[np.argsort(frame.ids)], rtol=0, atol=1e-12)


def test_needs_fields(tmp_path, capsys):
    assert main(["export", "particles", str(EXAMPLE), "--out", str(tmp_path / "p.dump")]) == 2
    assert "needs --fields" in capsys.readouterr().err
