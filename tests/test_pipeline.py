"""One study pipeline (granel.study.pipeline): ``granel reproduce`` and ``granel study`` run the same
Pipeline, in one order of stages; an engine that needs no launcher is simulated in process; a
reproduction killed during a launched simulation leaves no process behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import pytest

from granel.study.pipeline import Pipeline, PipelineResult
from granel.study.stages import StageResult

from tests.helpers import skip_without_lammps


def _record_stages(monkeypatch, tmp_path) -> list[str]:
    """Pipeline.stage and Pipeline.report replaced by a recorder (no stage computes): the names, in order."""
    names: list[str] = []

    def stage(self, name, note, inputs, compute, **kwargs):
        self.reporter.start(name, note)
        names.append(name)
        result = StageResult(name, tmp_path / name, ("run.h5", "scenario.toml", "run.h5.packing", "cells.nc",
                                                     "boxes.nc", "tracers.nc", "sizes.json", "numbers.json"),
                             f"digest-{name}", False, 0.0, 0.0)
        self.done[name] = result
        return result

    monkeypatch.setattr(Pipeline, "stage", stage)
    monkeypatch.setattr(Pipeline, "report", lambda self, analysis, figures, results: names.append("report")
                        or tmp_path / "report.html")
    return names


def _no_run_file(tmp_path):
    """reproduce's _from_simulation without a run file to read."""
    from granel.study.element_steps import FlowFiles

    def fill(flow, sim):
        flow.files = FlowFiles(tmp_path / "run.h5", "drain")
        return sim

    return fill


def test_reproduce_and_study_run_the_same_pipeline_in_one_order(monkeypatch, tmp_path):
    """Both front-ends call Pipeline.run; stripped of reproduce's simulation stages and of the flows'
    keys, their stages are one sequence."""
    from granel.study import on_run, reproduce as rep

    runs = []
    original = Pipeline.run

    def run(self, flows, **kwargs):
        runs.append([f.key for f in flows])
        return original(self, flows, **kwargs)

    monkeypatch.setattr(Pipeline, "run", run)
    names = _record_stages(monkeypatch, tmp_path)
    monkeypatch.setattr(rep, "_from_simulation", _no_run_file(tmp_path))
    rep.reproduce("demo", tmp_path / "repro", flows=["tall-drain"], progress=False)
    reproduced = list(names)
    names.clear()
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        on_run.study(path, tmp_path / "study", progress=False)
    assert runs == [["tall-drain"], [on_run.KEY]]
    assert reproduced == ["sim-tall-drain", "measure-tall-drain", "tracers-tall-drain", "sizes", "analysis",
                          "figures", "report"]
    assert [n.removesuffix("-tall-drain") for n in reproduced if not n.startswith("sim-")] == names


def test_the_pipeline_result_lists_stages_by_kind(monkeypatch, tmp_path):
    """Simulations first, then every flow's measure, then every flow's tracers (the report's stage times
    as reproduce has always listed them), whatever order they ran in."""
    from granel.study import reproduce as rep

    _record_stages(monkeypatch, tmp_path)
    monkeypatch.setattr(rep, "_from_simulation", _no_run_file(tmp_path))
    seen = {}
    original = Pipeline.run

    def run(self, flows, **kwargs):
        seen["result"] = original(self, flows, **kwargs)
        return seen["result"]

    monkeypatch.setattr(Pipeline, "run", run)
    rep.reproduce("demo", tmp_path / "r", progress=False)
    result: PipelineResult = seen["result"]
    assert [r.name for r in result.results] == [
        "sim-tall-drain", "sim-wide-drain", "sim-push", "measure-tall-drain", "measure-wide-drain", "measure-push",
        "tracers-tall-drain", "tracers-wide-drain", "tracers-push", "sizes", "analysis", "figures"]


def test_a_native_reproduction_simulates_in_process(monkeypatch, tmp_path):
    """The native engine needs no launcher: its simulation stage calls the driver here, no subprocess."""
    import granel.simulation.driver as driver
    from granel.simulation.engines.native import NativeEngine
    from granel.study.plans import FLOWS, PLANS, flow_scenario
    from granel.study.reproduce import Options
    from granel.study.simulation_stage import runs_in_process, simulation_stage

    def no_subprocess(*args, **kwargs):
        raise AssertionError(f"a subprocess was started: {args}")

    for name in ("Popen", "run", "call", "check_call", "check_output"):
        monkeypatch.setattr(subprocess, name, no_subprocess)
    monkeypatch.setattr(os, "fork", no_subprocess)
    from granel.simulation.engines.native import warmup

    monkeypatch.setattr(warmup, "start", lambda: None)  # the engine's own numba-cache helper, not a launch
    calls = []
    bundled = Path(str(resources.files("granel") / "data" / "example-push.h5"))

    def simulate(scenario, engine, out, **kwargs):
        calls.append((scenario.name, type(engine), kwargs))
        Path(out).write_bytes(bundled.read_bytes())
        for suffix in (".packing", ".packing.json"):
            Path(str(out) + suffix).write_text("{}")
        return SimpleNamespace(fill="filled 1940 particles", particle_steps_per_second=0.0, deleted=0)

    monkeypatch.setattr(driver, "simulate", simulate)
    assert runs_in_process("native", 4) and runs_in_process("lammps", 1) and not runs_in_process("lammps", 2)
    plan = PLANS["demo"]
    scenario = flow_scenario(FLOWS[0], plan)
    options = Options(engine="native", np=2, progress=False)
    folder = tmp_path / "sim-tall-drain"
    folder.mkdir()
    products = simulation_stage(FLOWS[0].label, scenario, options, None)(folder, False)
    assert products == ["run.h5", "scenario.toml", "run.h5.packing", "run.h5.packing.json"]
    assert len(calls) == 1 and calls[0][1] is NativeEngine and calls[0][0] == scenario.name
    assert calls[0][2] == {"resume": False, "packing": None, "progress": False}


def _marked(mark: str) -> list[int]:
    """The processes whose environment carries ``mark``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if mark.encode() in (entry / "environ").read_bytes():
                state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    found.append(int(entry.name))
        except OSError:
            continue
    return found


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="reads /proc")
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_killed_reproduction_leaves_no_launched_simulation(tmp_path, how):
    """``granel reproduce --np 2`` (LAMMPS on 2 ranks: its simulation under mpiexec, a child) killed during
    its first simulation: SIGKILL (nothing of it runs), SIGTERM (its default), SIGINT (Ctrl-C); the
    child, mpiexec and its ranks go too."""
    skip_without_lammps()
    mark = f"GRANEL_TEST_{uuid.uuid4().hex}"
    env = {**os.environ, mark: "1"}
    parent = subprocess.Popen([sys.executable, "-m", "granel.cli", "reproduce", "--size", "demo", "--out",
                               str(tmp_path / "r"), "--np", "2", "--flows", "tall-drain", "--quiet"], env=env,
                              start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(_marked(mark)) < 5:  # reproduce, granel run, mpiexec, its proxy, ranks
            time.sleep(0.2)
        assert parent.poll() is None and len(_marked(mark)) >= 5, "the simulation did not start"
        time.sleep(1.0)
        os.kill(parent.pid, how)
        parent.wait(timeout=30)
        deadline = time.time() + 30
        while time.time() < deadline and _marked(mark):
            time.sleep(0.2)
        assert _marked(mark) == [], "a process of the killed reproduction is still running"
    finally:
        for pid in _marked(mark):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
