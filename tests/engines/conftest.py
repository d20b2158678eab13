"""The conformance suite's fixtures: every registered engine runs every check (as HOOMD-blue's ``device`` fixture).

Runs are session-scoped and shared by the checks: a small drainage (filled
once, then drained from its packing in process, across a crash and
``resume``, and on 2 MPI ranks), a pour, a push, a small wedge hopper (the
inclined walls), and a packing settled to static equilibrium through the
Engine primitives alone.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from granel.simulation.engines import ENGINES, make_engine
from granel.errors import EngineUnavailableError
from granel.model.scenario import preset
from granel.simulation.driver import simulate

pytestmark = pytest.mark.engine

#: engines that run on several MPI ranks when an MPI launcher starts granel (as they declare it)
MPI_ENGINES = {name for name, spec in ENGINES.items() if spec.mpi}


def _available(name: str) -> str | None:
    try:
        make_engine(name).close()
    except EngineUnavailableError as exc:
        return str(exc)
    return None


@pytest.fixture(scope="session", params=sorted(ENGINES))
def engine_name(request):
    why = _available(request.param)
    if why is not None:
        pytest.skip(f"engine {request.param} is not usable here: {why}")
    return request.param


def _device_available(device: str) -> str | None:
    """Why ``device`` cannot run here, or None."""
    if device == "cpu":
        return None
    if device == "cuda":
        try:
            from numba import cuda  # noqa: PLC0415
        except ImportError:
            return "numba-cuda is not installed"
        if not cuda.is_available():
            return ("no CUDA device here (a GPU, or numba-cuda's simulator, NUMBA_ENABLE_CUDASIM=1: "
                    "tests/native/test_cuda_simulator.py runs these checks on the simulator)")
        return None
    return f"no test setup for device {device!r}"


#: every registered engine on every device it declares: the single-collision checks run on each
ENGINE_DEVICES = [(name, device) for name in sorted(ENGINES) for device in ENGINES[name].devices]


@pytest.fixture(scope="session", params=ENGINE_DEVICES, ids=lambda p: p[0] if p[1] == "cpu" else f"{p[0]}-{p[1]}")
def engine_on_device(request):
    """A factory of new engines of one registered engine on one of its devices."""
    name, device = request.param
    why = _available(name) or _device_available(device)
    if why is not None:
        pytest.skip(f"engine {name} on {device} is not usable here: {why}")
    spec = ENGINES[name]
    return lambda: spec.factory(**spec.options(device=device))


def tiny_drain(**changes):
    """A 1,000-particle tall silo, 10d wide, draining through the 6d slit.

    Settling is cut at 15 tau (the packing is still creeping, which the checks do not mind: about 35 s).
    """
    base = dict(geometry__width=10.0, geometry__n_particles=1000, geometry__fill_top=30.0,
                protocol__max_settle_time=15.0, protocol__flow_time=3.0, output__checkpoint_interval=0.4)
    base.update(changes)
    return preset("tall-silo", "demo").replace(**base)


def tiny_push(**changes):
    base = dict(geometry__width=7.0, geometry__n_particles=700, geometry__fill_top=32.0,
                protocol__max_settle_time=12.0, protocol__flow_time=0.6, output__checkpoint_interval=0.2)
    base.update(changes)
    return preset("wide-push", "demo").replace(**base)


def tiny_hopper(**changes):
    """A 400-particle wedge hopper 10d wide: walls at 30 degrees from vertical onto the 6d slit, meeting
    the side walls at z = 3.46d (granel.model.geometry.WedgeHopper), draining for 4 tau (the first
    particles fall 2d below the base, where they are deleted, after about 2 tau). Settling cut at 10 tau."""
    base = dict(geometry__width=10.0, geometry__n_particles=400, geometry__fill_top=30.0,
                protocol__max_settle_time=10.0, protocol__flow_time=4.0, output__checkpoint_interval=1.0)
    base.update(changes)
    return preset("wedge-hopper", "demo").replace(**base)


@pytest.fixture(scope="session")
def hopper(engine_name, tmp_path_factory):
    """Fill the tiny wedge hopper, then drain it: the run file, its summary and its scenario."""
    out = tmp_path_factory.mktemp(f"hopper-{engine_name}") / "hopper.h5"
    with warnings.catch_warnings():  # settling is cut short on purpose
        warnings.filterwarnings("ignore", message="the packing did not settle")
        summary = simulate(tiny_hopper(), make_engine(engine_name), out, progress=False)
    return {"out": out, "summary": summary, "scenario": tiny_hopper()}


@pytest.fixture(scope="session")
def drain(engine_name, tmp_path_factory):
    """Fill, then drain in process: the run file, its summary and its packing."""
    folder = tmp_path_factory.mktemp(f"drain-{engine_name}")
    out = folder / "drain.h5"
    with warnings.catch_warnings():  # settling is cut short on purpose (tiny_drain)
        warnings.filterwarnings("ignore", message="the packing did not settle")
        summary = simulate(tiny_drain(), make_engine(engine_name), out)
    return {"out": out, "summary": summary, "packing": out.with_name(out.name + ".packing"),
            "scenario": tiny_drain(), "folder": folder}


@pytest.fixture(scope="session")
def drain_mpi(engine_name, drain):
    """The same drainage from the same packing on 2 MPI ranks, started as a user's launcher would."""
    if engine_name not in MPI_ENGINES:
        pytest.skip(f"engine {engine_name} does not run under MPI")
    from granel.simulation.engines.mpi import mpiexec_path

    toml = drain["scenario"].save(drain["folder"] / "tiny.toml")
    out = drain["folder"] / "drain-mpi.h5"
    cmd = [mpiexec_path(), "-n", "2", sys.executable, "-m", "granel.cli", "run", str(toml), "--engine", engine_name,
           "--packing", str(drain["packing"]), "--out", str(out), "--quiet"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return {"out": out, "stdout": result.stdout, "stderr": result.stderr}


@pytest.fixture(scope="session")
def push(engine_name, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"push-{engine_name}") / "push.h5"
    with warnings.catch_warnings():  # settling is cut short on purpose
        warnings.filterwarnings("ignore", message="the packing did not settle")
        summary = simulate(tiny_push(), make_engine(engine_name), out)
    return {"out": out, "summary": summary, "scenario": tiny_push()}


def simulate_until_crash(monkeypatch, frames_written: int, scenario, engine_name: str, out, **kwargs) -> None:
    """``simulate`` that dies (a KeyboardInterrupt) while writing its frame ``frames_written`` + 1, the
    frames before it in the run file; the writer is the real one again afterwards, for the resume."""
    import granel

    real_append, calls = granel.RunWriter.append, {"n": 0}

    def crashing_append(self, frame):
        calls["n"] += 1
        if calls["n"] == frames_written + 1:
            raise KeyboardInterrupt("simulated crash")
        real_append(self, frame)

    monkeypatch.setattr(granel.RunWriter, "append", crashing_append)
    with pytest.raises(KeyboardInterrupt):
        simulate(scenario, make_engine(engine_name), out, **kwargs)
    monkeypatch.setattr(granel.RunWriter, "append", real_append)


def consecutive(run):
    """Pairs of consecutive frames of a run."""
    frames = list(run)
    return list(zip(frames, frames[1:]))


def match_by_id(a, b):
    """Rows of the particles present in both frames: (rows in a, rows in b)."""
    _, ra, rb = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    return ra, rb

