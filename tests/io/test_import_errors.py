"""Bad dumps get one clear error naming the file and the line; nothing written before is lost; --skip-bad."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

import granel
from granel.cli import main
from granel.files.importers import DumpError, import_run, read_lammps

COLUMNS = "id radius mass x y z vx vy vz"


def _snapshot(step, n=3, columns=COLUMNS, box="pp pp ff", rows=None, count=None, time=None):
    lines = []
    if time is not None:
        lines += ["ITEM: TIME", f"{time}"]
    lines += ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(n if count is None else count),
              f"ITEM: BOX BOUNDS {box}", "-5 5", "0 8", "0 20", f"ITEM: ATOMS {columns}"]
    if rows is None:
        rows = [f"{k + 1} 0.5 1 {k - 1.0} 4 {0.5 + k} 0 0 -{k}" for k in range(n)]
    return "\n".join(lines + rows) + "\n"


def _pairs(step, rows, columns="patom1 patom2 p1 p2 p3 fx fy fz"):
    head = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(len(rows)), "ITEM: BOX BOUNDS pp pp ff",
            "-5 5", "0 8", "0 20", f"ITEM: ENTRIES {columns}"]
    return "\n".join(head + rows) + "\n"


def test_a_good_file_reads(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0) + _snapshot(10))
    frames = list(read_lammps(tmp_path / "p.dump", dt=0.5))
    assert [f.time for f in frames] == [0.0, 5.0] and len(frames[0]) == 3
    assert tuple(frames[0].box.periodic) == (True, True, False)


def test_missing_column_lists_what_is_needed_and_found(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0, columns="id x y z vx vy vz", rows=["1 0 4 1 0 0 0"], n=1))
    with pytest.raises(DumpError, match=r"p.dump: line 1 .*lacks radius \(or diameter\); mass \(or density\).*Found: id x y z"):
        list(read_lammps(tmp_path / "p.dump", dt=1))


def test_ambiguous_positions(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0, columns="id radius mass x y z xu yu zu vx vy vz",
                                               rows=["1 .5 1 0 4 1 0 4 1 0 0 0"], n=1))
    with pytest.raises(DumpError, match="ambiguous positions.*--columns x="):
        list(read_lammps(tmp_path / "p.dump", dt=1))
    frames = list(read_lammps(tmp_path / "p.dump", dt=1, columns={"x": "xu", "y": "yu", "z": "zu"}))
    assert len(frames) == 1


def test_scaled_positions_and_diameter_and_density(tmp_path):
    rows = ["1 1.0 1.909859317102744 0.5 0.5 0.25 0 0 0"]
    (tmp_path / "p.dump").write_text(_snapshot(0, columns="id diameter density xs ys zs vx vy vz", rows=rows, n=1))
    (frame,) = read_lammps(tmp_path / "p.dump", dt=1)
    assert np.allclose(frame.x, [[0.0, 4.0, 5.0]]) and np.isclose(frame.radius[0], 0.5) and np.isclose(frame.mass[0], 1.0)


def test_truncated_file(tmp_path):
    text = _snapshot(0) + _snapshot(10)
    (tmp_path / "p.dump").write_text(text[: text.rfind("\n", 0, len(text) - 2)])
    with pytest.raises(DumpError, match="p.dump: snapshot at line 13 .*announces 3 rows but the file ends after 2"):
        list(read_lammps(tmp_path / "p.dump", dt=1))


def test_corrupt_gzip(tmp_path):
    data = gzip.compress((_snapshot(0) * 50).encode())
    (tmp_path / "p.dump.gz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DumpError, match="p.dump.gz: line .*(corrupt|truncated)"):
        list(read_lammps(tmp_path / "p.dump.gz", dt=1))


def test_count_disagreeing_with_the_rows(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0, count=4) + _snapshot(10))
    with pytest.raises(DumpError, match="announces 4 rows but has 3: the NUMBER line disagrees"):
        list(read_lammps(tmp_path / "p.dump", dt=1))


def test_a_row_with_a_wrong_number_of_values(tmp_path):
    rows = ["1 0.5 1 0 4 1 0 0 0", "2 0.5 1 1 4 1 0 0", "3 0.5 1 2 4 1 0 0 0"]
    (tmp_path / "p.dump").write_text(_snapshot(0, rows=rows))
    with pytest.raises(DumpError, match="p.dump: line 11: 8 values where the header names 9 columns"):
        list(read_lammps(tmp_path / "p.dump", dt=1))


def test_triclinic_box_refused(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0, box="xy xz yz pp pp ff"))
    with pytest.raises(DumpError, match="line 5: a triclinic box"):
        list(read_lammps(tmp_path / "p.dump", dt=1))


def test_no_time(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0))
    with pytest.raises(DumpError, match="no ITEM: TIME; give the time step"):
        list(read_lammps(tmp_path / "p.dump"))
    (tmp_path / "q.dump").write_text(_snapshot(7, time=0.25))
    assert [f.time for f in read_lammps(tmp_path / "q.dump")] == [0.25]


def test_contacts_with_mismatched_timesteps_and_unknown_ids(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0) + _snapshot(10))
    # particles 1 and 2 are 1 d apart in x and in z: the normal force is along (-1, 0, -1)
    (tmp_path / "c.dump").write_text(_pairs(0, ["1 2 0 0 0 -1 0 -1"]) + _pairs(20, ["1 2 0 0 0 -1 0 -1"]))
    frames = read_lammps(tmp_path / "p.dump", pairs=tmp_path / "c.dump", dt=1)
    first = next(frames)
    assert len(first.contacts) == 1
    with pytest.raises(DumpError, match="no snapshot at timestep 10 .*timesteps do not match"):
        next(frames)
    (tmp_path / "d.dump").write_text(_pairs(0, ["1 2 0 0 0 -1 0 -1", "1 9 0 0 0 1 0 0"]))
    with pytest.raises(DumpError, match=r"d.dump: line 11: the contact names atom id 9, which is not in the particle"):
        list(read_lammps(tmp_path / "p.dump", pairs=tmp_path / "d.dump", dt=1))


def test_contact_columns_must_be_named(tmp_path):
    (tmp_path / "p.dump").write_text(_snapshot(0))
    (tmp_path / "c.dump").write_text(_pairs(0, ["1 2 0 0 0 1 0 0"], columns=" ".join(f"c_a[{k}]" for k in range(1, 9))))
    with pytest.raises(DumpError, match="lacks patom1 patom2 p1 p2 p3 fx fy fz.*--columns patom1=c_ids"):
        list(read_lammps(tmp_path / "p.dump", pairs=tmp_path / "c.dump", dt=1))


def test_nothing_written_is_lost_and_skip_bad(tmp_path):
    for k in range(3):
        (tmp_path / f"p.{k}.dump").write_text(_snapshot(10 * k))
    (tmp_path / "p.1.dump").write_text(_snapshot(10, count=5))  # the middle file is bad
    with pytest.raises(DumpError), pytest.warns(RuntimeWarning, match="marked incomplete"):
        import_run(tmp_path / "run.h5", str(tmp_path / "p.*.dump"), dt=1.0)
    with granel.load(tmp_path / "run.h5") as run:
        assert len(run) == 1 and run.times[0] == 0.0, "the frame before the bad file is in the run file"
        assert run.complete is False, "and the run says it was not finished"
    summary = import_run(tmp_path / "run2.h5", str(tmp_path / "p.*.dump"), dt=1.0, skip_bad=True)
    assert summary.frames == 2 and len(summary.skipped) == 1 and "p.1.dump" in summary.skipped[0]


def test_cli_one_line_error_and_success(tmp_path, capsys):
    (tmp_path / "p.dump").write_text(_snapshot(0) + _snapshot(10, n=2))
    assert main(["import", "lammps", "--particles", str(tmp_path / "p.dump"), "--out", str(tmp_path / "r.h5"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give the time step (--dt" in err
    assert main(["import", "lammps", "--particles", str(tmp_path / "p.dump"), "--dt", "1e-4", "--out",
                 str(tmp_path / "r.h5"), "--quiet"]) == 0
    assert "2 frames of 2 to 3 particles" in capsys.readouterr().out
    assert main(["import", "lammps", "--particles", str(tmp_path / "p.dump"), "--dt", "1", "--out",
                 str(tmp_path / "p.dump")]) == 2
    assert "same file" in capsys.readouterr().err


def test_pandas_spellings_of_missing_values_are_not_numbers(tmp_path):
    """The fast row reader takes only what Python's float takes: NA, NULL, quoted numbers and short
    rows are errors naming the line; nan and inf (as printf writes them) are numbers."""
    from granel.files.importers.lammps_text import iter_dump

    head = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\nITEM: ATOMS id x y\n"
    for rows, expected in (("1 NA 0.5\n2 0.1 0.2\n", "line 10: not numbers"),
                           ('1 "0.3" 0.5\n2 0.1 0.2\n', "line 10: not numbers"),
                           ("1 NULL 0.5\n2 0.1 0.2\n", "line 10: not numbers"),
                           ("1 0.3 0.5\n2 0.1\n", "line 11: 2 values where the header names 3 columns")):
        path = tmp_path / "d.dump"
        path.write_text(head + rows)
        with pytest.raises(DumpError, match=expected):
            list(iter_dump(path))
    path.write_text(head + "1 nan -inf\n2 -nan 1e400\n")
    (snap,) = list(iter_dump(path))
    assert np.isnan(snap.data[:, 1]).all() and snap.data[0, 2] == -np.inf and snap.data[1, 2] == np.inf
