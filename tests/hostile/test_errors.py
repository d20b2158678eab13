"""Errors: every bad input, bad file or failing engine reaches the user as one line, never a traceback;
validation catches what it used to miss."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import granel
from granel.errors import InputError
from granel.model.frame import FrameError
from granel.model.scenario import ScenarioError, preset

from tests.helpers import sigint_as_default
from .conftest import Unchanged, assert_api_refused, assert_no_traceback, assert_refused, cli, isolated
from .damage import delete_dataset, flip_byte

# ---------------------------------------------------------------------------
# Bad files, for every command that reads one
# ---------------------------------------------------------------------------

READERS = {
    "measure": lambda w, f: ("measure", f, "--out", w / "o.nc", "-q"),
    "tracers-run": lambda w, f: ("tracers", f, "--fields", w / "fields.nc", "--out", w / "o.nc", "-q"),
    "tracers-fields": lambda w, f: ("tracers", w / "run.h5", "--fields", f, "--out", w / "o.nc", "-q"),
    "plot": lambda w, f: ("plot", f, "--out", w / "o.png"),
    "check": lambda w, f: ("check", f, "-q"),
    "run-packing": lambda w, f: ("run", "tall-silo", "--packing", f, "--out", w / "o.h5", "-q"),
    "run-scenario": lambda w, f: ("run", f, "--out", w / "o.h5", "-q"),
}


def _bad_input(work, kind):
    if kind == "directory":
        (work / "adir.h5").mkdir()
        return work / "adir.h5"
    if kind == "missing":
        return work / "nothing-here.h5"
    if kind == "empty":
        (work / "empty.h5").write_bytes(b"")
        return work / "empty.h5"
    if kind == "text":
        (work / "text.h5").write_text("not a granel file\n")
        return work / "text.h5"
    if kind == "wrong-kind":  # a fields file where a run is wanted, a run where fields are wanted
        return work / "fields.nc"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["directory", "missing", "empty", "text", "wrong-kind"])
@pytest.mark.parametrize("command", sorted(READERS))
def test_bad_input_file_is_one_line(work, command, kind):
    bad = _bad_input(work, kind)
    if kind == "wrong-kind" and command in ("tracers-fields", "plot"):
        bad = work / "run.h5"
    outcome = cli(*READERS[command](work, bad))
    if command == "run-packing" and kind in ("empty", "text", "wrong-kind"):
        # a packing is the engine's own checkpoint format; LAMMPS's refusal must still be one line
        assert_no_traceback(outcome)
        assert outcome.status == 2, outcome.stderr
        return
    assert_refused(outcome)


@pytest.mark.parametrize("dataset", ["particles/v", "particles/id", "contacts/force", "frames/time", "frames/box_lo"])
@pytest.mark.parametrize("command", ["measure", "check"])
def test_missing_dataset_is_named(work, dataset, command):
    damaged = delete_dataset(work / "run.h5", work / "d.h5", dataset)
    outcome = cli(*READERS[command](work, damaged))
    assert_refused(outcome, dataset)


def test_corrupt_chunk_is_one_line_naming_the_frame(work):
    """A flipped byte in compressed particle data fails its checksum: the frame is named."""
    size = os.path.getsize(work / "run.h5")
    hits = 0
    for offset in np.linspace(0.2, 0.95, 6) * size:
        damaged = flip_byte(work / "run.h5", work / "c.h5", int(offset))
        outcome = cli("measure", damaged, "--out", work / "o.nc", "--overwrite", "-q")
        assert_no_traceback(outcome)
        if outcome.status:
            line = assert_refused(outcome)
            hits += "frame" in line
    assert hits >= 1


def test_permission_and_path_errors_are_one_line(work):
    (work / "afile").write_text("x")
    cases = [("measure", work / "run.h5", "--out", work / "afile" / "o.nc", "-q"),   # a file as a folder
             ("measure", work / "run.h5", "--out", work / "no" / "such" / "o.nc", "-q"),
             ("measure", work / "run.h5", "--out", "/proc/granel-test.nc", "-q"),  # a place no one may write
             ("example", work / "afile" / "x.h5"),
             ("run", "tall-silo", "--out", work / "no" / "r.h5", "-q")]
    for argv in cases:
        assert_refused(cli(*argv))


def test_engine_refusals_are_one_line(work):
    """LAMMPS's own exceptions (here: a checkpoint that is not one) come through as EngineError."""
    bogus = work / "bogus.packing"
    bogus.write_bytes(b"\0" * 100)
    outcome = cli("run", "tall-silo", "--packing", bogus, "--out", work / "o.h5", "-q")
    assert_no_traceback(outcome)
    assert outcome.status == 2


def test_ctrl_c_is_one_line_and_leaves_inputs(work):
    """SIGINT during a measurement: exit 130, one line, no traceback, the run untouched, no output."""
    kept = Unchanged(work / "run.h5")
    # the run's 11 frames, each 200 times: minutes of measuring (11 frames alone took under a second on a
    # fresh clone, and the measurement ended before the signal came; 60 times each, 660 frames at 20-25
    # frames/s, ended before the 30 s wait on an unloaded machine here). The signal comes within 30 s.
    frames = ",".join(str(k % 11) for k in range(2200))
    cmd = [sys.executable, "-m", "granel.cli", "measure", str(work / "run.h5"), "--out", str(work / "o.nc"),
           "--cell", "0.5", "8", "0.5", "--frames", frames]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_as_default)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # wait for the progress bar: the measurement has started
        time.sleep(0.2)
        if proc.poll() is not None:
            break
        if os.path.exists(work) and any(p.endswith(".part") for p in os.listdir(work)):
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err  # the measurement takes far longer than the wait
    assert "Traceback" not in err
    if proc.returncode == 130:
        assert "granel: interrupted" in err
        assert not (work / "o.nc").exists()
    kept.check()


# ---------------------------------------------------------------------------
# Validation that used to miss
# ---------------------------------------------------------------------------


def _frame(**changes):
    args = dict(time=0.0, ids=[1, 2], x=[[0.5, 0.5, 0.5], [1.5, 0.5, 0.5]], v=np.zeros((2, 3)), omega=np.zeros((2, 3)),
                radius=[0.5, 0.5], mass=[1.0, 1.0], box=granel.Box([0, 0, 0], [4, 4, 4]))
    args.update(changes)
    return granel.Frame(**args)


FRAME_CASES = {
    "one NaN component in x": lambda: _frame(x=[[0.5, np.nan, 0.5], [1.5, 0.5, 0.5]]),
    "one inf component in v": lambda: _frame(v=[[0, 0, 0], [0, np.inf, 0]]),
    "NaN in a box bound": lambda: _frame(box=granel.Box([0, np.nan, 0], [4, 4, 4])),
    "a box bound that is text": lambda: _frame(box=granel.Box("abc", [4, 4, 4])),
    "periodic as strings": lambda: granel.Box([0, 0, 0], [1, 1, 1], ["no", "no", "no"]),
    "periodic as 2": lambda: granel.Box([0, 0, 0], [1, 1, 1], [2, 0, 0]),
    "uint64 id above 2^63": lambda: _frame(ids=np.array([1, 2**63 + 5], dtype=np.uint64)),
    "float id above 2^63": lambda: _frame(ids=np.array([1.0, 1e19])),
    "NaN id": lambda: _frame(ids=np.array([1.0, np.nan])),
    "string ids": lambda: _frame(ids=np.array(["a", "b"])),
    "huge Python int id": lambda: _frame(ids=[1, 10**30]),
}


@pytest.mark.parametrize("case", sorted(FRAME_CASES))
def test_frame_validation(case):
    assert_api_refused(isolated(FRAME_CASES[case]), FrameError)


SCENARIO_CASES = {
    "seed 2^31": dict(seed=2**31),
    "seed 2^40": dict(seed=2**40),
    "seed 0": dict(seed=0),
    "kn 1e308": dict(material__kn=1e308),
    "density 1e308": dict(material__density=1e308),
    "density 1e-308": dict(material__density=1e-308),
    "gamma_n 1e200": dict(material__gamma_n=1e200),
    "dt 1e-300": dict(material__dt=1e-300),
}


@pytest.mark.parametrize("case", sorted(SCENARIO_CASES))
def test_scenario_validation_names_the_key(case):
    changes = SCENARIO_CASES[case]
    key = next(iter(changes)).split("__")[-1]
    outcome = isolated(lambda: preset("tall-silo", "demo").replace(**changes) and None)
    message = assert_api_refused(outcome, ScenarioError)
    assert key in message.split(":")[0], message  # blamed on the right key


@pytest.mark.parametrize("block", [(1.5, 1, 1), (2, 1), (0, 1, 1), (True, 1, 1), ("2", 1, 2)])
def test_block_must_be_whole_cells(work, block):
    from granel.measurement import CellGrid

    def measure():
        with granel.load(work / "run.h5") as run:
            frame = run[0]
        granel.measure(frame, CellGrid.for_box(frame.box), block=block)

    assert_api_refused(isolated(measure), InputError, "block")


def test_block_stride_needs_block(work):
    outcome = cli("measure", work / "run.h5", "--out", work / "o.nc", "--block-stride", "1", "1", "1", "-q")
    assert_refused(outcome, "--block")


@pytest.mark.parametrize("until", ["nan", "inf", "-1"])
def test_until_checked_before_work(work, until):
    outcome = cli("run", "tall-silo", "--out", work / "r.h5", "--until", until, "-q", timeout=30)
    assert_refused(outcome, "until")
    assert outcome.seconds < 20


def test_no_traceback_for_a_bad_scenario_toml(work):
    for text in ("[geometry\n", "seed = 'x'\n", "[geometry]\nwidth = [1, 2]\n", "\x00\x01", "[[geometry]]\n"):
        toml = work / "bad.toml"
        toml.write_bytes(text.encode())
        assert_refused(cli("run", toml, "--out", work / "r.h5", "-q", timeout=30))


def test_an_interval_on_one_frame_with_data_is_no_interval():
    """issue 22: 1 frame of 40 with a finite value gave [v, v] with "~40 independent samples"."""
    import math

    import numpy as np

    from granel.statistics.intervals import block_bootstrap

    series = np.full((40, 6), np.nan)
    series[17] = [1.0, 2.0, 3.0, 2.0, 1.0, 2.0]
    e = block_bootstrap(series, lambda rows: float(np.nanmean(rows)) if np.isfinite(rows).any() else math.nan,
                        n_boot=200)
    assert e.value == 11 / 6 and math.isnan(e.low) and math.isnan(e.high)
    assert e.n_independent == 1.0, "only the frame with data counts"
    # half the frames with data: resamples still reach it in nearly all draws, and an interval is given
    series[::2] = 1.0 + np.arange(20)[:, None] * 0.01
    e = block_bootstrap(series, lambda rows: float(np.nanmean(rows)) if np.isfinite(rows).any() else math.nan,
                        n_boot=200)
    assert np.isfinite(e.low) and e.n_independent <= 21


def test_threads_are_capped_with_the_fix():
    """issue 22: --threads had no cap (each thread holds a copy of the sums)."""
    from granel.measurement.threads import max_threads, resolve_threads

    assert resolve_threads(max_threads()) == max_threads() >= 16
    with pytest.raises(InputError, match=r"per core .* give --threads"):
        resolve_threads(max_threads() + 1)
    with pytest.raises(InputError, match=r"per core"):
        resolve_threads(10_000)
