"""The study's folders, state files and odd runs (issue 32, part 3): ``granel study``, ``granel reproduce``
and ``granel figures`` remove only the files granel wrote, a damaged ``study.json`` or
``reproduction.json`` is one line naming it and the fix, a flow protocol the run contradicts is refused,
a run with nothing to draw for a figure still gets its report (the figure said missing, and why), and
names with mathtext markup, or a uniformly sheared block, do not crash the figures.

The runs are small ones made from the bundled example (granel's push, 1,940 particles, 11 frames): a
shallow layer of it, the packing at rest, a block sheared uniformly, a discharge (particles removed at
the base, nothing rising), and a copy whose file name holds ``$`` signs."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from functools import partial
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import granel
from granel.study.on_run import study, study_plan
from granel.study.stages import StageStore

from .conftest import _subset, assert_no_traceback, assert_refused, cli, isolated

#: the study's statistics, cut down so that a case takes seconds (the same code)
N_BOOT = 100
#: seconds a study of one of these runs may take (5 to 20 s on 2 idle cores)
CASE_TIME = 180


def _frames(path):
    with granel.load(path) as run:
        return [run[k] for k in range(len(run))]


def _write(path, frames):
    with granel.RunWriter(path) as writer:
        for frame in frames:
            writer.append(frame)
    return path


def _with(frame, *, v=None, time=None, x=None, box=None):
    return granel.Frame(frame.time if time is None else time, frame.ids, frame.x if x is None else x,
                        frame.v if v is None else v, frame.omega, frame.radius, frame.mass,
                        frame.box if box is None else box, frame.contacts)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The example run and the odd runs made from it (module-wide; each case copies what it changes)."""
    folder = tmp_path_factory.mktemp("study-inputs")
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        example = folder / "example.h5"
        shutil.copy(path, example)
    frames = _frames(example)
    first = frames[0]
    low = first.ids[first.x[:, 2] < 2.0]  # a layer 2.5 d tall: no 5d box is filled
    shallow = _write(folder / "shallow.h5", [_subset(f, np.isin(f.ids, low)) for f in frames])
    resting = _write(folder / "resting.h5", [_with(first, v=np.zeros_like(first.v), time=0.2 * k)
                                             for k in range(len(frames))])
    # a block sheared uniformly: v_x = 0.1 z, the packing's contacts as they are (no velocity fluctuations)
    shear_v = np.zeros_like(first.v)
    shear_v[:, 0] = 0.1 * first.x[:, 2]
    sheared = _write(folder / "sheared.h5", [_with(first, v=shear_v, time=0.2 * k) for k in range(len(frames))])
    # a discharge: the lowest particles near the middle leave, 40 a frame; nothing rises
    order = np.argsort(np.abs(first.x[:, 0]) + first.x[:, 2])
    rest_v = 1e-3 * np.random.default_rng(0).normal(size=first.v.shape)
    drain = _write(folder / "drain.h5", [_subset(_with(first, v=rest_v, time=0.2 * k),
                                                 ~np.isin(np.arange(len(first)), order[:40 * k]))
                                         for k in range(len(frames))])
    dollars = folder / "rest$_$1.h5"  # "$_$": mathtext that does not parse
    shutil.copy(resting, dollars)
    return {"folder": folder, "example": example, "shallow": shallow, "resting": resting,
            "sheared": sheared, "drain": drain, "dollars": dollars}


def _plan(run_path):
    with granel.load(run_path) as run:
        return replace(study_plan(run), n_boot=N_BOOT, size_frames=2, element_sizes=(2.5, 5.0))


def _study(run_path, out, **kwargs):
    """``study`` with the cut-down plan, in a forked child (:func:`isolated`): the report's path."""
    return str(study(run_path, out, progress=False, plan=_plan(run_path), **kwargs))


# ---------------------------------------------------------------------------
# A rerun removes only what granel wrote
# ---------------------------------------------------------------------------


def _place_user_files(out: Path) -> dict[Path, str]:
    mine = {out / "figures" / "my-notes.txt": "notes on the figures\n", out / "figures" / "my-plot.png": "a plot\n",
            out / "measure" / "my-notes.txt": "notes on the fields\n", out / "analysis" / "draft.md": "draft\n"}
    for path, text in mine.items():
        path.write_text(text)
    (out / "figures" / "mine").mkdir()
    (out / "figures" / "mine" / "a.txt").write_text("kept\n")
    mine[out / "figures" / "mine" / "a.txt"] = "kept\n"
    return mine


def test_a_rerun_with_another_steady_window_keeps_the_users_files(runs, tmp_path):
    run = runs["resting"]
    out = tmp_path / "study"
    with granel.load(run) as r:
        t = r.times
    first = isolated(_study, run, out, timeout=CASE_TIME)
    assert_no_traceback(first)
    assert first.status == 0, first.stderr
    before = {p.name: p.stat().st_mtime_ns for p in (out / "figures").glob("*.png")}
    mine = _place_user_files(out)
    again = isolated(partial(_study, steady=f"{t[1]:g}:{t[-1]:g}"), run, out, timeout=CASE_TIME)  # new inputs
    for path, text in mine.items():  # (removed before, with the stage folders, by the measure stage's rerun)
        assert path.is_file() and path.read_text() == text, f"{path} was removed or changed by the rerun"
    assert_no_traceback(again)
    assert again.status == 0, again.stderr
    manifest = json.loads((out / "figures" / "stage.json").read_text())
    assert "my-notes.txt" not in manifest["written"] and "my-plot.png" not in manifest["written"]
    redrawn = {p.name: p.stat().st_mtime_ns for p in (out / "figures").glob("*.png") if p.name in before}
    assert redrawn and all(redrawn[n] != before[n] for n in redrawn), "granel's own figures were not redrawn"
    assert "my-plot.png" not in (out / "report.md").read_text()


class _Stage:
    def __init__(self, names=("out.txt",), extra=()):
        self.names, self.extra, self.calls = names, extra, 0

    def __call__(self, folder, resume):
        self.calls += 1
        for name in (*self.names, *self.extra):
            (folder / name).write_text(f"call {self.calls}\n")
        return list(self.names)


def test_a_stage_rerun_forced_or_with_new_inputs_keeps_the_users_files(tmp_path):
    """What ``granel reproduce`` (new inputs) and ``granel figures`` (force) do to a stage folder."""
    store = StageStore(tmp_path)
    first = store.run("figures", {"a": 1}, _Stage(("a.png", "b.png"), extra=("scratch.tmp",)))
    (first.folder / "mine.png").write_text("my own plot\n")
    (first.folder / "notes").mkdir()
    (first.folder / "notes" / "n.txt").write_text("n\n")
    store.run("figures", {"a": 1}, _Stage(("a.png",)), force=True)  # granel figures: a redraw
    assert (first.folder / "mine.png").read_text() == "my own plot\n"
    assert (first.folder / "notes" / "n.txt").read_text() == "n\n"
    assert not (first.folder / "b.png").exists() and not (first.folder / "scratch.tmp").exists()
    store.run("figures", {"a": 2}, _Stage(("c.png",)))  # new inputs
    assert (first.folder / "mine.png").read_text() == "my own plot\n"
    assert sorted(p.name for p in first.folder.iterdir()) == ["c.png", "mine.png", "notes", "stage.json"]


def test_an_interrupted_stage_is_cleared_of_granels_files_only(tmp_path):
    """A stage killed before its manifest: what appeared after it started is granel's, the rest stays."""
    store = StageStore(tmp_path)
    folder = tmp_path / "measure"
    folder.mkdir()
    (folder / "mine.txt").write_text("mine\n")

    def killed(folder, resume):
        (folder / "cells.nc.123-abc.part").write_text("half\n")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        store.run("measure", {"a": 1}, killed)
    result = store.run("measure", {"a": 2}, _Stage(("cells.nc",)))
    assert sorted(p.name for p in result.folder.iterdir()) == ["cells.nc", "mine.txt", "stage.json"]


def test_a_record_naming_files_outside_the_stage_removes_nothing_there(tmp_path):
    """A crafted manifest cannot make granel remove files beside or above the stage's folder."""
    store = StageStore(tmp_path)
    first = store.run("figures", {"a": 1}, _Stage())
    victim = tmp_path / "precious.txt"
    victim.write_text("keep\n")
    record = json.loads((first.folder / "stage.json").read_text())
    record["written"] = ["../precious.txt", "..", "/etc/passwd", str(victim)]
    record["products"]["../precious.txt"] = {"size": 5, "sha256": "0" * 64}
    (first.folder / "stage.json").write_text(json.dumps(record))
    store.run("figures", {"a": 2}, _Stage())
    assert victim.read_text() == "keep\n"


# ---------------------------------------------------------------------------
# A damaged study.json or reproduction.json: one line naming it and the fix
# ---------------------------------------------------------------------------

DAMAGED_MARKERS = {"truncated": '{"run": "/x', "not json": "\x00\xffgarbage", "a list": "[1, 2]",
                   "run a number": '{"run": 5}', "empty": ""}


@pytest.mark.parametrize("how", sorted(DAMAGED_MARKERS))
def test_a_damaged_study_json_is_one_line(runs, tmp_path, how):
    out = tmp_path / "study"
    out.mkdir()
    (out / "study.json").write_text(DAMAGED_MARKERS[how])
    line = assert_refused(cli("study", runs["resting"], "--out", out, "-q", timeout=30), "study.json")
    assert "remove" in line or "another --out" in line, line


DAMAGED_REPRODUCTIONS = {"truncated": '{"size": "de', "not json": "\x00\xff", "a list": "[1]",
                         "size a list": '{"size": ["demo"]}', "unknown size": '{"size": "huge"}',
                         "plan a number": '{"size": "demo", "plan": 5}',
                         "plan with other keys": '{"size": "demo", "plan": {"bogus": 1}}',
                         "flows a number": '{"size": "demo", "flows": 3}',
                         "unknown flow": '{"size": "demo", "flows": ["sideways"]}'}


@pytest.mark.parametrize("command", ["figures", "reproduce"])
@pytest.mark.parametrize("how", sorted(DAMAGED_REPRODUCTIONS))
def test_a_damaged_reproduction_json_is_one_line(tmp_path, how, command):
    out = tmp_path / "repro"
    out.mkdir()
    (out / "reproduction.json").write_text(DAMAGED_REPRODUCTIONS[how])
    argv = ("figures", out) if command == "figures" else ("reproduce", "--size", "demo", "--out", out, "-q")
    line = assert_refused(cli(*argv, timeout=30), "reproduction.json")
    assert "remove" in line or "another --out" in line, line


def test_a_removed_marker_is_recognised_from_the_stages(runs, tmp_path):
    """The fix the error names works: without its marker, a study's folder is known by its stages."""
    out = tmp_path / "study"
    first = isolated(_study, runs["shallow"], out, timeout=CASE_TIME)
    assert_no_traceback(first)
    (out / "study.json").write_text("{")
    assert_refused(cli("study", runs["shallow"], "--out", out, "-q", timeout=30), "study.json")
    (out / "study.json").unlink()
    again = isolated(_study, runs["shallow"], out, timeout=CASE_TIME)
    assert_no_traceback(again)
    assert again.status == 0, again.stderr
    assert json.loads((out / "study.json").read_text())["run"] == str(runs["shallow"].resolve())
    other = tmp_path / "other.h5"
    shutil.copy(runs["shallow"], other)
    (out / "study.json").unlink()
    assert_refused(cli("study", other, "--out", out, "-q", timeout=30), "the study of")


# ---------------------------------------------------------------------------
# A flow protocol the run contradicts
# ---------------------------------------------------------------------------


def test_flow_push_on_a_discharge_is_refused_with_what_was_measured(runs, tmp_path):
    line = assert_refused(cli("study", runs["drain"], "--out", tmp_path / "s", "--flow", "push", "-q", timeout=30),
                          "--flow push", "1940", "1540", "rising")
    assert "--flow drain" in line
    assert not (tmp_path / "s").exists()


def test_flow_push_on_a_push_is_accepted(runs):
    from granel.study.on_run import flow_of

    with granel.load(runs["example"]) as run:
        protocol, why = flow_of(run, "push")
    assert protocol.name == "push" and why.startswith("given")


def test_flow_push_on_a_run_that_loses_particles_but_has_a_rising_floor_is_accepted(runs, tmp_path):
    """What refuses a push is the pair: particles leaving, and nothing rising as a pusher's floor does."""
    from granel.study.on_run import flow_of

    frames = _frames(runs["drain"])
    lifted = []
    for frame in frames:
        v = frame.v.copy()
        v[:40] = (0.0, 0.0, 0.2)  # a floor of 40 particles pushed upward at 0.2 d/tau
        lifted.append(_with(frame, v=v))
    path = _write(tmp_path / "pushed.h5", lifted)
    with granel.load(path) as run:
        assert flow_of(run, "push")[0].name == "push"


def test_flow_drain_with_a_given_window_on_a_run_that_loses_no_particle_warns(runs):
    from granel.study.on_run import flow_of

    with granel.load(runs["resting"]) as run, pytest.warns(UserWarning, match="--flow drain: the particle count stays"):
        assert flow_of(run, "drain", steady_given=True)[0].name == "drain"


def test_flow_drain_on_a_run_that_loses_no_particle_is_refused(runs, tmp_path):
    assert_refused(cli("study", runs["resting"], "--out", tmp_path / "s", "--flow", "drain", "-q", timeout=30),
                   "--flow drain", "1940", "--flow shear")


# ---------------------------------------------------------------------------
# Nothing to draw for a figure: the report still comes, the figure said missing and why
# ---------------------------------------------------------------------------


def _missing(report_md: str) -> str:
    return report_md.split("## Figures", 1)[1]


def test_a_shallow_packing_gets_its_report_with_the_figure_said_missing(runs, tmp_path):
    out = tmp_path / "study"
    outcome = isolated(_study, runs["shallow"], out, timeout=CASE_TIME)
    assert_no_traceback(outcome)
    assert outcome.status == 0 and (out / "report.html").is_file(), outcome.value
    figures = _missing((out / "report.md").read_text())
    assert "04_principal_run.png" in figures and "not drawn" in figures and "phi > 0.3" in figures
    assert "principal_figure" not in (out / "report.md").read_text()
    assert "04_principal_run.png" in (out / "report.html").read_text()
    assert not (out / "figures" / "04_principal_run.png").exists()


def test_a_packing_at_rest_gets_its_report_with_the_figures_said_missing(runs, tmp_path):
    out = tmp_path / "study"
    with granel.load(runs["resting"]) as r:
        t = r.times
    outcome = isolated(partial(_study, steady=f"{t[1]:g}:{t[-1]:g}"), runs["resting"], out, timeout=CASE_TIME)
    assert_no_traceback(outcome)
    assert outcome.status == 0 and (out / "report.html").is_file(), outcome.value
    figures = _missing((out / "report.md").read_text())
    assert "11_mu_I.png" in figures and "not drawn" in figures
    assert "_figure" not in figures


# ---------------------------------------------------------------------------
# Names with mathtext markup; a block sheared uniformly
# ---------------------------------------------------------------------------


def test_a_run_named_with_dollar_signs_is_drawn_with_its_name(runs, tmp_path):
    out = tmp_path / "study"
    outcome = isolated(_study, runs["dollars"], out, timeout=CASE_TIME)
    assert_no_traceback(outcome)
    assert outcome.status == 0 and (out / "report.html").is_file(), outcome.value
    assert "rest$_$1.h5" in (out / "report.md").read_text()


def test_markup_in_a_label_is_escaped_for_matplotlib():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from granel.study.drawing import plain_text

    for name in ("run$_$1", "a$\\frac$b", "cost $5 or $6", "back\\$slash$", "50%_{x}^y"):
        fig = Figure()
        text = fig.subplots().set_title(plain_text(name))
        fig.canvas.draw()  # parses the title: raised ValueError for the first two before
        assert text.get_text() == plain_text(name)
        assert not text._preprocess_math(text.get_text())[1], name  # drawn as text, not mathtext
        assert text._preprocess_math(text.get_text())[0] == name


def test_a_uniformly_sheared_block_gets_its_report(runs, tmp_path):
    out = tmp_path / "study"
    outcome = isolated(_study, runs["sheared"], out, timeout=CASE_TIME)
    assert_no_traceback(outcome)
    assert outcome.status == 0 and (out / "report.html").is_file(), outcome.value
