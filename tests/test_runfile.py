"""The HDF5 run file: round trips, the sequence API, errors, crash safety."""

import os
import re
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np
import pytest

import granel
from granel.files.runfile import RunView, RunWriter, load

FLOAT_FIELDS = ("x", "v", "omega", "radius", "mass")
F32_EPS = 2.0**-24  # relative rounding error of float32


def make_frame(k: int, n: int | None = None, nc: int | None = None) -> granel.Frame:
    """Frame number ``k`` of a synthetic run: the same for the same arguments.

    Particle and contact counts vary with ``k`` unless given; every third
    contact is with a wall.
    """
    rng = np.random.default_rng(k)
    n = 40 + 7 * k if n is None else n
    nc = (5 * n) // 2 if nc is None else nc
    x = rng.uniform([-20, 0, 0], [20, 8, 30], (n, 3))
    if n:
        i = rng.integers(0, n, nc)
        j = (i + 1 + rng.integers(0, max(n - 1, 1), nc)) % n
        j[::3] = -1
        if n == 1:
            j[:] = -1
        point = x[i] + rng.normal(0, 0.3, (nc, 3))
    else:
        i = j = np.zeros(0, np.int64)
        point = np.zeros((0, 3))
    return granel.Frame(
        time=0.2 * k,
        ids=np.sort(rng.choice(10 * n + 10, n, replace=False)),
        x=x,
        v=rng.normal(0, 0.3, (n, 3)) * 10.0 ** rng.integers(-6, 2, (n, 1)),
        omega=rng.normal(0, 1, (n, 3)),
        radius=rng.uniform(0.45, 0.55, n),
        mass=rng.uniform(0.9, 1.1, n),
        box=granel.Box([-20, 0, 0], [20, 8, 40 - k]),
        contacts=granel.Contacts(i, j, point, rng.normal(0, 10, (nc, 3))),
    )


def assert_bitwise_equal(a: granel.Frame, b: granel.Frame) -> None:
    assert a.time == b.time
    assert a.box == b.box
    for name in ("ids",) + FLOAT_FIELDS:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    for name in ("i", "j", "point", "force"):
        assert getattr(a.contacts, name).tobytes() == getattr(b.contacts, name).tobytes(), name


def write(path, frames, **kwargs):
    with RunWriter(path, **kwargs) as w:
        for frame in frames:
            w.append(frame)


# Frame 1 has no particles (and so no contacts), frame 2 particles but no contacts.
VARIED = [make_frame(0), make_frame(1, n=0), make_frame(2, nc=0), make_frame(3, n=1, nc=2), make_frame(4)]


def test_double_precision_round_trip_is_bitwise(tmp_path):
    path = tmp_path / "run.h5"
    write(path, VARIED, precision="double")
    with load(path) as run:
        assert [len(f) for f in run] == [len(f) for f in VARIED]
        assert [len(f.contacts) for f in run] == [len(f.contacts) for f in VARIED]
        for got, want in zip(run, VARIED):
            assert_bitwise_equal(got, want)


def test_mixed_precision_within_documented_tolerance(tmp_path):
    path = tmp_path / "run.h5"
    write(path, VARIED)  # precision="mixed" is the default
    with load(path) as run:
        assert run.precision == "mixed"
        for got, want in zip(run, VARIED):
            assert got.time == want.time and got.box == want.box
            for name in ("ids", "x", "radius", "mass"):  # stored exactly
                assert np.array_equal(getattr(got, name), getattr(want, name)), name
            assert np.array_equal(got.contacts.i, want.contacts.i)
            assert np.array_equal(got.contacts.j, want.contacts.j)
            for name, a, b in (
                ("v", got.v, want.v),
                ("omega", got.omega, want.omega),
                ("force", got.contacts.force, want.contacts.force),
            ):
                assert np.all(np.abs(a - b) <= F32_EPS * np.abs(b)), name
            arm = want.contacts.point - want.x[want.contacts.i]
            bound = F32_EPS * np.abs(arm) + 4 * np.spacing(np.abs(want.contacts.point) + 1)
            assert np.all(np.abs(got.contacts.point - want.contacts.point) <= bound)


def test_sequence_protocol(tmp_path):
    path = tmp_path / "run.h5"
    frames = [make_frame(k) for k in range(6)]
    write(path, frames, precision="double")
    with load(path) as run:
        assert isinstance(run, Sequence) and len(run) == 6
        assert np.array_equal(run.times, [f.time for f in frames])
        assert not run.times.flags.writeable
        assert_bitwise_equal(run[-1], frames[-1])
        assert_bitwise_equal(run[np.int64(2)], frames[2])
        view = run[1:5]
        assert isinstance(view, RunView) and len(view) == 4 and view.run is run
        assert np.array_equal(view.times, [f.time for f in frames[1:5]])
        assert_bitwise_equal(view[-1], frames[4])
        back = run[::-2]
        assert np.array_equal(back.times, [frames[5].time, frames[3].time, frames[1].time])
        assert_bitwise_equal(back[1:][0], frames[3])
        assert len(run[10:]) == 0 and run[10:].times.shape == (0,)
        assert [f.time for f in run] == [f.time for f in frames]
        with pytest.raises(IndexError, match="out of range"):
            run[6]
        with pytest.raises(IndexError, match="out of range"):
            run[-7]
        with pytest.raises(TypeError, match="int or slice"):
            run["0"]
    with pytest.raises(ValueError, match="closed"):
        run[0]


def test_metadata_round_trip(tmp_path):
    path = tmp_path / "run.h5"
    meta = {"scenario": "tall-silo", "n": 55000, "seed": np.int64(7), "slit": [-3.0, 3.0], "k_n": np.float64(2e5)}
    toml = 'name = "tall-silo"\n[fill]\nn = 55000\n'
    box = granel.Box([0, 0, 0], [1, 1, 1], periodic=[True, False, True])
    frame = granel.Frame(0.0, [3], [[0.5, 0.5, 0.5]], [[0, 0, 0]], [[0, 0, 0]], [0.5], [1.0], box)
    write(path, [frame], metadata=meta, scenario_toml=toml)
    with load(path) as run:
        assert run.metadata == {"scenario": "tall-silo", "n": 55000, "seed": 7, "slit": [-3.0, 3.0], "k_n": 2e5}
        assert run.scenario_toml == toml
        assert run.periodic.tolist() == [True, False, True]
        assert run[0].box == box
        assert run.granel_version.startswith(granel.__version__ + "+")  # the release and the source's hash
    write(tmp_path / "bare.h5", [frame])
    with load(tmp_path / "bare.h5") as run:
        assert run.metadata == {} and run.scenario_toml is None


def test_plain_h5py_reading_example_in_docs(tmp_path, monkeypatch):
    """The example of docs/runfile.md runs and reads what granel wrote."""
    doc = (Path(__file__).parents[1] / "docs" / "runfile.md").read_text()
    example = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    frames = [make_frame(k) for k in range(3)]
    write("run.h5", frames, metadata={"scenario": "demo"})
    namespace = {}
    exec(example, namespace)
    want = frames[namespace["k"]]
    assert np.array_equal(namespace["x"], want.x)
    assert np.allclose(namespace["point"], want.contacts.point, rtol=0, atol=1e-6)
    assert namespace["meta"] == {"scenario": "demo"}


def test_empty_run(tmp_path):
    path = tmp_path / "run.h5"
    RunWriter(path).close()
    with load(path) as run:
        assert len(run) == 0 and run.times.shape == (0,) and list(run) == []


def test_writer_errors(tmp_path):
    path = tmp_path / "run.h5"
    with RunWriter(path) as w:
        w.append(make_frame(1))
        with pytest.raises(ValueError, match="strictly increasing"):
            w.append(make_frame(1))
        with pytest.raises(ValueError, match="strictly increasing"):
            w.append(make_frame(0))
        with pytest.raises(TypeError, match="expected a granel.Frame, got dict"):
            w.append({"time": 5.0})
        other_box = granel.Box([0, 0, 0], [1, 1, 1], periodic=[False, False, False])
        with pytest.raises(ValueError, match="periodic"):
            w.append(granel.Frame(9.0, [0], [[0.5, 0.5, 0.5]], [[0, 0, 0]], [[0, 0, 0]], [0.5], [1.0], other_box))
        huge = make_frame(5)
        huge = granel.Frame(9.0, huge.ids, huge.x, huge.v * 1e300, huge.omega, huge.radius, huge.mass, huge.box)
        with pytest.raises(ValueError, match="precision='double'"):
            w.append(huge)
        w.append(make_frame(2))  # failed appends leave the writer usable
        assert w.n_frames == 2 and w.last_time == make_frame(2).time
    with pytest.raises(ValueError, match="closed"):
        w.append(make_frame(3))
    with load(path) as run:
        assert len(run) == 2
    with pytest.raises(FileExistsError, match="overwrite=True"):
        RunWriter(path)
    with pytest.raises(ValueError, match="precision"):
        RunWriter(tmp_path / "other.h5", precision="single")
    with pytest.raises(TypeError, match="JSON"):
        RunWriter(tmp_path / "other.h5", metadata={"f": object()})
    write(path, [make_frame(7)], overwrite=True)
    with load(path) as run:
        assert len(run) == 1 and run.times[0] == make_frame(7).time


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such run file"):
        load(tmp_path / "missing.h5")
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(ValueError, match="not an HDF5 file"):
        load(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(ValueError, match="not a granel run.*'format'"):
        load(other)
    with pytest.raises(ValueError, match="not a granel run"):
        RunWriter(other, mode="a")


def test_append_mode_continues_a_run(tmp_path):
    path = tmp_path / "run.h5"
    frames = [make_frame(k) for k in range(5)]
    write(path, frames[:3], metadata={"seed": 1}, precision="double")
    with RunWriter(path, mode="a") as w:
        assert w.n_frames == 3 and w.last_time == frames[2].time and w.precision == "double"
        with pytest.raises(ValueError, match="strictly increasing"):
            w.append(frames[2])
        w.append(frames[3])
        w.append(frames[4])
    with load(path) as run:
        assert len(run) == 5 and run.metadata == {"seed": 1}
        for got, want in zip(run, frames):
            assert_bitwise_equal(got, want)
    with pytest.raises(ValueError, match="metadata differs"):
        RunWriter(path, mode="a", metadata={"seed": 2})
    with pytest.raises(ValueError, match="precision"):
        RunWriter(path, mode="a", precision="mixed")
    write(tmp_path / "new.h5", frames[:1], mode="a")  # "a" without a file starts a run
    with load(tmp_path / "new.h5") as run:
        assert len(run) == 1


def test_reading_while_writing_in_process(tmp_path):
    path = tmp_path / "run.h5"
    with RunWriter(path, precision="double") as w:
        w.append(make_frame(0))
        with load(path) as run:
            assert len(run) == 1
            w.append(make_frame(1))
            assert len(run) == 1 and run.refresh() == 2
            assert_bitwise_equal(run[1], make_frame(1))


# -- writer processes: a live one, and one killed with SIGKILL --------------

CHILD = (
    "from tests.test_runfile import child_writer; import sys; child_writer(*sys.argv[1:])"
)


def child_writer(path: str, mode: str, n: str) -> None:
    """Append frames of ``n`` particles to ``path``, printing "done k" after
    frame ``k``: forever (mode "free") or one per line read from stdin
    (mode "stepped")."""
    with RunWriter(path, precision="double", mode="a") as w:
        k = w.n_frames
        while mode == "free" or sys.stdin.readline():
            w.append(make_frame(k, n=int(n)))
            print("done", k, flush=True)
            k += 1


def start_writer(path, mode: str, n: int) -> subprocess.Popen:
    return subprocess.Popen(  # from the repository's root, where `tests` is a package
        [sys.executable, "-c", CHILD, str(path), mode, str(n)], cwd=Path(__file__).resolve().parents[1],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def step(writer: subprocess.Popen) -> int:
    """Have a stepped writer append one frame; returns its number."""
    writer.stdin.write("go\n")
    writer.stdin.flush()
    return int(writer.stdout.readline().split()[1])


def kill(writer: subprocess.Popen) -> None:
    writer.send_signal(signal.SIGKILL)
    writer.wait()


def test_killed_writer_leaves_every_completed_frame_readable(tmp_path):
    path = tmp_path / "run.h5"
    writer = start_writer(path, "free", 20000)
    try:
        for expected in range(3):
            line = writer.stdout.readline()
            assert line == f"done {expected}\n", line
    finally:
        kill(writer)  # most likely half-way through writing frame 3
    with load(path) as run:
        assert len(run) in (3, 4)
        for k, frame in enumerate(run):
            assert_bitwise_equal(frame, make_frame(k, n=20000))
        n_complete = len(run)
    with pytest.warns(RuntimeWarning, match=f"rebuilt it from its {n_complete} complete frames"):
        w = RunWriter(path, mode="a")
    with w:
        assert w.n_frames == n_complete
        w.append(make_frame(n_complete, n=50))
    with load(path) as run:
        assert len(run) == n_complete + 1
        assert_bitwise_equal(run[-1], make_frame(n_complete, n=50))
        assert_bitwise_equal(run[0], make_frame(0, n=20000))
    assert os.listdir(tmp_path) == ["run.h5"]  # no temporary file left


def test_reader_follows_a_live_writer_in_another_process(tmp_path):
    path = tmp_path / "run.h5"
    writer = start_writer(path, "stepped", 300)
    try:
        assert [step(writer) for _ in range(3)] == [0, 1, 2]
        with load(path) as run:
            assert len(run) == 3
            with pytest.raises(BlockingIOError, match="the file is open"):
                RunWriter(path, mode="a")
            assert step(writer) == 3
            assert run.refresh() == 4
            for k, frame in enumerate(run):
                assert_bitwise_equal(frame, make_frame(k, n=300))
        kill(writer)
        with load(path) as run:
            assert len(run) == 4
    finally:
        if writer.poll() is None:
            kill(writer)
