"""Run a :class:`granel.Scenario` with LAMMPS, in process, and write a granel run file.

The simulation follows PHYSICS.md and LAMMPS_NOTES.md:

* particles: ``pair_style gran/hooke/history kn kt gamma_n gamma_t mu 1``,
  ``fix nve/sphere``, gravity 1 along -z, ``units lj`` with d = m = g = 1;
* side walls: one plane ``fix wall/gran granular hooke ... tangential
  linear_history ... damping mass_velocity xplane`` (the classic
  ``hooke/history`` wall form is wrong in this LAMMPS release);
* base: for a drainage, three block regions with ``side out`` (left of the
  slit, the slit, right of it), each a ``fix wall/gran/region`` of the same
  law, so that the slit opens at t = 0 by removing the middle piece; for a
  pushing flow, a plane ``zplane`` wall.

Phases: fill (rain: all particles placed at random, never on a lattice, in
a loose gas; pour: batches created at random near ``fill_top`` at the
scenario's rate), settle with ``protocol.settle_friction`` (frictionless by
default) until the kinetic energy per particle is below
``protocol.settle_ke``, restore the study's friction and settle again,
measure the bulk packing fraction, then the flow from t = 0 with a snapshot
every ``output.snapshot_interval``. Particles more than 2d below the base
have left: they are deleted after each snapshot (so a snapshot may still
show a few of them falling).

The settled packing is also kept as ``RUN.h5.packing`` (a LAMMPS restart
file) so that other flows can start from it (``packing=``, ``--packing``).

Checkpoints: the settled packing and then every
``output.checkpoint_interval`` of flow, a LAMMPS restart file and a small
JSON state file beside the run file (``RUN.h5.restart``,
``RUN.h5.state.json``). ``resume=True`` continues from the last checkpoint
and appends only frames later than the run file's last complete frame, so no
frame is lost or written twice. LAMMPS re-evaluates forces at the start of
every ``run`` command, with full-step velocities and without the history
increment (LAMMPS_NOTES.md), so a resumed run matches the uninterrupted one
statistically, not bit for bit.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..measure import CellGrid, measure
from ..runfile import RunWriter, load
from ..scenario import Scenario
from .lammps_frame import build_frame, define_contact_computes, frame_from_lammps, new_lammps

__all__ = ["LammpsEngine", "FillReport", "bulk_packing_fraction"]

_BELOW_BASE = 2.0  # particles this far below the base have left: deleted
_SETTLE_CHUNK = 0.5  # tau between kinetic-energy checks while settling
_QUENCH_BELOW = 1e-3  # m g d per particle: the particles have landed
_QUENCH_EVERY = 2.0  # tau between quenches of a settling packing
_BOX_BOTTOM = -10.0


@dataclass
class FillReport:
    """What filling and settling gave: packing fraction, time and height."""

    n_particles: int
    bulk_phi: float
    settle_time: float
    height: float
    wall_seconds: float

    def __str__(self):
        return (
            f"filled {self.n_particles} particles, settled in {self.settle_time:.1f} tau "
            f"({self.wall_seconds:.0f} s): packing {self.height:.1f} d high, bulk phi = {self.bulk_phi:.3f}"
        )


def bulk_packing_fraction(frame, cell=(2.5, 8.0, 2.5), margin_cells=1, top_margin=5.0) -> tuple[float, float]:
    """Mean phi over the cells away from the walls (``margin_cells``), the base and the free surface.

    Returns (bulk phi, packing height), the height being the 99th percentile
    of the particles' tops.
    """
    if len(frame) == 0:
        return float("nan"), 0.0
    height = float(np.percentile(frame.x[:, 2] + frame.radius, 99))
    grid = CellGrid.for_box(frame.box, cell)
    ds = measure(frame, grid)
    z = ds.z.values
    keep_z = (z - grid.cell[2] / 2 >= margin_cells * grid.cell[2]) & (z + grid.cell[2] / 2 <= height - top_margin)
    sel = ds.phi.isel(x=slice(margin_cells, ds.sizes["x"] - margin_cells)).isel(z=np.flatnonzero(keep_z))
    return (float(sel.mean()) if sel.size else float("nan")), height


class LammpsEngine:
    """Run one scenario with LAMMPS in this process (one MPI rank).

    Parameters
    ----------
    scenario : Scenario
    threads : OpenMP threads for LAMMPS's OPENMP package (1: plain styles).
    progress : show progress bars (simulated time, particle-steps per second, ETA) on stderr.
    """

    def __init__(self, scenario: Scenario, threads: int = 1, progress: bool = True):
        if not isinstance(scenario, Scenario):
            raise TypeError(f"LammpsEngine: expected a granel.Scenario, got {type(scenario).__name__}")
        if threads < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        self.scenario = scenario
        self.threads = threads
        self.progress = progress
        self.lmp = None
        self.fill_report: FillReport | None = None
        self._dump_dir = Path(".granel-dumps")  # where MPI snapshots pass through; run() puts it beside the run file

    # ------------------------------------------------------------------ set-up

    @property
    def _half(self) -> float:
        return self.scenario.geometry.width / 2.0

    @property
    def _has_slit(self) -> bool:
        return self.scenario.protocol.flow == "drain" and self.scenario.geometry.orifice_width > 0

    def _wall_law(self, mu: float) -> str:
        m = self.scenario.material
        xgamma = m.gamma_t / m.gamma_n if m.gamma_n > 0 else 0.0
        return (
            f"granular hooke {m.kn!r} {m.gamma_n!r} tangential linear_history {m.kt!r} {xgamma!r} {mu!r} "
            "damping mass_velocity"
        )

    def _base_pieces(self) -> list[str]:
        return ["base_left", "base_slit", "base_right"] if self._has_slit else ["base"]

    def _wall_fix_ids(self) -> list[str]:
        return ["walls"] + [p for p in self._base_pieces() if self.lmp.has_id("fix", p)]

    def _start(self, restart: Path | None = None):
        lmp = new_lammps(cmdargs=(["-sf", "omp", "-pk", "omp", str(self.threads)] if self.threads > 1 else []))
        s = self.scenario
        g = s.geometry
        # split the domain across the width only: the tall, mostly empty box above a settled packing
        # would otherwise leave the upper ranks idle
        lmp.command("processors * 1 1")
        if restart is None:
            top = g.fill_top + 2.0
            lmp.commands_list(
                [
                    "units lj",
                    "atom_style sphere",
                    "atom_modify map array",
                    "dimension 3",
                    "boundary f p fm",
                    "newton on",
                    "comm_modify vel yes",
                    f"region box block {-self._half!r} {self._half!r} 0 {g.depth!r} {_BOX_BOTTOM!r} {top!r} units box",
                    "create_box 1 box",
                ]
            )
        else:
            lmp.command(f"read_restart {restart}")
        lmp.commands_list(
            [
                "neighbor 0.2 bin",
                "neigh_modify delay 0 every 1 check yes",
                f"timestep {s.material.dt!r}",
                "thermo 0",
                f"region gone block INF INF INF INF INF {-_BELOW_BASE!r} units box",
            ]
        )
        if self._has_slit:
            w = g.orifice_width / 2.0
            lmp.commands_list(
                [
                    f"region base_left block INF {-w!r} INF INF INF 0.0 side out units box",
                    f"region base_slit block {-w!r} {w!r} INF INF INF 0.0 side out units box",
                    f"region base_right block {w!r} INF INF INF INF 0.0 side out units box",
                ]
            )
        self.lmp = lmp
        self.rank = int(lmp.extract_setting("world_rank"))
        self.nprocs = int(lmp.extract_setting("world_size"))
        if self.rank != 0:
            self.progress = False
        lmp.command("compute granel_ke all ke")

    @property
    def is_root(self) -> bool:
        return getattr(self, "rank", 0) == 0

    def _define_dynamics(self, mu_particles: float, mu_walls: float, slit_open: bool = False, integrate: str = "all"):
        """(Re)define pair style, integrator, gravity and walls, in the order LAMMPS_NOTES.md asks."""
        lmp = self.lmp
        m = self.scenario.material
        lmp.command(f"pair_style gran/hooke/history {m.kn!r} {m.kt!r} {m.gamma_n!r} {m.gamma_t!r} {mu_particles!r} 1")
        lmp.command("pair_coeff * *")
        for fid in ("integrate", "gravity", "walls", *self._base_pieces()):
            if lmp.has_id("fix", fid):
                lmp.command(f"unfix {fid}")
        lmp.command(f"fix integrate {integrate} nve/sphere")
        lmp.command("fix gravity all gravity 1.0 vector 0 0 -1")
        law = self._wall_law(mu_walls)
        lmp.command(f"fix walls all wall/gran {law} xplane {-self._half!r} {self._half!r} contacts")
        if self._has_slit:
            for piece in self._base_pieces():
                if piece == "base_slit" and slit_open:
                    continue
                lmp.command(f"fix {piece} all wall/gran/region {law} region {piece} contacts")
        else:
            lmp.command(f"fix base all wall/gran {law} zplane 0.0 NULL contacts")
        if not lmp.has_id("compute", "gpair"):
            define_contact_computes(lmp, "gpair")

    # ------------------------------------------------------------------ fill and settle

    def _set_particle_properties(self, group: str):
        m = self.scenario.material
        self.lmp.command(f"set group {group} diameter {m.diameter!r}")
        self.lmp.command(f"set group {group} density {m.density!r}")

    def _fill_region(self, z_lo: float, z_hi: float):
        g = self.scenario.geometry
        r = self.scenario.material.diameter / 2.0
        eps = 1e-3
        if self.lmp.has_id("region", "fill"):
            self.lmp.command("region fill delete")
        self.lmp.command(
            f"region fill block {-self._half + r + eps!r} {self._half - r - eps!r} 0 {g.depth!r} "
            f"{z_lo!r} {z_hi!r} units box"
        )

    def _rain(self):
        g = self.scenario.geometry
        r = self.scenario.material.diameter / 2.0
        self._fill_region(r + 1e-3, g.fill_top)
        self.lmp.command(
            f"create_atoms 1 random {g.n_particles} {self.scenario.seed} fill overlap {2 * r!r} maxtry 1000"
        )
        placed = self.lmp.get_natoms()
        if placed != g.n_particles:
            raise RuntimeError(
                f"rain fill placed {placed} of {g.n_particles} particles without overlap below z = {g.fill_top} d; "
                "raise geometry.fill_top (a loose gas needs about three times the packing's height) or use fill = 'pour'"
            )
        self._set_particle_properties("all")
        self.lmp.command("velocity all set 0 0 0")

    def _pour(self, bar):
        """Create particles at random in a 2d-thick layer under fill_top at protocol.pour_rate per tau."""
        s = self.scenario
        g = s.geometry
        batch_time = 0.1
        steps = int(round(batch_time / s.material.dt))
        self._fill_region(g.fill_top - 2.0, g.fill_top)
        owed = 0.0
        seed = s.seed
        t = 0.0
        while self.lmp.get_natoms() < g.n_particles:
            owed += s.protocol.pour_rate * batch_time
            n_new = min(int(owed), g.n_particles - self.lmp.get_natoms())
            if n_new > 0:
                before = self.lmp.get_natoms()
                seed += 1
                self.lmp.command(f"create_atoms 1 random {n_new} {seed} fill overlap {s.material.diameter!r} maxtry 200")
                made = self.lmp.get_natoms() - before
                owed -= made
                if made:
                    self.lmp.command(f"group new id {before + 1}:{before + made}")
                    self._set_particle_properties("new")
                    self.lmp.command("velocity new set 0 0 -1.0")
                    self.lmp.command("group new delete")
            self.lmp.command(f"run {steps}")
            t += batch_time
            bar.set_postfix_str(f"pouring: {self.lmp.get_natoms()}/{g.n_particles} particles, t = {t:.1f} tau")
        return t

    def _kinetic_energy_per_particle(self) -> float:
        """Translational kinetic energy per particle (m g d), summed over all MPI ranks by LAMMPS."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR  # noqa: PLC0415

        n = self.lmp.get_natoms()
        return float(self.lmp.extract_compute("granel_ke", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR)) / n if n else 0.0

    def _settle(self, max_time: float, ke_tol: float, bar, label: str) -> float:
        """Run until the kinetic energy per particle is below ``ke_tol`` (or ``max_time``); returns the time.

        Once the particles have landed (KE below ``_QUENCH_BELOW``) the packing is quenched (velocities
        and spins zeroed) every ``_QUENCH_EVERY`` tau: a frictionless packing otherwise lingers for tens
        of tau at KE ~ 1e-5 in slow collective rearrangements, and rolling rattlers never stop. The
        criterion is only read at least one chunk after a quench, so a packing out of equilibrium
        shows its motion again.
        """
        steps = int(round(_SETTLE_CHUNK / self.scenario.material.dt))
        t = 0.0
        last_quench = None
        while True:
            self.lmp.command(f"run {steps}")
            t += _SETTLE_CHUNK
            ke = self._kinetic_energy_per_particle()
            bar.update(_SETTLE_CHUNK)
            bar.set_postfix_str(f"{label}: KE/particle {ke:.1e} m g d")
            if ke < ke_tol or t >= max_time - 1e-9:
                return t
            if ke < _QUENCH_BELOW and (last_quench is None or t - last_quench >= _QUENCH_EVERY - 1e-9):
                self.lmp.command("velocity all set 0 0 0")
                self.lmp.command("set group all omega 0 0 0")
                last_quench = t

    def fill(self) -> FillReport:
        """Fill and settle; returns the report (also in ``self.fill_report``)."""
        s = self.scenario
        p = s.protocol
        t0 = time.perf_counter()
        self._start()
        self._define_dynamics(p.settle_friction, p.settle_friction)
        with tqdm(total=p.max_settle_time, unit="tau", desc="fill+settle", disable=not self.progress,
                  file=sys.stderr, dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} tau [{elapsed}<{remaining}{postfix}]") as bar:
            poured = 0.0
            if p.fill == "rain":
                self._rain()
            else:
                poured = self._pour(bar)
            t = self._settle(p.max_settle_time, p.settle_ke, bar, f"settling, friction {p.settle_friction:g}")
            self.lmp.command("velocity all set 0 0 0")
            self._define_dynamics(s.material.mu_particles, s.material.mu_walls)
            # with friction the packing barely moves; rolling rattlers (no rolling resistance in this model)
            # keep a small kinetic energy, so this phase is short and ends with a quench
            t += self._settle(max(2.0, 0.1 * p.max_settle_time), p.settle_ke, bar, "settling, study's friction")
        self.lmp.command("velocity all set 0 0 0")
        self.lmp.command("set group all omega 0 0 0")
        self.lmp.command("run 0")
        return self._report_packing(poured + t, t0)

    def _report_packing(self, settle_time: float, t0: float) -> FillReport:
        """Measure the packing as it is now (bulk phi on rank 0) into ``self.fill_report``."""
        frame = self.snapshot(0.0)
        phi, height = bulk_packing_fraction(frame) if frame is not None else (float("nan"), float("nan"))
        self.fill_report = FillReport(self.lmp.get_natoms(), phi, settle_time, height, time.perf_counter() - t0)
        return self.fill_report

    # ------------------------------------------------------------------ flow

    def snapshot(self, time_tau: float):
        """The current state as a Frame (on MPI rank 0; None on the other ranks)."""
        contacts = self.scenario.output.contacts
        if self.nprocs == 1:
            return frame_from_lammps(
                self.lmp,
                time=time_tau,
                pair_compute="gpair" if contacts else None,
                wall_fixes=self._wall_fix_ids() if contacts else (),
            )
        return snapshot_via_dumps(self.lmp, time_tau, self._dump_dir, self._wall_fix_ids() if contacts else (), contacts)

    def _start_flow(self):
        s = self.scenario
        g = s.geometry
        if s.protocol.flow == "drain":
            if self._has_slit:
                self.lmp.command("unfix base_slit")
        else:
            self.lmp.commands_list(
                [
                    f"region low block INF INF INF INF INF {g.frozen_below!r} units box",
                    "region right block 0 INF INF INF INF INF units box",
                    "group low region low",
                    "group right region right",
                    "group pusher intersect low right",
                    "group frozen subtract low pusher",
                    "group mobile subtract all low",
                    "velocity low set 0 0 0",
                ]
            )
            self._define_push_fixes()

    def _define_push_fixes(self):
        lmp = self.lmp
        lmp.command("unfix integrate")
        lmp.command("fix integrate mobile nve/sphere")
        lmp.command("fix freeze frozen freeze")  # after gravity and walls (LAMMPS_NOTES.md)
        lmp.command(f"fix push pusher move linear 0 0 {self.scenario.geometry.push_speed!r}")

    def _paths(self, out: Path):
        return out.with_name(out.name + ".restart"), out.with_name(out.name + ".state.json")

    def _checkpoint(self, out: Path, state: dict):
        restart, state_path = self._paths(out)
        tmp = restart.with_name(restart.name + ".tmp")
        self.lmp.command(f"write_restart {tmp}")  # collective; rank 0 writes the file
        if not self.is_root:
            return
        os.replace(tmp, restart)
        state_tmp = state_path.with_name(state_path.name + ".tmp")
        state_tmp.write_text(json.dumps({**state, "step": int(self.lmp.extract_global("ntimestep"))}, indent=1))
        os.replace(state_tmp, state_path)

    def _from_packing(self, packing: Path) -> FillReport:
        """Start from a settled packing saved by an earlier run (``RUN.h5.packing``) instead of filling."""
        s = self.scenario
        t0 = time.perf_counter()
        if not Path(packing).exists():
            raise FileNotFoundError(f"--packing {packing}: no such file (a run writes RUN.h5.packing after its fill)")
        self._start(Path(packing))
        g = s.geometry
        boxlo, boxhi, *_ = self.lmp.extract_box()
        if self.lmp.get_natoms() != g.n_particles or abs((boxhi[0] - boxlo[0]) - g.width) > 1e-9 or abs(
            (boxhi[1] - boxlo[1]) - g.depth
        ) > 1e-9:
            raise ValueError(
                f"--packing {packing}: {self.lmp.get_natoms()} particles in a {boxhi[0] - boxlo[0]:g} x "
                f"{boxhi[1] - boxlo[1]:g} container, but the scenario has {g.n_particles} in {g.width:g} x {g.depth:g}"
            )
        self._define_dynamics(s.material.mu_particles, s.material.mu_walls)
        self.lmp.command("run 0 post no")
        return self._report_packing(0.0, t0)

    def run(self, out, until: float | None = None, resume: bool = False, overwrite: bool = False,
            packing=None) -> Path:
        """Fill, settle and run the flow to ``until`` (default ``protocol.flow_time``), writing ``out``.

        ``packing``: a settled packing written by an earlier run (``RUN.h5.packing``, a LAMMPS restart
        file) to start the flow from instead of filling, e.g. the wide silo's packing for the pushing
        flow, or one packing drained through several slit widths. Its particle count and container
        must be the scenario's.
        """
        s = self.scenario
        out = Path(out)
        until = s.protocol.flow_time if until is None else float(until)
        if until < 0:
            raise ValueError(f"--until must be >= 0 tau, got {until}")
        restart, state_path = self._paths(out)
        steps_per_frame = s.steps_per_snapshot
        dt = s.material.dt
        metadata = {"scenario": s.to_dict(), "engine": "lammps", "lammps_wheel": "2025.7.22.4.0"}
        if resume:
            if not (out.exists() and restart.exists() and state_path.exists()):
                raise FileNotFoundError(
                    f"--resume: no checkpoint of {out} ({restart.name} and {state_path.name} are needed); "
                    "run without --resume to start afresh"
                )
            state = json.loads(state_path.read_text())
            if state.get("scenario_toml") != s.to_toml():
                raise ValueError(f"--resume: the scenario differs from the one {out} was started with ({state_path})")
            with load(out) as done:  # every rank reads it before rank 0 opens it for appending
                last_written = float(done.times[-1]) if len(done) else None
            self._dump_dir = _dump_dir(out)
            self._start(restart)
            self._define_dynamics(s.material.mu_particles, s.material.mu_walls, slit_open=state["flow_started"])
            if state["flow_started"] and s.protocol.flow == "push":
                self._define_push_fixes()
            self.fill_report = FillReport(**state["fill_report"])
            writer = RunWriter(out, mode="a") if self.is_root else None
            step0 = state["flow_step0"]
            if not state["flow_started"]:
                self._start_flow()
        else:
            if out.exists() and not overwrite:
                raise FileExistsError(f"{out} exists; pass --resume to continue it or --overwrite to start again")
            self._dump_dir = _dump_dir(out)
            report = self.fill() if packing is None else self._from_packing(packing)
            if packing is None:
                self.lmp.command(f"write_restart {out.with_name(out.name + '.packing')}")  # kept for reuse
            if self.is_root:
                for stale in (restart, state_path):
                    stale.unlink(missing_ok=True)
            if self.progress:
                print(report, file=sys.stderr)
            metadata["fill"] = report.__dict__
            metadata["packing"] = None if packing is None else str(packing)
            metadata["mpi_ranks"] = self.nprocs
            writer = (
                RunWriter(out, metadata=metadata, scenario_toml=s.to_toml(), precision=s.output.precision,
                          overwrite=overwrite)
                if self.is_root else None
            )
            last_written = None
            step0 = int(self.lmp.extract_global("ntimestep"))
            state = {"scenario_toml": s.to_toml(), "fill_report": report.__dict__, "flow_step0": step0,
                     "flow_started": False}
            self._checkpoint(out, state)
            self._start_flow()
        # a fresh force evaluation (the slit is open, the pusher defined) before the t = 0 snapshot,
        # so the contact computes are invoked anew at this step
        self.lmp.command("run 0 post no")
        state["flow_started"] = True
        last = last_written
        checkpoint_every = max(1, int(round(s.output.checkpoint_interval / s.output.snapshot_interval)))
        step = int(self.lmp.extract_global("ntimestep"))
        k = int(round((step - step0) / steps_per_frame))
        n_frames = int(math.floor(until / s.output.snapshot_interval + 1e-9)) + 1
        t_start = time.perf_counter()
        psteps = 0
        try:
            with tqdm(total=until, initial=k * s.output.snapshot_interval, unit="tau", desc="flow",
                      disable=not self.progress, file=sys.stderr, dynamic_ncols=True,
                      bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} tau [{elapsed}<{remaining}{postfix}]") as bar:
                while k < n_frames:
                    if k > 0 and step - step0 < k * steps_per_frame:
                        n_before = self.lmp.get_natoms()
                        self.lmp.command(f"run {steps_per_frame}")
                        psteps += n_before * steps_per_frame
                        bar.update(s.output.snapshot_interval)
                    step = int(self.lmp.extract_global("ntimestep"))
                    t = (step - step0) * dt
                    if last is None or t > last + 0.5 * dt:
                        frame = self.snapshot(t)
                        if writer is not None:
                            writer.append(frame)
                            rate = psteps / max(time.perf_counter() - t_start, 1e-9)
                            bar.set_postfix_str(f"t = {t:.2f} tau, {len(frame)} particles, {rate:.3g} particle-steps/s")
                    # after the snapshot: deleting atoms invalidates the neighbour list the contact computes walk
                    if s.protocol.flow == "drain":
                        self.lmp.command("delete_atoms region gone")
                    if k > 0 and k % checkpoint_every == 0:
                        self._checkpoint(out, state)
                    k += 1
        finally:
            if writer is not None:
                writer.close()
            self.close()
        self.particle_steps_per_second = psteps / max(time.perf_counter() - t_start, 1e-9)
        return out

    def close(self):
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None


# ---------------------------------------------------------------------- MPI snapshots


def _dump_dir(out: Path) -> Path:
    return out.with_name(f".{out.name}.dumps")


_ATOM_COLUMNS = "id radius mass x y z vx vy vz omegax omegay omegaz"


def _read_dump(path: Path, n_cols: int) -> np.ndarray:
    """The rows of a LAMMPS text dump (custom or local) after its 9 header lines."""
    with open(path) as fh:
        for _ in range(9):
            fh.readline()
        data = np.loadtxt(fh, ndmin=2)
    return data.reshape(-1, n_cols)


def snapshot_via_dumps(lmp, time_tau: float, folder: Path, wall_fixes, contacts: bool):
    """A Frame of a LAMMPS run on several MPI ranks, through dump files LAMMPS gathers on rank 0.

    ``write_dump`` is collective: every rank calls this; rank 0 reads the
    files (atoms sorted by id, with the wall fixes' ``contacts`` columns;
    the pair computes' rows) and returns the Frame, the others return None.
    Numbers are written with 17 significant digits, so nothing is lost.
    """
    from .lammps_frame import CONTACT_COLUMNS  # noqa: PLC0415

    rank = int(lmp.extract_setting("world_rank"))
    if rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
    atoms = folder / "atoms.txt"
    pairs = folder / "pairs.txt"
    wall_cols = " ".join(f"f_{fid}[{k}]" for fid in wall_fixes for k in range(1, 9))
    lmp.command(f"write_dump all custom {atoms} {_ATOM_COLUMNS} {wall_cols} modify sort id format float %.17g")
    if contacts:
        cols = " ".join([f"c_gpair_ids[{k}]" for k in (1, 2)] + [f"c_gpair[{k}]" for k in range(1, len(CONTACT_COLUMNS) + 1)])
        lmp.command(f"write_dump all local {pairs} {cols} modify format float %.17g")
    if rank != 0:
        return None
    a = _read_dump(atoms, 12 + 8 * len(wall_fixes))
    boxlo, boxhi, _, _, _, periodicity, _ = lmp.extract_box()
    from ..frame import Box  # noqa: PLC0415

    box = Box(np.asarray(boxlo, float), np.asarray(boxhi, float), np.asarray(periodicity, bool))
    walls = {fid: a[:, 12 + 8 * k : 20 + 8 * k] for k, fid in enumerate(wall_fixes)}
    pair_ids = pair_values = None
    if contacts:
        p = _read_dump(pairs, 2 + len(CONTACT_COLUMNS))
        pair_ids, pair_values = p[:, :2], p[:, 2:]
    frame = build_frame(time_tau, a[:, 0].astype(np.int64), a[:, 3:6], a[:, 6:9], a[:, 9:12], a[:, 1], a[:, 2], box,
                        pair_ids, pair_values, walls)
    for f in (atoms, pairs):
        f.unlink(missing_ok=True)
    return frame
