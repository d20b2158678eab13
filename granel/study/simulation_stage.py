"""A reproduction's simulation stage: a scenario simulated into its stage folder, in this process where the
engine can run here, else by ``granel run`` under the engine's MPI launcher.

The engine's registry entry (:data:`granel.simulation.engines.ENGINES`) says what it needs: an engine that
runs in one process (the native engine, with ``np`` threads) and an MPI engine on one rank (LAMMPS with
``--np 1``, through its in-process library) are simulated here by the driver
(:func:`granel.simulation.driver.simulate`), as ``granel run`` would; an MPI engine on several ranks is
started as ``granel run --np N`` (which starts mpiexec). That child dies with the reproduction: it asks the
kernel to stop it when its parent goes (``PR_SET_PDEATHSIG``, even when the parent is killed with
SIGKILL), runs in a process group of its own that it takes down with it (mpiexec and its ranks), and is
stopped by the parent on an interrupt (Ctrl-C) or any error while it waits.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from ..errors import EngineError
from ..model.scenario import Scenario
from ..simulation.engines import engine_spec
from .stages import remove_granel_files

__all__ = ["simulation_inputs", "simulation_stage", "runs_in_process", "run_granel"]


def runs_in_process(engine: str, np: int) -> bool:
    """Whether ``engine`` on ``np`` workers is simulated in this process: every engine but an MPI one on
    more than one rank, which needs its launcher."""
    return not (engine_spec(engine).mpi and np > 1)


def simulation_inputs(scenario: Scenario, options) -> dict:
    """What a simulation stage depends on: its scenario and the engine (with the native engine's device),
    and an MPI engine's number of ranks (LAMMPS sums forces in another order on another decomposition, so
    the flow differs past the first steps; the native engine is bitwise the same on any number of
    threads, docs/native.md, so its threads are not an input)."""
    inputs = {"scenario": scenario.to_toml(), "engine": options.engine}
    if engine_spec(options.engine).mpi:
        inputs["np"] = options.np
    if len(engine_spec(options.engine).devices) > 1:
        inputs["device"] = options.device
    return inputs


def simulation_stage(label: str, scenario: Scenario, options, packing: Path | None):
    """The compute function of a simulation stage: the stage's scenario file simulated into ``run.h5``
    (``options``: the reproduction's :class:`~granel.study.reproduce.Options`: engine, np, device,
    progress); ``packing``: the settled packing it starts from, else it fills its own."""

    def compute(folder: Path, resume: bool) -> list[str]:
        run = folder / "run.h5"
        toml = folder / "scenario.toml"
        restart, state = folder / "run.h5.restart", folder / "run.h5.state.json"
        resuming = resume and run.is_file() and restart.is_file() and state.is_file() and toml.is_file()
        if resuming:
            if options.progress:
                print(f"      {folder.name}: continuing from its last checkpoint", file=sys.stderr, flush=True)
        else:  # nothing to resume from (killed during the fill): start the stage afresh, from what granel wrote
            remove_granel_files(folder, markers=False)
            scenario.save(toml)
        start = None if resuming else packing
        what = f"the simulation of the {label}"
        if runs_in_process(options.engine, options.np):
            _simulate_here(toml, run, options, resuming, start, what)
        else:
            args = ["run", str(toml), "--out", str(run), *options.engine_args()]
            args += ([] if options.progress else ["--quiet"]) + (["--resume"] if resuming else [])
            args += ["--packing", str(start)] if start is not None else []
            run_granel(args, what)
        products = ["run.h5", "scenario.toml"]
        if packing is None:
            products += ["run.h5.packing", "run.h5.packing.json"]
        return products

    return compute


def _simulate_here(toml: Path, run: Path, options, resume: bool, packing: Path | None, what: str) -> None:
    """``granel run TOML --out RUN`` in this process: the driver on the engine the options name, with the
    same summary on stdout."""
    from ..errors import GranelError
    from ..files.runfile import load
    from ..simulation.driver import simulate

    spec = engine_spec(options.engine)
    engine = spec.factory(**spec.options(threads=None if spec.mpi else options.np, device=options.device))
    try:
        summary = simulate(Scenario.load(toml), engine, run, resume=resume, packing=packing,
                           progress=options.progress)
    except GranelError:
        raise
    except Exception as exc:
        raise EngineError(f"{what} failed ({type(exc).__name__}: {exc}). Rerun the same reproduce command with "
                          "--resume to continue from the last checkpoint") from exc
    rate = (f"; {summary.particle_steps_per_second:.3g} particle-steps/s in the flow"
            if summary.particle_steps_per_second else "")
    print(f"{summary.fill}{rate}", flush=True)
    with load(run) as done:
        print(f"wrote {run}: {len(done)} frames, t = {done.times[0]:.2f} to {done.times[-1]:.2f} tau"
              + (f"; {summary.deleted} particles left through the slit" if summary.deleted else ""), flush=True)


#: the child's first lines: it is stopped when this process goes (PR_SET_PDEATHSIG, delivered even when
#: the parent is killed with SIGKILL), and on SIGTERM it takes its process group (mpiexec, the ranks) along
_CHILD = """\
import ctypes, os, runpy, signal, sys
def _stop(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.killpg(0, signal.SIGTERM)
signal.signal(signal.SIGTERM, _stop)
try:
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
except (OSError, AttributeError):  # not Linux: the parent's own handling remains
    pass
if os.getppid() != int(sys.argv[1]):  # the parent went before the signal was asked for
    sys.exit(143)
sys.argv = ["granel", *sys.argv[2:]]
runpy.run_module("granel.cli", run_name="__main__", alter_sys=True)
"""


def run_granel(args: list[str], what: str) -> None:
    """Run ``granel ARGS`` as a child (progress on this terminal) that dies with this process; a failure
    is an :class:`EngineError`."""
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(os.getpid()), *args], start_new_session=True)
    try:
        status = proc.wait()
    except BaseException:  # Ctrl-C (the child, in its own session, does not see the terminal's), an error
        stop_group(proc)
        raise
    if status != 0:
        raise EngineError(f"{what} failed (exit status {status}); its messages are above. "
                          "Rerun the same reproduce command with --resume to continue from the last checkpoint")


def stop_group(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """Stop a child started in a session of its own and everything in its process group: SIGTERM, then
    SIGKILL after ``grace`` seconds."""
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, None)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            break
        try:
            proc.wait(timeout=wait)
            break
        except subprocess.TimeoutExpired:
            continue
    try:  # the group's other members (mpiexec's ranks) once the child itself has gone
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
