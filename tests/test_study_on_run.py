"""``granel study``: the study's tests on any run file, by the same stages and analysis as ``granel reproduce``.

On the bundled run (granel's own push), on a user's LAMMPS silo imported from its default-precision dumps
with ``--input`` (tests/data/lammps_dumps/in.user-silo), on LIGGGHTS dumps (tests/data/liggghts_dumps), and
on a run without contacts."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import granel
from granel.errors import InputError
from granel.files.importers import import_run
from granel.study.numbers import Numbers
from granel.study.on_run import KEY, study, study_plan

from tests.helpers import skip_without_lammps

SCRIPT = Path(__file__).resolve().parent / "data" / "lammps_dumps" / "in.user-silo"
LIGGGHTS = Path(__file__).resolve().parent / "data" / "liggghts_dumps"
#: a plan with few resamples, so the tests are quick (the statistics are the same code)
N_BOOT = 100


def _plan(run_path):
    with granel.load(run_path) as run:
        from dataclasses import replace

        return replace(study_plan(run), n_boot=N_BOOT, size_frames=2, element_sizes=(2.5, 5.0))


@pytest.fixture(scope="module")
def bundled(tmp_path_factory):
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        folder = tmp_path_factory.mktemp("bundled")
        run = folder / "push.h5"
        run.write_bytes(Path(path).read_bytes())
    plan = _plan(run)
    report = study(run, folder / "study", flow="shear", progress=False, plan=plan)
    return run, folder / "study", report, plan


def test_the_study_writes_its_report_figures_and_numbers(bundled):
    run, out, report, _ = bundled
    assert report == out / "report.html" and (out / "report.md").is_file()
    numbers = Numbers.load(out / "numbers.json")
    assert numbers.subject["flow"] == "shear" and numbers.subject["run"] == str(run.resolve())
    flow = numbers.flows[KEY]
    assert flow.steady is not None and flow.mu_inside and flow.coaxiality
    assert flow.arrest_time is None and flow.study_time is None
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert {"02_maps_cells.png", "04_principal_run.png", "07_coaxiality.png", "12_steady.png"} <= set(pngs)
    text = (out / "report.md").read_text()
    assert text.startswith("# granel study: the tests of Rycroft, Kamrin & Bazant (2009) on push.h5")
    assert "flow: shear, given (--flow shear)" in text and "04_principal_run.png" not in text.split("## Figures")[0]


def test_the_study_is_reproduces_analysis_of_the_same_frames(bundled):
    """One implementation: the study's numbers equal reproduce's code path (measure, tracers, analyse)
    applied to the same run."""
    from granel.lagrangian.tracers import Tracers
    from granel.measurement import CellGrid
    from granel.study.analysis import analyse
    from granel.study.on_run import Shear
    from granel.study.products import FlowData

    run_path, out, _, plan = bundled
    stored = json.loads((out / "analysis" / "numbers.json").read_text())
    with granel.load(run_path) as run:
        cells, boxes = granel.Measurement(CellGrid.for_box(run[0].box), blocks=(None, (2, 1, 2))).run(run)
        history = Tracers(spacing=5.0, start=0).compute(run, cells).history
        sizes = json.loads((out / "sizes" / "sizes.json").read_text())
        scenario = granel.Scenario.from_dict(run.metadata["scenario"])  # granel's push: its pusher is left out
        flow = FlowData(KEY, "push (shear)", None, run, cells, boxes, history,
                        boundary=scenario.flow_protocol().boundary(scenario), protocol=Shear())
        mine = analyse({KEY: flow}, plan, sizes).to_dict()
    stored.pop("subject")
    assert json.dumps(mine) == json.dumps(stored)


def test_stages_are_reused_and_a_second_run_is_refused(bundled, tmp_path):
    run, out, _, plan = bundled
    before = (out / "analysis" / "stage.json").read_text()
    study(run, out, flow="shear", progress=False, plan=plan)
    assert (out / "analysis" / "stage.json").read_text() == before, "every stage reused"
    other = tmp_path / "other.h5"
    other.write_bytes(run.read_bytes())
    with pytest.raises(InputError, match="holds the study of"):
        study(other, out, progress=False, plan=plan)


def test_a_given_steady_window_and_its_errors(bundled, tmp_path):
    run, _, _, plan = bundled
    with granel.load(run) as r:
        t = r.times
    report = study(run, tmp_path / "given", flow="shear", steady=f"{t[2]:g}:{t[-2]:g}", progress=False, plan=plan)
    numbers = Numbers.load(report.parent / "numbers.json")
    s = numbers.flows[KEY].steady
    assert (s.start, s.stop) == (2, len(t) - 1) and numbers.subject["steady"] == "given"
    with pytest.raises(InputError, match="--steady 100:200: the run has 0 frame"):
        study(run, tmp_path / "bad", steady="100:200", progress=False, plan=plan)
    with pytest.raises(InputError, match="expected auto or T0:T1"):
        study(run, tmp_path / "bad2", steady="soon", progress=False, plan=plan)


@pytest.fixture(scope="module")
def user_silo(tmp_path_factory):
    """The user's silo, drained for 6 tau: its default-precision dumps, imported with --input alone."""
    skip_without_lammps()
    from granel.simulation.engines.lammps_library import new_lammps

    folder = tmp_path_factory.mktemp("user-silo-study")
    lmp = new_lammps()
    for name, value in (("dir", f'string "{folder}"'), ("seed", "equal 3"), ("n", "equal 500"), ("top", "equal 24"),
                        ("boxtop", "equal 32"), ("settle", "equal 90000"), ("drain", "equal 60000")):
        lmp.command(f"variable {name} {value}")
    lmp.file(str(SCRIPT))
    lmp.close()
    run = folder / "silo.h5"
    import_run(run, str(folder / "silo.*.dump"), pairs=folder / "contacts.dump", script=SCRIPT)
    return folder, run


@pytest.mark.lammps
def test_granel_study_on_an_imported_lammps_silo(user_silo, tmp_path, capsys):
    from granel.cli import main

    folder, run = user_silo
    with granel.load(run) as r:
        assert r.particle_counts[-1] < r.particle_counts[0], "the silo drains"
        assert r.metadata["container"]["lo"] == [-5.0, None, 0.0]
    out = tmp_path / "study"
    assert main(["study", str(run), "--out", str(out), "--quiet"]) == 0
    assert "wrote" in capsys.readouterr().out
    numbers = Numbers.load(out / "numbers.json")
    assert numbers.subject["flow"] == "drain" and "particle count falls" in numbers.subject["flow_reason"]
    assert numbers.subject["engine"] == "import:lammps"
    flow = numbers.flows[KEY]
    assert flow.steady is not None, "a steady discharge"
    assert flow.mu_inside["median"]["value"] is not None and flow.coaxiality["readings"]
    assert flow.more["kinematics"]["D0_median"]["value"] > 0
    # the fluidity model's tests run on the user's drain too: this one is too small for them, and says so
    assert "the tests need 6 or more" in flow.more["fluidity"]["skipped"]
    assert "nonlocal fluidity model" in (out / "report.md").read_text()
    with xr.open_dataset(out / "measure" / "cells.nc") as cells:
        assert float(cells.x.min()) == pytest.approx(-3.75) and float(cells.z.min()) == pytest.approx(1.25), \
            "cells aligned with the walls and the base of the container, not with the box"
    text = (out / "report.md").read_text()
    assert "imported from LAMMPS dumps" in text and "container x=-5:5 z=0:" in text
    assert (out / "figures" / "12_steady.png").is_file() and (out / "figures" / "06_lagrangian.png").is_file()
    # one implementation: reproduce's code path on the same frames gives the same numbers
    from granel.lagrangian.tracers import Tracers
    from granel.measurement import CellGrid
    from granel.model.flows import flow_protocol
    from granel.study.analysis import analyse
    from granel.study.on_run import study_plan
    from granel.study.products import FlowData

    with granel.load(run) as r:
        cells, boxes = granel.Measurement(CellGrid.for_box(r[0].box), blocks=(None, (2, 1, 2))).run(r)
        history = Tracers(spacing=5.0, start=0).compute(r, cells).history
        sizes = json.loads((out / "sizes" / "sizes.json").read_text())
        mine = analyse({KEY: FlowData(KEY, "silo (drain)", None, r, cells, boxes, history,
                                      protocol=flow_protocol("drain"))}, study_plan(r), sizes).to_dict()
    stored = json.loads((out / "analysis" / "numbers.json").read_text())
    stored.pop("subject")
    assert json.dumps(mine) == json.dumps(stored)


@pytest.mark.lammps
def test_a_run_without_contacts_gets_the_kinematic_tests(user_silo, tmp_path):
    folder, _ = user_silo
    bare = tmp_path / "particles-only.h5"
    import_run(bare, str(folder / "silo.*.dump"), script=SCRIPT)
    with granel.load(bare) as r:
        assert int(np.max(r.contact_counts)) > 0, "the wall contacts remain"
    # without the particle contacts and the walls' columns: no stress at all
    only = tmp_path / "kinematic.h5"
    with granel.load(bare) as r:
        with granel.files.runfile.RunWriter(only, metadata=dict(r.metadata)) as w:
            for frame in r:
                w.append(granel.Frame(frame.time, frame.ids, frame.x, frame.v, frame.omega, frame.radius,
                                      frame.mass, frame.box))
    numbers = Numbers.load(study(only, tmp_path / "k", progress=False, plan=_plan(only)).parent / "numbers.json")
    flow = numbers.flows[KEY]
    assert flow.mu_inside is None and flow.coaxiality is None
    assert "no contact forces" in flow.more["stress_tests"]
    assert flow.more["kinematics"]["D0_median"]["value"] > 0
    text = (tmp_path / "k" / "report.md").read_text()
    assert "cannot tell: the run has no contact forces, and the stress tests need them" in text
    assert "the run has no contacts: only the kinematic tests" in text


def test_granel_study_on_a_liggghts_run(tmp_path):
    from tests.io.test_import_liggghts import DT, PAIR_KEYWORDS, WALL_KEYWORDS

    run = tmp_path / "liggghts.h5"
    import_run(run, sorted(LIGGGHTS.glob("part.*")), LIGGGHTS / "pair.*.dump", [LIGGGHTS / "wall.*.dump"], dt=DT,
               source="liggghts", liggghts={"pair_keywords": PAIR_KEYWORDS, "wall_keywords": WALL_KEYWORDS})
    with granel.load(run) as r:
        t = r.times
    short = tmp_path / "short.h5"  # three snapshots: too few for any steady window to be detected
    with granel.load(run) as r, granel.files.runfile.RunWriter(short, metadata=dict(r.metadata)) as w:
        for k in range(3):
            w.append(r[k])
    with pytest.raises(InputError, match=r"3 frames .* too few to detect a steady window.*--steady T0:T1"):
        study(short, tmp_path / "short", progress=False, plan=_plan(short))
    report = study(run, tmp_path / "study", steady=f"{t[0]:g}:{t[-1]:g}", progress=False, plan=_plan(run))
    numbers = Numbers.load(report.parent / "numbers.json")
    assert numbers.subject["engine"] == "import:liggghts" and numbers.subject["flow"] == "shear"
    assert numbers.flows[KEY].steady.n_frames == len(t)
    assert "imported from LIGGGHTS dumps" in (tmp_path / "study" / "report.md").read_text()
    assert (tmp_path / "study" / "figures" / "02_maps_cells.png").is_file()


@pytest.mark.skipif(__import__("shutil").which("liggghts") is None,
                    reason="LIGGGHTS is not installed (Debian: apt-get install liggghts)")
def test_granel_study_on_liggghts_dumps_at_its_default_precision(tmp_path):
    """LIGGGHTS run here on the data's input without its dump_modify format lines (floats at %g): the
    import, the measured phi within what six digits allow of the stored full-precision run, and a report."""
    import os
    import shutil
    import subprocess

    from granel.measurement import CellGrid
    from tests.io.test_import_liggghts import DT, PAIR_KEYWORDS, WALL_KEYWORDS

    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(LIGGGHTS / "bottom.stl", folder)
    script = [t for t in (LIGGGHTS / "in.granel-dumps").read_text().splitlines(keepends=True)
              if not t.startswith("dump_modify")]
    (folder / "in.default").write_text("".join(script))
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_plm": "isolated", "OMPI_MCA_btl_vader_single_copy_mechanism": "none"}
    done = subprocess.run(["liggghts", "-in", "in.default", "-log", "none"], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=300)
    if done.returncode != 0 or not (folder / "part.3000.dump").is_file():
        pytest.skip(f"liggghts does not run here: {(done.stdout + done.stderr)[-300:]}")
    options = {"pair_keywords": PAIR_KEYWORDS, "wall_keywords": WALL_KEYWORDS}
    run = tmp_path / "default.h5"
    import_run(run, sorted(folder.glob("part.*.dump")), folder / "pair.*.dump", [folder / "wall.*.dump"], dt=DT,
               source="liggghts", liggghts=options)
    full = tmp_path / "full.h5"
    import_run(full, sorted(LIGGGHTS.glob("part.*")), LIGGGHTS / "pair.*.dump", [LIGGGHTS / "wall.*.dump"], dt=DT,
               source="liggghts", liggghts=options)
    fields = []
    for path in (run, full):
        with granel.load(path) as r:
            grid = CellGrid.for_box(r[0].box)
            fields.append(granel.Measurement(grid).run(r)[0])
            box = r[0].box
    delta = float(np.linalg.norm(5e-6 * np.maximum(np.abs(box.lo), np.abs(box.hi))))
    cx, cy, cz = grid.cell
    assert np.nanmax(np.abs(fields[0].phi.values - fields[1].phi.values)) <= 2 * (cx * cy + cy * cz + cx * cz) * delta / grid.cell_volume
    with granel.load(run) as r:
        t = r.times
    report = study(run, tmp_path / "study", steady=f"{t[0]:g}:{t[-1]:g}", progress=False, plan=_plan(run))
    assert "imported from LIGGGHTS dumps" in (report.parent / "report.md").read_text()


def test_auto_takes_the_protocol_of_a_run_granel_simulated_and_the_choices_come_from_the_registry():
    """The bundled run, a push granel simulated, is studied as its own protocol (it loses no particle,
    so without its scenario --flow auto takes it as a shear flow); --flow offers every registered flow."""
    from granel.model.flows import FLOW_PROTOCOLS, Push
    from granel.study.on_run import FLOW_CHOICES, _scenario_of, flow_of

    assert FLOW_CHOICES == ("auto", *FLOW_PROTOCOLS, "shear")
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            protocol, why = flow_of(run, "auto", scenario=_scenario_of(run))
            assert isinstance(protocol, Push) and why == "auto: the run's own scenario (protocol.flow = push)"
            imported, why = flow_of(run, "auto")
            assert imported.name == "shear" and "no discharge" in why
