"""Dumps as users have them (tests/data/lammps_dumps/in.user-silo): LAMMPS's default ``%g`` format, columns
named after the computes, a box larger than the container. ``--input`` maps every column from the script,
the container comes from its wall fixes, and the measured fields agree with the same frames at full
precision within what six digits allow.

The bounds (docs/import.md, "Dumps at LAMMPS's default precision"): a number printed with six
significant digits is known to eps = 5e-6 of itself, so a coordinate within the box (|x| <= X) to
delta = eps X, and a position to |delta| = sqrt(3) eps X. Then, per cell of volume V and face area A:

* phi moves by at most A |delta| / V (each particle's volume in the cell moves by at most its cross-section
  times its displacement, summed over the particles the faces cut: no more than the faces' area);
* each component of the contact stress by at most (2 |delta| / l_min + sqrt(3) eps) S, with S the sum of
  |f| |l| over the cell's contacts over V (at most (1 + mu) |tr T| for compressive contacts with
  friction mu) and l_min the shortest branch vector (0.49 d: a radius less the overlap);
* and the velocity gradient by at most (eps v_max + |delta| |L|) / s_min, with s_min the smallest
  spread of the positions in a cell (taken as 0.25 d; the least-squares fit divides by it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import granel
from granel.files.importers import import_run, read_lammps
from granel.files.importers.lammps_script import ScriptError, read_script
from granel.files.importers.snapshot import DumpError
from granel.measurement import CellGrid
from granel.model.container import Container, ContainerError

from tests.helpers import skip_without_lammps

pytestmark = pytest.mark.lammps

SCRIPT = Path(__file__).resolve().parents[1] / "data" / "lammps_dumps" / "in.user-silo"
DT = 1e-4
SETTLE = 100000
EPS = 5e-6  #: relative rounding of six significant digits
WALLS = " ".join(f"f_{w}[{k}]" for w in ("sides", "lbase", "rbase") for k in range(1, 9))
PAIRS = "c_cpp[1] c_cpp[2] " + " ".join(f"c_cpl[{k}]" for k in range(1, 11))


@pytest.fixture(scope="module")
def silo(tmp_path_factory):
    """The script run as a user would (its dumps at %g), plus the same snapshots at full precision and
    granel's in-process frames of LAMMPS at each of them."""
    skip_without_lammps()
    from granel.simulation.engines.lammps_extract import define_contact_computes, frame_from_lammps
    from granel.simulation.engines.lammps_library import new_lammps

    folder = tmp_path_factory.mktemp("user-silo")
    lmp = new_lammps()
    for name, value in (("dir", f'string "{folder}"'), ("seed", "equal 7"), ("n", "equal 400"), ("top", "equal 20"),
                        ("boxtop", "equal 30"), ("settle", f"equal {SETTLE}"), ("drain", "equal 0")):
        lmp.command(f"variable {name} {value}")
    lmp.file(str(SCRIPT))
    lmp.commands_list([
        f"dump full all custom 1000 {folder}/full.*.dump id radius mass x y z vx vy vz omegax omegay omegaz {WALLS}",
        "dump_modify full format float %.17g",
        f"dump fullc all local 1000 {folder}/full-contacts.dump {PAIRS}",
        "dump_modify fullc format float %.17g",
    ])
    define_contact_computes(lmp, "gpair")
    frames = {}
    for _ in range(6):
        lmp.command("run 1000 post no")
        step = int(lmp.extract_global("ntimestep"))
        frames[step] = frame_from_lammps(lmp, time=step * DT, pair_compute="gpair",
                                         wall_fixes=["sides", "lbase", "rbase"])
    lmp.close()
    return {"folder": folder, "frames": frames}


def _import(silo, tmp_path, name, particles, pairs, **options):
    out = tmp_path / f"{name}.h5"
    summary = import_run(out, str(silo["folder"] / particles), pairs=silo["folder"] / pairs, script=SCRIPT,
                         precision="double", **options)
    return out, summary


def test_the_dumps_are_at_lammps_default_precision(silo):
    text = (silo["folder"] / f"silo.{SETTLE + 2000}.dump").read_text().splitlines()
    row = text[9].split()
    assert max(len(v.lstrip("-").replace(".", "").lstrip("0")) for v in row[3:6]) == 6, row
    assert "c_cpl[10]" in (silo["folder"] / "contacts.dump").read_text().splitlines()[8]


def test_default_precision_dumps_import_with_the_script_alone(silo, tmp_path):
    """No --columns, no --dt: the script maps every column; the frames are the in-process ones to six digits."""
    _, summary = _import(silo, tmp_path, "g", "silo.*.dump", "contacts.dump")
    notes = "\n".join(summary.notes)
    for column, meaning in (("c_cpp[1]", "patom1"), ("c_cpl[1]", "dist"), ("c_cpl[5]", "fx"), ("c_cpl[10]", "p3")):
        assert f"{column} = {meaning}" in notes
    assert "time step 0.0001" in notes and "fix sides wall/gran" in notes
    with granel.load(summary.out) as run:
        assert len(run) == 7
        for frame in run:
            step = round(frame.time / DT)
            if step not in silo["frames"]:
                continue
            ref = silo["frames"][step]
            mine, order = np.argsort(frame.ids), np.argsort(ref.ids)
            assert np.array_equal(frame.ids[mine], ref.ids[order])
            x_bound = EPS * np.maximum(np.abs(ref.box.lo), np.abs(ref.box.hi))
            assert np.all(np.abs(frame.x[mine] - ref.x[order]) <= x_bound + 1e-12)
            assert np.all(np.abs(frame.v[mine] - ref.v[order]) <= EPS * np.abs(ref.v[order]) + 1e-300)
            assert len(frame.contacts) == len(ref.contacts)
            forces = np.sort(np.linalg.norm(frame.contacts.force, axis=1))
            want = np.sort(np.linalg.norm(ref.contacts.force, axis=1))
            assert np.allclose(forces, want, rtol=4 * EPS, atol=1e-12)


def test_a_real_mismatch_is_still_caught(silo, tmp_path):
    """Rows of other atoms (the atom ids shifted by one row) are refused at six digits too."""
    lines = (silo["folder"] / "contacts.dump").read_text().splitlines(keepends=True)
    start = lines.index(next(t for t in lines if t.startswith("ITEM: ENTRIES"))) + 1
    end = next(k for k in range(start, len(lines)) if lines[k].startswith("ITEM:"))
    rows = [t.split(maxsplit=2) for t in lines[start:end]]
    shifted = [f"{a} {b} {rest}" for (a, b, _), (_, _, rest) in zip(rows[1:] + rows[:1], rows)]
    (tmp_path / "bad.dump").write_text("".join(lines[:start] + shifted + lines[end:]))
    first = sorted(silo["folder"].glob("silo.*.dump"))[0]
    with pytest.raises(DumpError, match="do not correspond"):
        list(read_lammps(first, pairs=tmp_path / "bad.dump", columns=read_script(SCRIPT).columns(
            "c_cpp[1] c_cpp[2] c_cpl[1] c_cpl[2] c_cpl[3] c_cpl[4] c_cpl[5] c_cpl[6] c_cpl[7] c_cpl[8] c_cpl[9] "
            "c_cpl[10]".split())[0], dt=DT))


def _measure(path):
    with granel.load(path) as run:
        grid = CellGrid.for_box(run[0].box)
        cells, = granel.Measurement(grid).run(run)
        return cells, run[0].box, grid


def test_measured_fields_agree_with_full_precision_within_what_six_digits_allow(silo, tmp_path):
    g, _ = _import(silo, tmp_path, "g", "silo.*.dump", "contacts.dump")
    full, _ = _import(silo, tmp_path, "full", "full.*.dump", "full-contacts.dump")
    a, box, grid = _measure(g)
    b, box_full, _ = _measure(full)
    assert box == box_full and a.sizes == b.sizes and np.allclose(a.time, b.time)
    X = np.maximum(np.abs(silo["frames"][SETTLE + 1000].box.lo), np.abs(silo["frames"][SETTLE + 1000].box.hi))
    delta = float(np.linalg.norm(EPS * X))
    V = grid.cell_volume
    cx, cy, cz = grid.cell
    faces = 2 * (cx * cy + cy * cz + cx * cz)
    dphi = np.abs(a.phi.values - b.phi.values)
    assert np.nanmax(dphi) <= faces * delta / V
    mu = 0.5
    trace = np.abs(np.trace(b.T.values, axis1=-2, axis2=-1))
    stress_bound = (2 * delta / 0.49 + np.sqrt(3) * EPS) * (1 + mu) * trace
    dT = np.abs(a.T.values - b.T.values).max(axis=(-2, -1))
    assert np.all(dT <= stress_bound + 1e-12)
    ok = np.isfinite(a.L.values).all(axis=(-2, -1)) & np.isfinite(b.L.values).all(axis=(-2, -1))
    assert ok.sum() > 20
    with granel.load(full) as run:
        v_max = max(float(np.abs(f.v).max()) for f in run)
    L_norm = np.linalg.norm(b.L.values[ok], axis=(-2, -1))
    dL = np.abs(a.L.values[ok] - b.L.values[ok]).max(axis=(-2, -1))
    assert np.all(dL <= (EPS * v_max + delta * L_norm) / 0.25)
    # the measured differences, far inside the bounds (docs/import.md quotes them)
    assert np.nanmax(dphi) < 1e-5 and np.nanmax(dT[trace > 0] / trace[trace > 0]) < 1e-4


def test_the_container_comes_from_the_wall_fixes_and_is_used_by_measure(silo, tmp_path):
    g, summary = _import(silo, tmp_path, "g", "silo.*.dump", "contacts.dump")
    assert (summary.container.lo, summary.container.hi) == ((-5.0, None, 0.0), (5.0, None, None))
    with granel.load(g) as run:
        assert run.metadata["container"]["lo"] == [-5.0, None, 0.0]
        assert run.metadata["imported_from"]["box"]["lo"] == [-6.0, 0.0, -4.0]
        box = run[0].box
        assert tuple(box.lo) == (-5.0, 0.0, 0.0) and box.hi[0] == 5.0 and box.hi[2] == 30.0
    cells, _, grid = _measure(g)
    assert grid.lo[0] == -5.0 and grid.lo[2] == 0.0, "cells aligned with the walls and the base"
    # against the box: the bottom row of cells would reach below the base, into space no particle fills
    boxed, _ = _import(silo, tmp_path, "boxed", "silo.*.dump", "contacts.dump", container=Container())
    in_box, _, box_grid = _measure(boxed)
    assert box_grid.lo[2] == -4.0
    assert float(cells.phi.isel(time=0, z=0).mean()) > float(in_box.phi.isel(time=0, z=0).mean()) + 0.3


def test_a_container_that_cuts_the_packing_is_refused(silo, tmp_path):
    with pytest.raises(ContainerError, match=r"x = -4 \(lo\).*cuts through the packing"):
        _import(silo, tmp_path, "narrow", "silo.*.dump", "contacts.dump", container=Container.parse("x=-4:4"))
    assert not (tmp_path / "narrow.h5").exists() or len(granel.load(tmp_path / "narrow.h5")) == 0


def test_infer_finds_the_same_container_from_the_wall_contacts(silo, tmp_path):
    out = tmp_path / "inferred.h5"
    summary = import_run(out, str(silo["folder"] / "silo.*.dump"), pairs=silo["folder"] / "contacts.dump",
                         script=SCRIPT, container="infer")
    assert (summary.container.lo, summary.container.hi) == ((-5.0, None, 0.0), (5.0, None, None))
    assert summary.container.source.startswith("inferred from")


def test_a_script_that_does_not_match_the_dump_is_refused_with_its_line(silo, tmp_path):
    text = SCRIPT.read_text().replace("pair/local dist dx dy dz fx fy fz p1 p2 p3", "pair/local dist fx fy fz")
    (tmp_path / "in.short").write_text(text)
    line = next(k for k, t in enumerate(text.splitlines(), 1) if t.startswith("compute         cpl"))
    with pytest.raises(ScriptError, match=rf"line {line}: the dump has column c_cpl\[5\], but compute cpl has 4"):
        import_run(tmp_path / "x.h5", str(silo["folder"] / "silo.*.dump"), pairs=silo["folder"] / "contacts.dump",
                   script=tmp_path / "in.short")
    (tmp_path / "in.lj").write_text(SCRIPT.read_text().replace("pair_style      gran/hooke/history", "pair_style      lj/cut 2.5 #"))
    with pytest.raises(ScriptError, match="only for the granular pair styles.*lj/cut"):
        import_run(tmp_path / "y.h5", str(silo["folder"] / "silo.*.dump"), pairs=silo["folder"] / "contacts.dump",
                   script=tmp_path / "in.lj")
    (tmp_path / "in.none").write_text(SCRIPT.read_text().replace("compute         cpp", "compute         other"))
    with pytest.raises(ScriptError, match="compute 'cpp', which the script does not define"):
        import_run(tmp_path / "z.h5", str(silo["folder"] / "silo.*.dump"), pairs=silo["folder"] / "contacts.dump",
                   script=tmp_path / "in.none")


def test_cli_import_with_input_prints_the_mapping_and_measure_uses_the_container(silo, tmp_path, capsys):
    from granel.cli import main

    run = tmp_path / "cli.h5"
    assert main(["import", "lammps", "--input", str(SCRIPT), "--particles", str(silo["folder"] / "silo.*.dump"),
                 "--pairs", str(silo["folder"] / "contacts.dump"), "--out", str(run), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "c_cpl[8] = p1 (compute cpl pair/local" in out and "container x=-5:5 z=0:" in out
    assert main(["measure", str(run), "--out", str(tmp_path / "f.nc"), "--quiet"]) == 0
    assert "stored in the run" in capsys.readouterr().out
    # a run imported without the container gets it at measure time, with the same fields
    bare = tmp_path / "bare.h5"
    assert main(["import", "lammps", "--input", str(SCRIPT), "--container", "x=-6:6", "--particles",
                 str(silo["folder"] / "silo.*.dump"), "--pairs", str(silo["folder"] / "contacts.dump"), "--out",
                 str(bare), "--quiet"]) == 0
    assert main(["measure", str(bare), "--container", "x=-5:5 z=0:", "--out", str(tmp_path / "g.nc"), "--quiet"]) == 0
    import xarray as xr

    with xr.open_dataset(tmp_path / "f.nc") as f, xr.open_dataset(tmp_path / "g.nc") as g:
        assert np.array_equal(f.phi.values, g.phi.values, equal_nan=True)
        assert np.array_equal(f.T.values, g.T.values, equal_nan=True)
