"""Import of LIGGGHTS dumps, checked on files LIGGGHTS wrote (tests/data/liggghts_dumps/README.md): the
box-sized cell's contact stress equals LIGGGHTS's own compute stress/atom summed, the wall forces are
minus the floor mesh's force, and the compute's column blocks mean what the layout says."""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import granel
from granel.files.importers import DumpError, read_liggghts
from granel.files.importers.lammps_text import iter_dump
from granel.files.importers.liggghts import local_layout
from granel.measurement import CellGrid

DATA = Path(__file__).resolve().parents[1] / "data" / "liggghts_dumps"
PAIR_KEYWORDS = "pos vel id force force_normal force_tangential torque history contactArea delta"
WALL_KEYWORDS = "pos id force delta"
DT = 1e-4
STEPS = (0, 3000, 6000, 9000, 12000)


def _read(folder: Path, **kwargs):
    options = dict(pairs=folder / "pair.*.dump", walls=folder / "wall.*.dump", dt=DT, pair_keywords=PAIR_KEYWORDS,
                   wall_keywords=WALL_KEYWORDS)
    options.update(kwargs)
    return list(read_liggghts(sorted(folder.glob("part.*.dump*")), **options))


def _particle_snapshots(folder: Path):
    files = sorted(folder.glob("part.*.dump*"), key=lambda p: int(p.name.split(".")[1]))
    return [snap for path in files for snap in iter_dump(path)]


def _floor_forces(folder: Path) -> np.ndarray:
    rows = [line.split() for line in (folder / "floor-force.txt").read_text().splitlines() if not line.startswith("#")]
    return np.array(rows, dtype=float)


def _check_against_liggghts(folder: Path):
    frames = _read(folder)
    snaps = _particle_snapshots(folder)
    assert [s.timestep for s in snaps] == list(STEPS)
    assert [f.time for f in frames] == pytest.approx([s * DT for s in STEPS])
    floor = _floor_forces(folder)
    assert len(floor) == len(STEPS) - 1  # fix print writes from step 3000 on
    n_pairs = n_walls = 0
    for k, (frame, snap) in enumerate(zip(frames, snaps)):
        assert np.array_equal(frame.ids, np.rint(snap.column("id")).astype(np.int64))
        assert np.array_equal(frame.radius, snap.column("radius"))
        # the contact stress of one cell that is the whole box, pair contacts only (stress/atom pair
        # leaves the walls out): LIGGGHTS tallies -(r_ij F_ij) per atom as xx yy zz xy xz yz
        pairs_only = granel.Frame(frame.time, frame.ids, frame.x, frame.v, frame.omega, frame.radius, frame.mass,
                                  frame.box, _pair_contacts(frame))
        size = tuple(float(v) for v in frame.box.hi - frame.box.lo)
        grid = CellGrid.for_box(frame.box, size)
        assert grid.shape == (1, 1, 1)
        total = granel.measure(pairs_only, grid).T.values.reshape(3, 3) * grid.cell_volume
        got = np.array([total[0, 0], total[1, 1], total[2, 2], total[0, 1], total[0, 2], total[1, 2]])
        want = np.stack([snap.column(f"c_sa[{c}]") for c in range(1, 7)], axis=1).sum(axis=0)
        assert np.all(np.abs(got - want) <= 1e-12 * max(np.abs(want).max(), 1e-300)), (snap.timestep, got, want)
        # walls: the forces on the particles are minus the force on the floor mesh
        wall_force = frame.contacts.force[frame.contacts.is_wall].sum(axis=0)
        if k > 0:
            assert np.allclose(wall_force, -floor[k - 1], rtol=1e-12, atol=1e-12), (snap.timestep, wall_force)
        n_pairs += int((~frame.contacts.is_wall).sum())
        n_walls += int(frame.contacts.is_wall.sum())
    assert n_pairs > 50 and n_walls > 5, "the run should have made contacts of both kinds"
    return frames


def _pair_contacts(frame):
    c = frame.contacts
    keep = ~c.is_wall
    return granel.Contacts(c.i[keep], c.j[keep], c.point[keep], c.force[keep])


def test_stress_and_wall_forces_equal_liggghts_own():
    frames = _check_against_liggghts(DATA)
    # a pair across the periodic x or y boundary is placed by the minimum image: its contact point
    # lies on the segment between the centres, radius - delta/2 from each
    crossing = 0
    for frame in frames:
        c = frame.contacts
        pairs = ~c.is_wall
        i, j, point = c.i[pairs], c.j[pairs], c.point[pairs]
        raw = frame.x[i] - frame.x[j]
        crossing += int(np.any(np.abs(raw[:, :2]) > 2.0, axis=1).sum())
        arm_i = np.linalg.norm(frame.box.minimum_image(point - frame.x[i]), axis=1)
        arm_j = np.linalg.norm(frame.box.minimum_image(point - frame.x[j]), axis=1)
        gap = np.linalg.norm(frame.box.minimum_image(raw), axis=1)
        assert np.allclose(arm_i + arm_j, gap, rtol=1e-12)
        assert np.all(arm_i < frame.radius[i]) and np.all(arm_j < frame.radius[j])
    assert crossing > 0, "some contacts should cross a periodic boundary"


def test_blocks_mean_what_the_layout_says():
    """force = force_normal + force_tangential; the normal block lies along the line of centres, the
    tangential block across it; delta = R_i + R_j - |x_i - x_j|; id's third column is a 0/1 flag."""
    layout = local_layout(PAIR_KEYWORDS, 32)
    assert layout["history"] == (27, 30) and layout["delta"] == (31, 32)
    snaps = {s.timestep: s for s in _particle_snapshots(DATA)}
    for step in STEPS[1:]:
        (pair,) = list(iter_dump(DATA / f"pair.{step}.dump"))
        part = snaps[step]
        block = {name: pair.data[:, a:b] for name, (a, b) in layout.items()}
        assert np.allclose(block["force"], block["force_normal"] + block["force_tangential"], rtol=0, atol=1e-12)
        assert set(np.unique(block["id"][:, 2])) <= {0.0, 1.0}
        ids = np.rint(part.column("id")).astype(int)
        row = {a: k for k, a in enumerate(ids)}
        x = np.stack([part.column(a) for a in "xyz"], 1)
        box = granel.Box(part.box_lo, part.box_hi, tuple(f == "pp" for f in part.boundary))
        i = np.array([row[int(a)] for a in block["id"][:, 0]])
        j = np.array([row[int(a)] for a in block["id"][:, 1]])
        d = box.minimum_image(x[i] - x[j])
        r = np.linalg.norm(d, axis=1)
        n = d / r[:, None]
        radius = part.column("radius")
        assert np.allclose(block["delta"][:, 0], radius[i] + radius[j] - r, rtol=0, atol=1e-12)
        fn, ft = block["force_normal"], block["force_tangential"]
        assert np.allclose(np.cross(fn, n), 0.0, atol=1e-9)
        assert np.allclose(np.einsum("ij,ij->i", ft, n), 0.0, atol=1e-9)
        assert np.all(np.einsum("ij,ij->i", fn, n) > 0), "a repulsive force on atom 1 points from atom 2 to it"


def test_default_keywords_and_a_pair_compute_without_vel():
    """With no keywords the importer assumes LIGGGHTS's defaults; a compute with other keywords needs
    them, and a wrong list is refused with the column counts."""
    assert local_layout(None, 25) == {"pos": (0, 6), "vel": (6, 12), "id": (12, 15), "force": (15, 18),
                                      "torque": (18, 21), "history": (21, 24), "contactArea": (24, 25)}
    assert local_layout("delta id force pos", 13) == {"pos": (0, 6), "id": (6, 9), "force": (9, 12), "delta": (12, 13)}
    with pytest.raises(granel.errors.InputError, match="make 12 columns, but the dump's highest column is c_ID\\[32\\]"):
        local_layout("pos id force", 32)
    # a dump that leaves out the last columns (here delta) of a compute without history
    assert local_layout("pos id force delta", 12)["force"] == (9, 12)
    with pytest.raises(granel.errors.InputError, match="unknown shear"):
        local_layout("pos id shear", 10)


def test_cli_import_then_measure(tmp_path, capsys):
    from granel.cli import main

    run = tmp_path / "run.h5"
    assert main(["import", "liggghts", "--particles", str(DATA / "part.*.dump.gz"), "--pairs", str(DATA / "pair.*.dump"),
                 "--pair-keywords", PAIR_KEYWORDS, "--walls", str(DATA / "wall.*.dump"), "--wall-keywords",
                 WALL_KEYWORDS, "--dt", str(DT), "--out", str(run), "--quiet"]) == 0
    assert "5 frames of 216 particles" in capsys.readouterr().out
    with granel.load(run) as loaded:
        frames = _read(DATA)
        for a, b in zip(loaded, frames):
            assert np.array_equal(a.ids, b.ids) and len(a.contacts) == len(b.contacts)
            assert np.allclose(a.x, b.x, rtol=0, atol=1e-6)  # the run file's mixed precision
    fields = tmp_path / "fields.nc"
    assert main(["measure", str(run), "--out", str(fields), "--cell", "2.1", "6.3", "2.1", "--quiet"]) == 0
    import xarray as xr

    with xr.open_dataset(fields) as ds:
        bottom = ds.isel(time=-1, z=0) if "time" in ds.dims else ds.isel(z=0)
        assert float(bottom.p.mean()) > 0, "the bottom layer carries the weight"
    # a LAMMPS-only option, and LIGGGHTS options on a LAMMPS import
    assert main(["import", "lammps", "--particles", str(DATA / "part.0.dump.gz"), "--pair-keywords", "pos",
                 "--out", str(tmp_path / "x.h5")]) == 2
    assert "--pair-keywords: options of LIGGGHTS" in capsys.readouterr().err


def _rewrite(src: Path, dst: Path, edit):
    lines = src.read_text().splitlines(keepends=True)
    dst.write_text("".join(edit(lines)))


def test_errors_name_the_file_and_the_problem(tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(DATA, folder)
    # the wrong keywords for the columns
    with pytest.raises(DumpError, match="make 12 columns"):
        _read(folder, pair_keywords="pos id force")
    # a contact naming an atom that is not in the particle dump
    pair = folder / "pair.6000.dump"

    def unknown_atom(lines):
        values = lines[9].split()
        values[12] = "9999"
        lines[9] = " ".join(values) + "\n"
        return lines

    _rewrite(DATA / "pair.6000.dump", pair, unknown_atom)
    with pytest.raises(DumpError, match=r"pair\.6000\.dump: line 10: the contact names atom id 9999"):
        _read(folder)
    shutil.copy(DATA / "pair.6000.dump", pair)

    # a delta that does not fit the positions: files that do not belong together
    def wrong_delta(lines):
        values = lines[10].split()
        values[31] = "0.3"
        lines[10] = " ".join(values) + "\n"
        return lines

    _rewrite(DATA / "pair.6000.dump", pair, wrong_delta)
    with pytest.raises(DumpError, match=r"line 11: .* do not belong together"):
        _read(folder)
    shutil.copy(DATA / "pair.6000.dump", pair)

    # ids rounded by %g, LIGGGHTS's default format for compute values, once ids pass 1,000,000: the
    # particle dump (%d) holds the exact ids, the contact dump their 6-digit roundings
    offset = 1_234_560
    with gzip.open(DATA / "part.6000.dump.gz", "rt") as fh:
        lines = fh.read().splitlines(keepends=True)
    for k in range(9, len(lines)):
        values = lines[k].split()
        values[0] = str(int(values[0]) + offset)
        lines[k] = " ".join(values) + "\n"
    (folder / "part.6000.dump.gz").unlink()
    (folder / "part.6000.dump").write_text("".join(lines))

    def rounded(lines):
        out = []
        for k, line in enumerate(lines):
            if k >= 9:
                values = line.split()
                values[12] = f"{float(values[12]) + offset:g}"
                values[13] = f"{float(values[13]) + offset:g}"
                line = " ".join(values) + "\n"
            out.append(line)
        return out

    _rewrite(DATA / "pair.6000.dump", pair, rounded)
    with pytest.raises(DumpError, match=r"pair\.6000\.dump: line \d+: .*dump_modify ID format"):
        list(read_liggghts(folder / "part.6000.dump", pairs=pair, dt=DT, pair_keywords=PAIR_KEYWORDS))
    (folder / "part.6000.dump").unlink()
    shutil.copy(DATA / "part.6000.dump.gz", folder)
    shutil.copy(DATA / "pair.6000.dump", pair)

    # a contact whose atoms exist but are far apart: the files do not belong together
    def far_apart(lines):
        values = lines[9].split()
        values[13] = "216" if values[12] != "216" else "1"
        lines[9] = " ".join(values) + "\n"
        return lines

    _rewrite(DATA / "pair.6000.dump", pair, far_apart)
    with pytest.raises(DumpError, match=r"line 10: the contact's atoms .* times the sum of their radii"):
        _read(folder)
    shutil.copy(DATA / "pair.6000.dump", pair)
    # timesteps that do not match
    (folder / "wall.9000.dump").unlink()
    with pytest.raises(DumpError, match="wall dump has no snapshot at timestep 9000"):
        _read(folder)
    # a wall dump without the pos block the contact point comes from
    with pytest.raises(DumpError, match="lacks the pos block"):
        list(read_liggghts(folder / "part.3000.dump.gz", walls=folder / "wall.3000.dump", dt=DT,
                           wall_keywords="vel id force delta"))
    # no time step
    with pytest.raises(DumpError, match="no ITEM: TIME"):
        list(read_liggghts(folder / "part.3000.dump.gz"))


def test_nothing_lost_when_a_later_file_is_bad(tmp_path):
    folder = tmp_path / "d"
    shutil.copytree(DATA, folder)
    with gzip.open(folder / "part.9000.dump.gz", "rt") as fh:
        text = fh.read()
    (folder / "part.9000.dump.gz").unlink()
    (folder / "part.9000.dump").write_text(text[: len(text) // 2])  # truncated
    from granel.files.importers import import_run

    out = tmp_path / "run.h5"
    with pytest.raises(DumpError, match="truncated"):
        import_run(out, sorted(folder.glob("part.*")), folder / "pair.*.dump", [folder / "wall.*.dump"], dt=DT,
                   source="liggghts", liggghts={"pair_keywords": PAIR_KEYWORDS, "wall_keywords": WALL_KEYWORDS})
    with granel.load(out) as run:
        assert len(run) == 3  # steps 0, 3000, 6000 were written before the bad file
    summary = import_run(tmp_path / "skip.h5", sorted(folder.glob("part.*")), folder / "pair.*.dump",
                         [folder / "wall.*.dump"], dt=DT, source="liggghts", skip_bad=True,
                         liggghts={"pair_keywords": PAIR_KEYWORDS, "wall_keywords": WALL_KEYWORDS})
    assert summary.frames == 4 and len(summary.skipped) == 1


@pytest.mark.skipif(shutil.which("liggghts") is None, reason="LIGGGHTS is not installed (Debian: apt-get install liggghts)")
def test_liggghts_writes_the_same_files_again(tmp_path):
    """Run LIGGGHTS on the input kept with the data, in a temporary folder, and check the fresh files."""
    folder = tmp_path / "run"
    folder.mkdir()
    for name in ("in.granel-dumps", "bottom.stl"):
        shutil.copy(DATA / name, folder)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_plm": "isolated", "OMPI_MCA_btl_vader_single_copy_mechanism": "none"}
    (folder / "hello.in").write_text('print "liggghts starts"\n')
    hello = subprocess.run(["liggghts", "-in", "hello.in", "-log", "none"], cwd=folder, env=env, capture_output=True,
                           text=True, timeout=120)
    if "liggghts starts" not in hello.stdout:  # the program or its MPI cannot start here: not granel's to test
        pytest.skip(f"liggghts is installed but does not start here: {(hello.stdout + hello.stderr)[-300:]}")
    done = subprocess.run(["liggghts", "-in", "in.granel-dumps", "-log", "log.liggghts"], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    _check_against_liggghts(folder)
