"""The granel command line and the measure pipeline, end to end on a small synthetic run."""

import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import granel
from granel.cli import main
from granel.measurement.run import parse_frames, window_groups
from tests.helpers import make_frame


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("run") / "run.h5"
    box = granel.Box([-5, 0, 0], [5, 8, 10], (False, True, False))
    n = 400
    x = rng.uniform(box.lo + 0.5, box.hi - 0.5, (n, 3))
    L = np.zeros((3, 3))
    L[0, 2] = 0.1
    with granel.RunWriter(path) as w:
        for k in range(5):
            pairs = rng.choice(n, size=(800, 2))
            pairs = pairs[pairs[:, 0] != pairs[:, 1]]
            c = granel.Contacts(pairs[:, 0], pairs[:, 1], x[pairs[:, 0]], 0.5 * (x[pairs[:, 0]] - x[pairs[:, 1]]) + rng.normal(size=(len(pairs), 3)))
            w.append(make_frame(x + 0.01 * k, x @ L.T, box=box, contacts=c, time=0.2 * k))
    return path


def test_help_texts(capsys):
    for argv in (["--help"], ["measure", "--help"], ["plot", "--help"], ["example", "--help"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--window" in out and "granular elements" in out


def test_measure_writes_fields_with_units(run_file, tmp_path):
    out = tmp_path / "fields.nc"
    png = tmp_path / "maps.png"
    assert main(["measure", str(run_file), "--out", str(out), "--quiet", "--plot", str(png)]) == 0
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] == 5 and ds.sizes["x"] == 4 and ds.sizes["z"] == 4
    assert np.allclose(ds.time.values, [0, 0.2, 0.4, 0.6, 0.8])
    for name in ("phi", "n_particles", "T", "T_kinetic", "p", "T0", "mu", "mu_eq", "v0", "L", "D", "D0",
                 "D0_norm", "gamma_dot", "I0", "T0_dir", "D0_dir", "coaxiality_angle", "coaxiality_angle_xz"):
        assert name in ds, name
        assert "units" in ds[name].attrs and ds[name].attrs["long_name"], name
    # same numbers as the API
    with granel.load(run_file) as run:
        direct = granel.measure(run[3], granel.CellGrid.for_box(run[3].box))
    assert np.allclose(ds.T.isel(time=3).values, direct.T.values)
    assert np.allclose(ds.L.isel(time=3).values, direct.L.values, equal_nan=True)
    assert png.stat().st_size > 10_000
    assert ds.attrs["diameter"] == pytest.approx(1.0) and list(ds.attrs["element_size"]) == [2.5, 8.0, 2.5]


def test_measure_window_blocks_and_selection(run_file, tmp_path):
    out = tmp_path / "w.nc"
    assert main(["measure", str(run_file), "--out", str(out), "-q", "--window", "2", "--window-stride", "1",
                 "--block", "2", "1", "2", "--frames", "1:5"]) == 0
    ds = xr.open_dataset(out)
    assert ds.sizes["time"] == 3 and ds.sizes["x"] == 2
    assert np.allclose(ds.time.values, [0.3, 0.5, 0.7])
    assert np.allclose(ds.time_first.values, [0.2, 0.4, 0.6])


def test_measure_errors_are_clear(run_file, tmp_path, capsys):
    out = tmp_path / "f.nc"
    out.write_text("keep me")
    assert main(["measure", str(run_file), "--out", str(out), "-q"]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_text() == "keep me"  # never touched
    assert main(["measure", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "g.nc"), "-q"]) == 2
    assert main(["measure", str(run_file), "--out", str(tmp_path / "g.nc"), "-q", "--frames", "7"]) == 2
    assert "outside" in capsys.readouterr().err
    assert main(["measure", str(run_file), "--out", str(tmp_path / "g.nc"), "--plot", str(tmp_path / "a.pdf")]) == 2
    assert ".png" in capsys.readouterr().err
    assert main(["measure", str(run_file), "--out", str(tmp_path / "g.nc"), "-q", "--frames", "0:2", "--window", "3"]) == 2
    assert "fewer than one window" in capsys.readouterr().err
    assert not (tmp_path / "g.nc").exists()


def test_plot_command(run_file, tmp_path):
    out = tmp_path / "f.nc"
    main(["measure", str(run_file), "--out", str(out), "-q"])
    png = tmp_path / "p.png"
    assert main(["plot", str(out), "--out", str(png), "--vars", "phi", "mu"]) == 0
    assert png.exists()


def test_frame_selection_and_windows():
    assert parse_frames(None, 4).tolist() == [0, 1, 2, 3]
    assert parse_frames("::2", 5).tolist() == [0, 2, 4]
    assert parse_frames("-2:", 5).tolist() == [3, 4]
    assert parse_frames("0,3,-1", 5).tolist() == [0, 3, 4]
    with pytest.raises(ValueError, match="START:STOP"):
        parse_frames("a:b", 5)
    assert window_groups(range(5), 2) == [[0, 1], [2, 3]]
    assert window_groups(range(4), 3, 1) == [[0, 1, 2], [1, 2, 3]]
    with pytest.raises(ValueError, match="window"):
        window_groups(range(4), 0)


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "granel.cli", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and "granel" in res.stdout


def test_tracers_command_on_the_bundled_example(tmp_path):
    run = tmp_path / "ex.h5"
    fields = tmp_path / "ex.nc"
    out = tmp_path / "tr.nc"
    assert main(["example", str(run)]) == 0
    assert main(["measure", str(run), "--out", str(fields), "-q"]) == 0
    assert main(["tracers", str(run), "--fields", str(fields), "--out", str(out), "-q"]) == 0
    tr = xr.open_dataset(out)
    for name in ("x", "z", "alive", "phi", "mu", "p", "D0_norm", "I0", "F", "R", "U", "E", "E_norm", "n_labelled", "fit_residual"):
        assert name in tr and "units" in tr[name].attrs, name
    assert tr.sizes["tracer"] > 0 and tr.sizes["time"] == 11
    F0 = tr.F.isel(time=0).values
    assert np.allclose(F0[np.isfinite(F0).all(axis=(1, 2))], np.eye(3), atol=1e-6)  # F = 1 at the start
    assert main(["tracers", str(run), "--fields", str(fields), "--out", str(out), "-q"]) == 2  # exists


def test_run_refuses_bad_arguments_with_one_line(tmp_path, capsys):
    from granel.cli import main

    out = tmp_path / "r.h5"
    assert main(["run", "tall-silo", "--out", str(out), "--until", "nan", "-q"]) == 2
    assert main(["run", "tall-silo", "--out", str(out), "--engine", "nope", "-q"]) == 2
    assert main(["run", "nope", "--out", str(out), "-q"]) == 2
    assert main(["run", "tall-silo", "--out", str(tmp_path / "no" / "r.h5"), "-q"]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line]
    assert len(lines) == 4 and all(line.startswith("granel: error: ") for line in lines), err
    assert "Traceback" not in err and "engines are lammps" in err
    assert not out.exists()


def test_the_progress_eta_is_timed_after_the_start_up(capsys):
    """A first run compiles for tens of seconds before its first chunk: the ETA is timed from the first
    update on, not from the start (it read 5:42:50 on a cold cache)."""
    import time

    from granel.simulation.triggers import Progress

    bar = Progress(True, 100.0, "fill")
    time.sleep(1.0)  # the start-up
    bar.advance_to(1.0)
    time.sleep(0.05)
    bar.advance_to(2.0)
    remaining = bar.bar.format_dict["total"] - bar.bar.format_dict["n"]
    elapsed = bar.bar.format_dict["elapsed"]
    rate = (bar.bar.format_dict["n"] - bar.bar.format_dict["initial"]) / elapsed
    bar.close()
    assert elapsed < 0.5, "the clock starts at the first update"
    assert remaining / rate < 0.5 * 98 * 1.0, "the ETA does not count the start-up's second per tau"
