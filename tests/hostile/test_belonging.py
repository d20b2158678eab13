"""Files that do not belong together: fields from another run or with a time window, a foreign
checkpoint beside a run, the partial file of an interrupted measurement."""

from __future__ import annotations

import json
import shutil

import pytest

import granel
from granel.errors import GranelError, RunFileError
from granel.files.runfile import RunWriter
from granel.model.scenario import preset

from .conftest import Unchanged, assert_api_refused, assert_refused, cli, isolated


@pytest.mark.parametrize("fields", ["foreign_fields", "windowed"])
def test_tracers_refuse_fields_of_another_run_or_window(work, assets, fields):
    given = work / assets[fields].name
    kept = Unchanged(work / "run.h5", given)
    outcome = cli("tracers", work / "run.h5", "--fields", given, "--out", work / "t.nc", "-q")
    line = assert_refused(outcome)
    assert ("another run" in line) if fields == "foreign_fields" else ("window" in line), line
    assert not (work / "t.nc").exists()
    kept.check()


@pytest.mark.parametrize("window", ["2", "3", "5"])
def test_tracers_refuse_any_window(work, window):
    """Odd windows centre on a frame time, so matching times is not enough: the file says its window."""
    fields = work / f"w{window}.nc"
    assert cli("measure", work / "run.h5", "--out", fields, "--window", window, "--window-stride", "1",
               "-q").status == 0
    outcome = cli("tracers", work / "run.h5", "--fields", fields, "--out", work / "t.nc", "-q")
    assert_refused(outcome, "window")


@pytest.mark.parametrize("frames", ["::-1", "3,1,2"])
def test_tracers_refuse_fields_measured_out_of_order(work, frames):
    """issue 22: `measure --frames=::-1` then `tracers` paired the records with other frames (the
    provenance stored the frames sorted) and stepped back in time; the records' order is now recorded."""
    fields = work / "reversed.nc"
    assert cli("measure", work / "run.h5", "--out", fields, f"--frames={frames}", "-q").status == 0
    from granel.files.fields import load_fields

    ds = load_fields(fields)
    with granel.load(work / "run.h5") as run:
        order = list(ds.attrs["run_frames"])
        assert [float(run.times[k]) for k in order] == [float(t) for t in ds.time.values], "frames as recorded"
    outcome = cli("tracers", work / "run.h5", "--fields", fields, "--out", work / "t.nc", "-q")
    assert_refused(outcome, "order")
    assert not (work / "t.nc").exists()


def test_tracers_refuse_fields_of_a_run_whose_times_match_api(work):
    """Through the API too: load_fields keeps the provenance, so Tracers.compute refuses fields of a run
    whose times happen to agree. (Fields built in memory carry none and are matched by time.)"""
    from granel.files.fields import load_fields
    from granel.lagrangian.tracers import Tracers

    def compute():
        fields = load_fields(work / "foreign-fields.nc")
        with granel.load(work / "run.h5") as run:
            Tracers().compute(run, fields)

    assert_api_refused(isolated(compute), RunFileError, "another run")


def test_fields_remember_their_run(work):
    from granel.files.fields import load_fields

    ds = load_fields(work / "fields.nc")
    with granel.load(work / "run.h5") as run:
        assert ds.attrs["run_id"] == (run.run_id or "")
        assert ds.attrs["run_index_sha256"] == run.index_digest(ds.attrs["run_frames"])
        assert list(ds.attrs["run_frames"]) == list(range(len(run)))


@pytest.mark.parametrize("command", ["tracers", "plot"])
def test_partial_fields_file_refused_as_input(work, command):
    import netCDF4

    part = work / "fields.nc.1234-abcd.part"
    shutil.copy(work / "fields.nc", part)
    with netCDF4.Dataset(part, "a") as nc:
        nc.setncattr("complete", 0)  # what an interrupted measurement leaves
    argv = {"tracers": ("tracers", work / "run.h5", "--fields", part, "--out", work / "t.nc", "-q"),
            "plot": ("plot", part, "--out", work / "p.png")}[command]
    assert_refused(cli(*argv), "interrupted")


# ---------------------------------------------------------------------------
# --resume with a checkpoint that is not the run's
# ---------------------------------------------------------------------------


class _NoEngine:
    """Stands in for an engine: a resume must be refused before the engine is asked anything."""

    name = "lammps"
    is_root = True

    def close(self):
        pass

    def __getattr__(self, name):
        raise AssertionError(f"the engine was asked for {name} before the checkpoint was checked")


def _resume_case(work, case):
    scenario = preset("tall-silo", "demo")
    out = work / "r.h5"
    with granel.load(work / "run.h5") as source:
        frame = source[0]
    own_toml = {"other-scenario": preset("wide-silo", "demo").to_toml()}.get(case, scenario.to_toml())
    with RunWriter(out, scenario_toml=own_toml) as writer:
        writer.append(frame)
    state = {"scenario_toml": scenario.to_toml(), "engine": "lammps", "fill_report": {}, "flow_step0": 0,
             "flow_started": True, "engine_state": {}, "run_id": "0" * 32 if case == "other-run" else writer.run_id}
    (work / "r.h5.state.json").write_text("{ not json" if case == "damaged-state" else json.dumps(state))
    (work / "r.h5.restart").write_bytes(b"a checkpoint")
    return scenario, out


@pytest.mark.parametrize("case", ["other-scenario", "other-run", "damaged-state"])
def test_resume_refuses_a_foreign_checkpoint(work, case):
    from granel.simulation.driver import simulate

    scenario, out = _resume_case(work, case)
    kept = Unchanged(out, work / "r.h5.state.json", work / "r.h5.restart")
    outcome = isolated(lambda: simulate(scenario, _NoEngine(), out, resume=True) and None)
    message = assert_api_refused(outcome, GranelError)
    assert {"other-scenario": "another simulation", "other-run": "another run",
            "damaged-state": "damaged"}[case] in message
    kept.check()
    toml = work / "s.toml"
    scenario.save(toml)
    assert_refused(cli("run", toml, "--out", out, "--resume", "-q"))
    kept.check()


def test_fields_of_a_run_with_the_same_index_but_other_particles_are_refused(work):
    """issue 22: a run file without a run_id (the bundled example is one) was matched by its index
    digest alone: times, counts and boxes, not which particles. The first frame's particles are in the
    provenance now."""
    import h5py
    import numpy as np

    twin = work / "twin.h5"
    with granel.load(work / "run.h5") as run, RunWriter(twin, metadata=dict(run.metadata)) as w:
        for frame in run:  # the same times, counts and boxes; the particles moved along the periodic y
            moved = frame.box.wrap(frame.x + np.array([0.0, 0.37, 0.0]))
            w.append(granel.Frame(frame.time, frame.ids, moved, frame.v, frame.omega, frame.radius, frame.mass,
                                  frame.box, frame.contacts))
    for path in (work / "run.h5", twin):
        with h5py.File(path, "a") as f:
            for key in [k for k in f.attrs if k == "run_id"]:
                del f.attrs[key]
    fields = work / "mine.nc"
    assert cli("measure", work / "run.h5", "--out", fields, "-q").status == 0
    with granel.load(twin) as a, granel.load(work / "run.h5") as b:
        assert a.run_id is None and b.run_id is None and a.index_digest() == b.index_digest()
    outcome = cli("tracers", twin, "--fields", fields, "--out", work / "t.nc", "-q")
    assert_refused(outcome, "other particles")
    assert cli("tracers", work / "run.h5", "--fields", fields, "--out", work / "t2.nc", "-q").status == 0


def test_a_reproduction_never_analyses_fields_of_another_run(work, assets):
    """The analysis opens each flow's run with its measured stage: cells of another run (same times and
    counts, other particles) are refused, not analysed as this run's."""
    from granel.study.stages import StageResult
    from granel.study.steps import FlowFiles, open_products

    folder = work / "measure"
    folder.mkdir()
    for name in ("cells.nc", "boxes.nc"):
        shutil.copy(work / assets["foreign_fields"].name, folder / name)
    measured = StageResult("measure-x", folder, ("cells.nc", "boxes.nc"), "d", True, 0.0, 0.0)
    tracked = StageResult("tracers-x", folder, ("tracers.nc",), "d", True, 0.0, 0.0)
    with pytest.raises(RunFileError, match="other particles|another run"):
        open_products("x", "x", None, FlowFiles(work / "run.h5", "drain"), measured, tracked)
    for name in ("cells.nc", "boxes.nc"):  # the run's own fields are opened
        shutil.copy(work / "fields.nc", folder / name)
    cli_ok = cli("tracers", work / "run.h5", "--fields", work / "fields.nc", "--out", folder / "tracers.nc", "-q")
    assert cli_ok.status == 0, cli_ok.stderr
    flow = open_products("x", "x", None, FlowFiles(work / "run.h5", "drain"), measured, tracked)
    flow.close()
