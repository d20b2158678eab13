"""The simulation driver: a scenario's protocol, run on any engine, written to a run file.

:func:`simulate` (and ``granel run``) takes a :class:`~granel.Scenario` and an
:class:`~granel.simulation.engines.base.Engine` and owns everything that is not
physics:

* **Phases.** Fill (``rain``: every particle at once, at random, in a loose
  gas under ``fill_top``; ``fast``: the same in a gas only as tall as a
  packing fraction of :data:`FAST_GAS_PHI` needs, whatever ``fill_top``,
  settled on a time step of a 25th of the collision time;
  ``pour``: batches at ``protocol.pour_rate`` per tau from a 2d layer
  under ``fill_top``, falling at 1 d/tau), settle with
  ``protocol.settle_friction`` until the kinetic energy per particle is below
  ``protocol.settle_ke``, quenching a landed packing every 2 tau; restore
  the study's friction and settle briefly, quench, report the packing
  (:func:`granel.measurement.bulk_packing_fraction`); then the flow from
  t = 0: open the slit (drain) or freeze the base layer and move its right
  half up (push).
* **The schedule**, as triggers on the step count (in the spirit of
  HOOMD-blue's): a snapshot every ``output.snapshot_interval``, particles
  more than 2d below the base deleted after each snapshot of a drainage (a
  snapshot may still show a few falling), a checkpoint every
  ``output.checkpoint_interval``, kinetic-energy checks every 0.5 tau while
  settling.
* **Files.** The run file (:class:`~granel.RunWriter`); the settled packing
  (``RUN.h5.packing``, in the engine's own format) so that other flows can
  start from it; checkpoints (``RUN.h5.restart`` and ``RUN.h5.state.json``)
  after the fill and then every checkpoint interval; ``resume=True``
  continues from the last one and appends only frames later than the run
  file's last, so no frame is lost or written twice.
* **Progress** (simulated time, particles, particle-steps per second, ETA)
  on stderr when asked for; off by default in the library, on in the CLI.

Under MPI (an engine running on several ranks) every rank runs this same
code; only the root rank writes files and shows progress.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import BusyError, EngineError, InputError, MissingInputError, OutputExistsError, RunFileError
from ..measurement import bulk_packing_fraction
from ..files.publish import refuse_inputs_as_outputs, write_atomically
from ..files.runfile import RunWriter, check_replaceable, load
from ..model.scenario import Scenario

__all__ = ["FillReport", "Periodic", "RunSummary", "simulate"]

BOX_BOTTOM = -10.0  #: bottom of the simulation box (d), room for particles falling out of the slit
SETTLE_CHUNK = 0.5  #: tau between kinetic-energy checks while settling
QUENCH_BELOW = 1e-3  #: m g d per particle: the particles have landed; quench from here on
QUENCH_EVERY = 2.0  #: tau between quenches of a settling packing
POUR_BATCH = 0.1  #: tau between batches of a pour
POUR_SPEED = 1.0  #: d/tau, downward speed of poured particles
#: packing fraction of the gas a ``fast`` fill rains from: well below the 0.38 at which random sequential
#: addition jams (granel.simulation.engines.insertion places it; LAMMPS's create_atoms random, which ``rain`` uses,
#: placed 2,000 spheres at 0.24 but not at 0.30 with 1,000 tries each)
FAST_GAS_PHI = 0.22
#: a ``fast`` fill integrates on a time step of the collision time over this many steps (the study's
#: time step resolves a collision in 50; at 25 the head-on restitution is within gamma_n dt (1 + e) / (2 e),
#: 1.1 %, of the exact one (tests/engines/test_conformance_physics.py), and the
#: material's own limit is 20), and goes back to the scenario's time step before the flow
FAST_STEPS_PER_COLLISION = 25
INSERT_EPS = 1e-3  #: d, gap between an inserted particle and a wall


@dataclass
class FillReport:
    """What filling and settling gave: packing fraction, time and height."""

    n_particles: int
    bulk_phi: float
    settle_time: float
    height: float
    wall_seconds: float
    settled: bool = True

    def __str__(self):
        text = (
            f"filled {self.n_particles} particles, {'settled in' if self.settled else 'stopped settling after'} "
            f"{self.settle_time:.1f} tau "
            f"({self.wall_seconds:.0f} s): packing {self.height:.1f} d high, bulk phi = {self.bulk_phi:.3f}"
        )
        return text if self.settled else text + " (NOT settled: kinetic energy above protocol.settle_ke)"


@dataclass
class RunSummary:
    """What :func:`simulate` did: the run file, the fill, the flow's speed, the particles deleted."""

    out: Path
    fill: FillReport
    particle_steps_per_second: float = 0.0
    frames_written: int = 0
    deleted: int = 0
    engine: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Periodic:
    """A trigger: fires at every step that is a multiple of ``period`` after ``phase``."""

    period: int
    phase: int = 0

    def __post_init__(self):
        if self.period < 1:
            raise InputError(f"trigger period must be at least one step, got {self.period}")

    def __call__(self, step: int) -> bool:
        return step >= self.phase and (step - self.phase) % self.period == 0

    def next(self, step: int) -> int:
        """The first step after ``step`` at which it fires."""
        if step < self.phase:
            return self.phase
        return self.phase + ((step - self.phase) // self.period + 1) * self.period


class _Progress:
    """A progress bar in tau on stderr, or nothing (``enabled`` False); never fails on an overrun."""

    def __init__(self, enabled: bool, total: float, desc: str, initial: float = 0.0):
        self.bar = None
        self.total = max(float(total), 1e-9)
        if enabled:
            from tqdm.auto import tqdm  # noqa: PLC0415

            self.bar = tqdm(total=self.total, initial=min(initial, self.total), unit="tau", desc=desc,
                            file=sys.stderr, dynamic_ncols=True,
                            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} tau [{elapsed}<{remaining}{postfix}]")

    def advance_to(self, t: float, postfix: str = ""):
        if self.bar is not None:
            t = min(float(t), self.total)
            self.bar.update(max(0.0, t - self.bar.n))
            if postfix:
                self.bar.set_postfix_str(postfix)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _paths(out: Path) -> dict:
    return {
        "restart": out.with_name(out.name + ".restart"),
        "state": out.with_name(out.name + ".state.json"),
        "packing": out.with_name(out.name + ".packing"),
    }


def _write_json_atomic(path: Path, data: dict):
    write_atomically(path, lambda tmp: tmp.write_text(json.dumps(data, indent=1)))


class _Driver:
    def __init__(self, scenario: Scenario, engine, progress: bool, paths: dict, lock=None):
        self.s = scenario
        self.lock = lock
        self.paths = paths
        self.max_id = 0  # the largest particle id handed out so far
        self.engine = engine
        self.progress = progress
        self.container = scenario.container()
        self.flow_protocol = scenario.flow_protocol()
        self.law = scenario.contact_law()
        self.dt = scenario.material.dt
        self.deleted = 0
        self.particle_steps = 0
        self.flow_seconds = 0.0

    @property
    def show(self) -> bool:
        return self.progress and self.engine.is_root

    def steps(self, tau: float) -> int:
        return int(round(tau / self.dt))

    # ------------------------------------------------------------------ fill and settle

    def engine_ready(self):
        """The engine is built (and knows its MPI rank): the root takes the run's lock."""
        if self.lock is not None and self.engine.is_root:
            self.lock.acquire()

    @property
    def gas_top(self) -> float:
        """Top of the region the particles are rained or poured from (d): ``fill_top``, or for a ``fast``
        fill the height of a gas at :data:`FAST_GAS_PHI` of the packing's particles."""
        g = self.s.geometry
        if self.s.protocol.fill != "fast":
            return g.fill_top
        return g.settled_height(FAST_GAS_PHI)

    def build(self):
        self.engine.build(self.container, self.law, dt=self.dt, gravity=1.0, bottom=BOX_BOTTOM, top=self.gas_top + 2.0)
        self.engine_ready()

    def _insert(self, block, n, seed, velocity, max_tries):
        m = self.s.material
        ids = self.engine.insert_random(block, n, seed=seed, diameter=m.diameter, density=m.density,
                                        velocity=velocity, min_distance=m.diameter, max_tries=max_tries)
        if len(ids) and ids.min() <= self.max_id:
            raise EngineError(f"engine {self.engine.name} gave a new particle the used id {int(ids.min())}")
        if len(ids):
            self.max_id = int(ids.max())
        return len(ids)

    def _insert_gas(self, block, n: int) -> int:
        """``n`` spheres at random without overlap in ``block``, placed by granel (granel.simulation.engines.insertion:
        the same positions for every engine and rank count, in time linear in n; LAMMPS's create_atoms
        random took 0.9 s for 4,000 spheres and 13.8 s for 16,000) and inserted at rest in one call."""
        import numpy as np

        from .engines.insertion import random_positions

        m = self.s.material
        lo = np.array([block.lo[0], 0.0, block.lo[2]])
        hi = np.array([block.hi[0], self.s.geometry.depth, block.hi[2]])
        x = random_positions(np.zeros((0, 3)), lo, hi, n, m.diameter, 1000, self.s.seed, self.s.geometry.depth)
        if len(x) == 0:
            return 0
        ids = self.engine.insert(x, np.zeros_like(x), np.zeros_like(x), diameter=m.diameter, density=m.density)
        if ids.min() <= self.max_id:
            raise EngineError(f"engine {self.engine.name} gave a new particle the used id {int(ids.min())}")
        self.max_id = int(ids.max())
        return len(ids)

    def rain(self):
        g, r = self.s.geometry, self.s.material.diameter / 2.0
        top = self.gas_top
        block = self.container.interior(r + INSERT_EPS, top, margin=r + INSERT_EPS)
        if self.s.protocol.fill == "fast":
            placed = self._insert_gas(block, g.n_particles)
        else:
            placed = self._insert(block, g.n_particles, self.s.seed, (0.0, 0.0, 0.0), 1000)
        if placed != g.n_particles:
            raise EngineError(
                f"{self.s.protocol.fill} fill placed {placed} of {g.n_particles} particles without overlap below "
                f"z = {top:.4g} d; raise geometry.fill_top (a loose gas needs about three times the packing's "
                "height) or use protocol.fill = 'pour'"
            )

    def pour(self, bar: _Progress) -> float:
        g, p = self.s.geometry, self.s.protocol
        r = self.s.material.diameter / 2.0
        block = self.container.interior(g.fill_top - 2.0, g.fill_top, margin=r + INSERT_EPS)
        owed, seed, t = 0.0, self.s.seed, 0.0
        while self.engine.n_particles() < g.n_particles:
            owed += p.pour_rate * POUR_BATCH
            n_new = min(int(owed), g.n_particles - self.engine.n_particles())
            if n_new > 0:
                seed += 1
                owed -= self._insert(block, n_new, seed, (0.0, 0.0, -POUR_SPEED), 200)
            self.engine.advance(self.steps(POUR_BATCH))
            t += POUR_BATCH
            bar.advance_to(t, f"pouring: {self.engine.n_particles()}/{g.n_particles} particles")
        return t

    def settle(self, max_time: float, bar: _Progress, t_offset: float, label: str) -> tuple[float, bool]:
        """Run until the kinetic energy per particle is below ``protocol.settle_ke``; returns (time, settled).

        Once the particles have landed (KE below QUENCH_BELOW) the packing is quenched every QUENCH_EVERY
        tau: a frictionless packing otherwise lingers for tens of tau at KE ~ 1e-5 in slow collective
        rearrangements, and rolling rattlers never stop. (Quenching sooner or more often does not help:
        quenched every 0.5 tau from its landing, the demo tall silo settled in 38.5 tau instead of 36;
        the motion that remains is the packing finding its last contacts, at constant phi, and a
        quench restarts it from rest; docs/reproduce.md.) The criterion is read at least one chunk
        after a quench, so a packing out of equilibrium shows its motion again.
        """
        tol = self.s.protocol.settle_ke
        t, last_quench = 0.0, None
        while True:
            self.engine.advance(self.steps(SETTLE_CHUNK))
            t += SETTLE_CHUNK
            n = self.engine.n_particles()
            ke = self.engine.kinetic_energy() / n if n else 0.0
            bar.advance_to(t_offset + t, f"{label}: KE/particle {ke:.1e} m g d")
            if ke < tol:
                return t, True
            if t >= max_time - 1e-9:
                return t, False
            if ke < QUENCH_BELOW and (last_quench is None or t - last_quench >= QUENCH_EVERY - 1e-9):
                self.engine.quench()
                last_quench = t

    def coarse_timestep(self):
        """A ``fast`` fill's time step (tau): the collision time over FAST_STEPS_PER_COLLISION, never finer
        than the scenario's; the scenario's for the other fills."""
        m = self.s.material
        if self.s.protocol.fill != "fast":
            return m.dt
        return max(m.dt, m.collision_time() / FAST_STEPS_PER_COLLISION)

    def use_timestep(self, dt: float):
        if dt != self.dt:
            self.engine.set_timestep(dt)
            self.dt = dt

    def fill(self) -> FillReport:
        s, p = self.s, self.s.protocol
        t0 = time.perf_counter()
        self.build()
        self.use_timestep(self.coarse_timestep())
        self.engine.set_friction(p.settle_friction, p.settle_friction)
        pour_estimate = s.geometry.n_particles / p.pour_rate if p.fill == "pour" else 0.0
        bar = _Progress(self.show, pour_estimate + p.max_settle_time + self.second_settle_time, "fill+settle")
        try:
            poured = 0.0
            if p.fill in ("rain", "fast"):
                self.rain()
            else:
                poured = self.pour(bar)
            t, settled = self.settle_then_restore_friction(bar, poured)
        finally:
            bar.close()
        self.use_timestep(s.material.dt)
        report = self.report(poured + t, t0, settled)
        if not settled:
            warnings.warn(
                f"the packing did not settle within protocol.max_settle_time = {p.max_settle_time} tau (kinetic "
                f"energy per particle above protocol.settle_ke = {p.settle_ke}); the run goes on from it. To settle "
                "it further, run again with --packing RUN.h5.packing and a larger protocol.max_settle_time",
                stacklevel=3,
            )
        return report

    def settle_then_restore_friction(self, bar: _Progress, t_offset: float) -> tuple[float, bool]:
        """Settle with ``protocol.settle_friction``, then restore the law's friction and let the packing
        come to rest again; returns (time taken, whether the first phase settled)."""
        p = self.s.protocol
        self.engine.set_friction(p.settle_friction, p.settle_friction)
        t, settled = self.settle(p.max_settle_time, bar, t_offset, f"settling, friction {p.settle_friction:g}")
        self.engine.quench()
        self.engine.set_friction(self.law.mu_particles, self.law.mu_walls)
        # with friction the packing barely moves; rolling rattlers (no rolling resistance in this model)
        # keep a small kinetic energy, so this phase is short and ends with a quench
        t2, _ = self.settle(self.second_settle_time, bar, t_offset + t, "settling, study's friction")
        self.engine.quench()
        self.engine.refresh()
        return t + t2, settled

    @property
    def second_settle_time(self) -> float:
        return max(2.0, 0.1 * self.s.protocol.max_settle_time)

    def report(self, settle_time: float, t0: float, settled: bool = True) -> FillReport:
        frame = self.engine.snapshot(0.0, contacts=False)
        phi, height = bulk_packing_fraction(frame) if frame is not None else (float("nan"), float("nan"))
        return FillReport(self.engine.n_particles(), phi, settle_time, height, time.perf_counter() - t0, settled)

    def from_packing(self, packing: Path) -> FillReport:
        t0 = time.perf_counter()
        self.engine.restore(packing, self.container, self.law, dt=self.dt, gravity=1.0, state=None)
        self.engine_ready()
        n, want = self.engine.n_particles(), self.s.geometry.n_particles
        if n != want:
            raise EngineError(f"packing {packing}: {n} particles, but the scenario has {want}")
        if not _settle_further(packing, self.s.protocol.max_settle_time):
            settled = _packing_record_settled(packing)
            if not settled:
                warnings.warn(f"the packing {packing} did not settle when it was made (its record says so); the "
                              "run goes on from it. A larger protocol.max_settle_time settles it further",
                              stacklevel=3)
            return self.report(0.0, t0, settled)
        # the fill that wrote it stopped at its max_settle_time, and this scenario allows longer:
        # go on settling from where it stopped
        bar = _Progress(self.show, self.s.protocol.max_settle_time + self.second_settle_time, "settle")
        self.use_timestep(self.coarse_timestep())
        try:
            t, settled = self.settle_then_restore_friction(bar, 0.0)
        finally:
            bar.close()
        self.use_timestep(self.s.material.dt)
        if not settled:
            warnings.warn(f"the packing from {packing} did not settle within protocol.max_settle_time = "
                          f"{self.s.protocol.max_settle_time} tau either; the run goes on from it", stacklevel=3)
        return self.report(t, t0, settled)

    # ------------------------------------------------------------------ flow

    def start_flow(self):
        self.flow_protocol.start(self.engine, self.s)

    def arrest(self, state: dict):
        """Stop the flow (protocol.arrest_time) as its protocol does (close the slit, stop the pusher); the
        packing then settles under gravity while snapshots go on."""
        self.deleted += self.flow_protocol.arrest(self.engine, self.s)
        self.engine.refresh()
        state["arrested"] = True

    def checkpoint(self, state: dict):
        paths = self.paths
        state["engine_state"] = self.engine.save(paths["restart"])
        state["step"] = self.engine.step
        state["deleted"] = self.deleted
        if self.engine.is_root:
            _write_json_atomic(paths["state"], state)

    def flow(self, writer, state: dict, until: float, last_written: float | None):
        s = self.s
        step0 = state["flow_step0"]
        per_frame = Periodic(s.steps_per_snapshot, phase=step0)
        every = max(1, int(round(s.output.checkpoint_interval / s.output.snapshot_interval)))
        per_checkpoint = Periodic(s.steps_per_snapshot * every, phase=step0)
        last_step = step0 + int(math.floor(until / s.output.snapshot_interval + 1e-9)) * s.steps_per_snapshot
        step = self.engine.step
        arrest_step = None
        if math.isfinite(s.protocol.arrest_time):
            arrest_step = step0 + int(round(s.protocol.arrest_time / s.output.snapshot_interval)) * s.steps_per_snapshot
        bar = _Progress(self.show, until, "flow", initial=(step - step0) * self.dt)
        t_start = time.perf_counter()
        frames = 0
        try:
            while True:
                t = (step - step0) * self.dt
                if arrest_step is not None and step >= arrest_step and not state.get("arrested"):
                    self.arrest(state)
                if per_frame(step):
                    if last_written is None or t > last_written + 0.5 * self.dt:
                        frame = self.engine.snapshot(t, contacts=s.output.contacts)
                        if writer is not None:
                            writer.append(frame)
                        frames += 1
                    # after the snapshot (a drain's frame shows the particles still falling out)
                    self.deleted += self.flow_protocol.after_snapshot(self.engine, s)
                    if step > step0 and per_checkpoint(step):
                        self.checkpoint(state)
                if step >= last_step:
                    break
                target = min(per_frame.next(step), last_step)
                n_before = self.engine.n_particles()
                self.engine.advance(target - step)
                self.particle_steps += n_before * (target - step)
                step = self.engine.step
                rate = self.particle_steps / max(time.perf_counter() - t_start, 1e-9)
                bar.advance_to((step - step0) * self.dt,
                               f"t = {(step - step0) * self.dt:.2f} tau, {self.engine.n_particles()} particles, "
                               f"{rate:.3g} particle-steps/s")
        finally:
            bar.close()
            self.flow_seconds = time.perf_counter() - t_start
        return frames


def _packing_record(packing: Path) -> Path:
    """The fill report written beside a packing (``RUN.h5.packing.json``)."""
    return packing.with_name(packing.name + ".json")


def _read_packing_record(packing: Path, *keys: str):
    """The value at ``keys`` in the record a fill left beside ``packing`` (None where there is none)."""
    try:
        value = json.loads(_packing_record(packing).read_text())
        for key in keys:
            value = value[key]
        return value
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _packing_record_settled(packing: Path) -> bool:
    """Whether the fill that wrote ``packing`` settled (True where it left no record)."""
    settled = _read_packing_record(packing, "fill_report", "settled")
    return True if settled is None else bool(settled)


def _settle_further(packing: Path, max_settle_time: float) -> bool:
    """Whether a run from ``packing`` should settle it further: the fill that wrote it did not settle
    and this run allows a longer ``max_settle_time`` than that fill had (False where it left no record,
    so that a packing is otherwise used exactly as it was saved)."""
    earlier = _read_packing_record(packing, "max_settle_time")
    try:
        return not _packing_record_settled(packing) and earlier is not None and max_settle_time > float(earlier)
    except (TypeError, ValueError):
        return False


_STATE_KEYS = ("scenario_toml", "fill_report", "flow_step0", "flow_started", "engine_state")


def _read_state(path: Path) -> dict:
    """The checkpoint state written beside a run, checked for the keys a resume needs."""
    try:
        state = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunFileError(f"{path}: the checkpoint state cannot be read ({exc}); the checkpoint is damaged, "
                           "so the run cannot be resumed: start it afresh with --overwrite") from None
    missing = [key for key in _STATE_KEYS if not isinstance(state, dict) or key not in state]
    if missing:
        raise RunFileError(f"{path}: the checkpoint state lacks {', '.join(missing)}; it is damaged or not "
                           "granel's, so the run cannot be resumed: start it afresh with --overwrite")
    return state


def _check_checkpoint_is_the_runs(run, state: dict, state_path: Path) -> None:
    """The checkpoint beside a run file must be that run's: same run, same scenario."""
    if run.scenario_toml is not None and run.scenario_toml != state["scenario_toml"]:
        raise RunFileError(f"cannot resume {run.path}: the checkpoint beside it ({state_path.name}) is of another "
                           "simulation (its scenario differs from the run file's); resuming would append a "
                           "different simulation. Start afresh with --overwrite, or move the foreign checkpoint away")
    checkpoint_id = state.get("run_id")
    if checkpoint_id and run.run_id and checkpoint_id != run.run_id:
        raise RunFileError(f"cannot resume {run.path}: the checkpoint beside it ({state_path.name}) belongs to "
                           f"another run (run_id {checkpoint_id}, the file's is {run.run_id}); resuming would "
                           "append a different simulation. Start afresh with --overwrite")


def output_paths(out: Path, filling: bool = True) -> dict[str, Path]:
    """The files a run writes, by the name the user knows them by: the run file and,
    beside it, its checkpoint, checkpoint state and (when it fills) its packing."""
    paths = _paths(Path(out))
    files = {"--out": Path(out), "the checkpoint": paths["restart"], "the checkpoint state": paths["state"],
             "the run's lock": Path(out).with_name(Path(out).name + ".lock")}
    if filling:
        files["the packing file"] = paths["packing"]
        files["the packing record"] = _packing_record(paths["packing"])
    return files


def _check_arguments(scenario, out: Path, paths: dict, until: float, resume: bool, overwrite: bool, packing):
    if not isinstance(scenario, Scenario):
        raise InputError(f"simulate: expected a granel.Scenario, got {type(scenario).__name__}")
    if not isinstance(until, (int, float)) or not math.isfinite(until) or until < 0:
        raise InputError(f"until: the flow's duration must be a finite number of tau >= 0, got {until!r}")
    if not out.parent.is_dir():
        raise MissingInputError(f"{out}: the folder {out.parent} does not exist; create it first")
    if resume and packing is not None:
        raise InputError("resume continues a run from its own checkpoint; a packing cannot be given with it")
    if resume:
        missing = [p.name for p in (out, paths["restart"], paths["state"]) if not p.exists()]
        if missing:
            raise MissingInputError(
                f"cannot resume {out}: {', '.join(missing)} missing (a run checkpoints after its fill); "
                "start it afresh instead"
            )
    elif out.exists() and not overwrite:
        raise OutputExistsError(f"{out} exists; resume it, or overwrite it to start again")
    if packing is not None and not Path(packing).is_file():
        raise MissingInputError(f"packing {packing}: no such file (a run writes RUN.h5.packing after its fill)")
    if out.is_dir():
        raise InputError(f"{out} is a directory; give a file name for the run (e.g. {out}/run.h5)")
    if not resume:
        refuse_inputs_as_outputs(output_paths(out, filling=packing is None), {"the packing": packing})
        if out.exists():
            check_replaceable(str(out))


def simulate(scenario: Scenario, engine, out, *, until: float | None = None, resume: bool = False,
             overwrite: bool = False, packing=None, progress: bool = False) -> RunSummary:
    """Run ``scenario`` on ``engine`` (an :class:`~granel.simulation.engines.base.Engine`, e.g. from
    :func:`granel.simulation.engines.make_engine`), writing the run file ``out``.

    Parameters
    ----------
    until : how long the flow runs (tau); default ``protocol.flow_time``; 0 for the fill only.
    resume : continue an interrupted run from its last checkpoint.
    overwrite : replace ``out`` if it exists.
    packing : a settled packing written by an earlier run of the same engine (``RUN.h5.packing``) to
        start the flow from instead of filling (its particle count and container must be the scenario's).
    progress : show progress bars on stderr.

    The engine is closed at the end, also when the run fails.
    """
    out = Path(out)
    until = scenario.protocol.flow_time if until is None and isinstance(scenario, Scenario) else until
    paths = _paths(out)
    _check_arguments(scenario, out, paths, until, resume, overwrite, packing)
    lock = _OutputLock(out)
    try:
        return _simulate(scenario, engine, out, paths, until, resume, overwrite, packing, progress, lock)
    finally:
        lock.release()


class _OutputLock:
    """An exclusive lock on ``RUN.h5.lock`` for the whole run: a second run writing the same run file
    (and its checkpoint) is refused at once instead of interleaving with the first."""

    def __init__(self, out: Path):
        self.out = out
        self.path = out.with_name(out.name + ".lock")
        self._fd = -1

    def acquire(self):
        """Take the lock (on the root rank only: call once the engine knows its rank)."""
        import fcntl

        fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise BusyError(f"{self.out}: another granel run is writing this run file (it holds "
                            f"{self.path.name}); wait for it, or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self):
        if self._fd >= 0:
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = -1


def _simulate(scenario, engine, out, paths, until, resume, overwrite, packing, progress, lock) -> RunSummary:
    d = _Driver(scenario, engine, progress, paths, lock)
    writer = None
    try:
        if resume:
            state = _read_state(paths["state"])
            if state["scenario_toml"] != scenario.to_toml():
                raise InputError(f"cannot resume {out}: the scenario differs from the one it was started with "
                                 f"({paths['state'].name})")
            if state.get("engine", "lammps") != engine.name:
                raise InputError(f"cannot resume {out}: it was run by engine {state.get('engine')!r}, "
                                 f"not {engine.name!r}")
            with load(out) as done:  # every rank reads it before the root opens it for appending
                _check_checkpoint_is_the_runs(done, state, paths["state"])
                last_written = float(done.times[-1]) if len(done) else None
            engine.restore(paths["restart"], d.container, d.law, dt=d.dt, gravity=1.0, state=state["engine_state"])
            d.engine_ready()
            d.deleted = int(state.get("deleted", 0))
            report = FillReport(**state["fill_report"])
            writer = RunWriter(out, mode="a") if engine.is_root else None
            if not state["flow_started"]:
                d.start_flow()
        else:
            report = d.fill() if packing is None else d.from_packing(Path(packing))
            if packing is None:
                engine.save(paths["packing"])  # kept for reuse
                if engine.is_root:
                    _write_json_atomic(_packing_record(paths["packing"]), {"fill_report": asdict(report),
                                         "max_settle_time": scenario.protocol.max_settle_time})
            if engine.is_root:
                for stale in (paths["restart"], paths["state"]):
                    stale.unlink(missing_ok=True)
                if progress:
                    print(report, file=sys.stderr)
            metadata = {
                "scenario": scenario.to_dict(),
                **engine.versions(),
                "fill": asdict(report),
                "packing": None if packing is None else str(packing),
                "warnings": [] if report.settled else ["the packing did not settle within protocol.max_settle_time"],
            }
            if engine.is_root:
                writer = RunWriter(out, metadata=metadata, scenario_toml=scenario.to_toml(),
                                   precision=scenario.output.precision, overwrite=overwrite)
            last_written = None
            state = {"scenario_toml": scenario.to_toml(), "engine": engine.name, "fill_report": asdict(report),
                     "flow_step0": engine.step, "flow_started": False,
                     "run_id": writer.run_id if writer is not None else None}
            d.checkpoint(state)
            d.start_flow()
        # forces anew now that the slit is open or the pusher defined, before the t = 0 snapshot
        engine.refresh()
        state["flow_started"] = True
        frames = d.flow(writer, state, until, last_written)
        versions = engine.versions()
    finally:
        if writer is not None:
            writer.close()
        engine.close()
    rate = d.particle_steps / d.flow_seconds if d.flow_seconds > 0 and d.particle_steps else 0.0
    return RunSummary(out, report, rate, frames, d.deleted, versions)
