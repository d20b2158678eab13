"""The LAMMPS engine: granel's :class:`~granel.simulation.engines.base.Engine` primitives as LAMMPS commands.

What LAMMPS is asked to do is spelled out in
:mod:`granel.simulation.engines.lammps_input` (the contact law, the walls, the slit);
the protocol (fill, settle, friction, flow, snapshots, checkpoints) is the
driver's, :mod:`granel.simulation.driver`. One instance drives one in-process LAMMPS
(``lammps.lammps()``), on one MPI rank or, when the process was started by
an MPI launcher (``mpiexec -n N granel run ...``), on every rank of
``MPI_COMM_WORLD``: every rank makes the same calls; :meth:`snapshot`
returns the Frame on rank 0 and None elsewhere.

Particle identity: LAMMPS's ``delete_atoms`` renumbers every atom id
(``compress yes``) unless told ``compress no``, even when it deletes
nothing; :meth:`delete_below` always passes ``compress no``, and
:meth:`insert_random` gives new particles ids above every id used so far
(``create_atoms`` numbers from the current largest id; the engine refuses
an insertion that would reuse the id of a deleted particle).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ...model.contact_law import HookeanHistory
from ...model.geometry import BaseBlock, Block, Walls, tilted_gravity
from ...errors import EngineError, InputError
from .lammps_extract import define_contact_computes, frame_from_lammps, snapshot_via_dumps
from .lammps_input import (
    base_region_commands,
    block_region,
    box_commands,
    pair_commands,
    particle_commands,
    wall_commands,
    wall_fix_ids,
)
from .lammps_library import lammps_versions, new_lammps

__all__ = ["LammpsEngine"]

_SKIN = 0.2  # neighbour skin, d
#: create_atoms random takes a seed that fits a C int and is positive (LAMMPS's Park-Miller generator)
LAMMPS_MAX_SEED = 2**31 - 1


def _quoted(path) -> str:
    """A path as one LAMMPS word (double quotes; the driver refuses paths LAMMPS cannot take)."""
    text = str(path)
    if '"' in text:
        raise InputError(f"{text}: a path with a double quote cannot be passed to LAMMPS; rename it")
    return f'"{text}"'


class LammpsEngine:
    """LAMMPS (the PyPI wheel, GRANULAR and OPENMP packages) behind granel's Engine protocol.

    Parameters
    ----------
    threads : OpenMP threads per MPI rank for LAMMPS's OPENMP styles (1: the plain styles).
    """

    name = "lammps"

    def __init__(self, threads: int = 1):
        if not isinstance(threads, int) or threads < 1:
            raise InputError(f"threads must be a whole number >= 1, got {threads!r}")
        self.threads = threads
        self.lmp = None
        self.rank, self.nprocs = 0, 1
        self._dump_dir: Path | None = None
        self._max_id = 0  # the largest id ever given to a particle of this simulation

    # ------------------------------------------------------------------ life cycle

    @property
    def is_root(self) -> bool:
        return self.rank == 0

    def _new_instance(self):
        args = ["-sf", "omp", "-pk", "omp", str(self.threads)] if self.threads > 1 else []
        self.lmp = new_lammps(cmdargs=args)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.nprocs = int(self.lmp.extract_setting("world_size"))
        # split the domain across the width only: the tall, mostly empty box above a settled packing
        # would otherwise leave the upper ranks idle
        self.lmp.command("processors * 1 1")
        if self.nprocs > 1 and self.is_root:
            self._dump_dir = Path(tempfile.mkdtemp(prefix="granel-lammps-dumps-"))

    def _settings(self, dt: float):
        self.lmp.commands_list(
            [f"neighbor {_SKIN!r} bin", "neigh_modify delay 0 every 1 check yes", f"timestep {float(dt)!r}", "thermo 0"]
        )
        self.lmp.commands_list(base_region_commands(self.container))

    def build(self, container: Walls, law: HookeanHistory, *, dt: float, gravity: float = 1.0,
              bottom: float = -10.0, top: float) -> None:
        """An empty container (walls, base with its slit closed) with the contact law at its own friction."""
        self.container, self.law, self.dt, self.gravity = container, law, float(dt), float(gravity)
        self._new_instance()
        self.lmp.commands_list(box_commands(container, bottom, top))
        self._settings(dt)
        self.state = self._initial_state()
        self._define_dynamics()

    def restore(self, path, container: Walls, law: HookeanHistory, *, dt: float, gravity: float = 1.0,
                state: dict | None = None) -> None:
        """Continue from a file written by :meth:`save` (or a settled packing), with the state it returned.

        ``state`` None: the law's friction, the slit closed, nothing frozen or moved (a packing).
        """
        path = Path(path)
        if not path.is_file():
            raise EngineError(f"{path}: no such LAMMPS restart file")
        self.container, self.law, self.dt, self.gravity = container, law, float(dt), float(gravity)
        self._new_instance()
        self.lmp.command(f"read_restart {_quoted(path)}")
        boxlo, boxhi, *_ = self.lmp.extract_box()
        if abs((boxhi[0] - boxlo[0]) - container.width) > 1e-9 or abs((boxhi[1] - boxlo[1]) - container.depth) > 1e-9:
            raise EngineError(
                f"{path}: a {boxhi[0] - boxlo[0]:g} x {boxhi[1] - boxlo[1]:g} d container, but the scenario's is "
                f"{container.width:g} x {container.depth:g} d"
            )
        self._settings(dt)
        self.state = _removed_parts(dict(state)) if state else self._initial_state()
        self._max_id = max(int(self.state.get("max_id", 0)), self._tag_max())
        self._define_dynamics()
        self.lmp.command("run 0 post no")

    def _initial_state(self) -> dict:
        """The dynamics of a new container or a packing: the law's friction, the slit closed, nothing held."""
        return {"mu_particles": self.law.mu_particles, "mu_walls": self.law.mu_walls, "removed": [], "groups": []}

    def save(self, path) -> dict:
        """Write the whole state (LAMMPS restart file, atomically) and return what :meth:`restore` needs with it."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        self.lmp.command(f"write_restart {_quoted(tmp)}")  # collective; rank 0 writes
        if self.is_root:
            os.replace(tmp, path)
        return {**self.state, "max_id": self._max_id}

    def close(self):
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None
        if self._dump_dir is not None:
            shutil.rmtree(self._dump_dir, ignore_errors=True)
            self._dump_dir = None

    def versions(self) -> dict:
        """What goes into the run file's metadata: the engine's name and LAMMPS's own version."""
        return {"engine": self.name, **lammps_versions(self.lmp), "mpi_ranks": self.nprocs, "threads": self.threads}

    # ------------------------------------------------------------------ dynamics

    def _define_dynamics(self):
        """(Re)define pair style, integrator, gravity, walls, freeze and move, in the order docs/lammps.md asks."""
        lmp, st = self.lmp, self.state
        lmp.commands_list(pair_commands(self.law, st["mu_particles"]))
        fixes = ["integrate", "gravity", *wall_fix_ids(self.container)]
        fixes += [f"granel_{g['kind']}{k}" for k, g in enumerate(st["groups"])]
        for fid in fixes:
            if lmp.has_id("fix", fid):
                lmp.command(f"unfix {fid}")
        held = [g["name"] for g in st["groups"]]
        if held:
            if lmp.has_id("group", "granel_mobile"):
                lmp.command("group granel_mobile delete")
            lmp.command(f"group granel_mobile subtract all {' '.join(held)}")
        lmp.command(f"fix integrate {'granel_mobile' if held else 'all'} nve/sphere")
        if self.gravity:
            gx, _, gz = tilted_gravity(st.get("gravity_angle", 0.0))
            lmp.command(f"fix gravity all gravity {self.gravity!r} vector {gx!r} 0 {gz!r}")
        lmp.commands_list(wall_commands(self.container, self.law, st["mu_walls"], removed=st["removed"]))
        for k, g in enumerate(st["groups"]):  # after gravity and walls: a frozen particle feels nothing
            hold = self._hold_fix(k, g)
            if hold is not None:
                lmp.command(hold)
        if not lmp.has_id("compute", "gpair"):
            define_contact_computes(lmp, "gpair")
        if not lmp.has_id("compute", "granel_ke"):
            lmp.command("compute granel_ke all ke")

    def set_friction(self, mu_particles: float, mu_walls: float) -> None:
        self.state.update(mu_particles=float(mu_particles), mu_walls=float(mu_walls))
        self._define_dynamics()

    def set_timestep(self, dt: float) -> None:
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise InputError(f"set_timestep: dt must be a positive number of tau, got {dt!r}")
        self.dt = dt
        self.lmp.command(f"timestep {dt!r}")

    def remove_part(self, part: str) -> None:
        self.container.check_part(part, "remove_part")
        if part not in self.state["removed"]:
            for w in self.container.of_part(part):
                self.lmp.command(f"unfix {w.name}")
            self.state["removed"] = [*self.state["removed"], part]

    def restore_part(self, part: str) -> int:
        self.container.check_part(part, "restore_part")
        if part not in self.state["removed"]:
            return 0
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR  # noqa: PLC0415

        n_before = self.n_particles()
        if not self.lmp.has_id("compute", "granel_rmax"):
            self.lmp.command("variable granel_radius atom radius")
            self.lmp.command("compute granel_rmax all reduce max v_granel_radius")
        r_max = float(self.lmp.extract_compute("granel_rmax", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR))
        for w in self.container.of_part(part):
            if not isinstance(w, BaseBlock):
                raise EngineError(f"restore_part: only pieces of base can be put back, not the {w.kind} {w.name}")
            if self.lmp.has_id("region", "granel_plug"):
                self.lmp.command("region granel_plug delete")
            self.lmp.command(block_region("granel_plug", Block((w.xlo, -math.inf, -math.inf),
                                                               (w.xhi, math.inf, w.ztop + r_max))))
            self.lmp.command("delete_atoms region granel_plug compress no")
        # only the part's walls are added (redefining the others would drop their shear histories); the
        # freeze and move fixes are redefined after it, so that held particles still feel nothing
        names = {w.name for w in self.container.of_part(part)}
        self.lmp.commands_list([c for c in wall_commands(self.container, self.law, self.state["mu_walls"])
                                if c.split()[1] in names])
        self.state["removed"] = [p for p in self.state["removed"] if p != part]
        for k, g in enumerate(self.state["groups"]):
            hold = self._hold_fix(k, g)
            if hold is not None:
                self.lmp.command(f"unfix granel_{g['kind']}{k}")
                self.lmp.command(hold)
        return n_before - self.n_particles()

    def tilt_gravity(self, angle: float) -> None:
        """Gravity at ``angle`` degrees from -z towards +x from now on (``fix gravity ... vector``; the
        fixes are redefined in their order)."""
        angle = float(angle)
        if not (math.isfinite(angle) and -90.0 < angle < 90.0):
            raise InputError(f"tilt_gravity: an angle between -90 and 90 degrees from -z, got {angle!r}")
        self.state["gravity_angle"] = angle
        self._define_dynamics()

    def stop_moving(self) -> None:
        """LAMMPS allows one ``fix freeze``: a stopped group joins the frozen group (a fix acts on its
        group's members as they are each step), or becomes the frozen group if there is none."""
        groups = self.state["groups"]
        frozen = next((g for g in groups if g["kind"] == "freeze"), None)
        for k, g in enumerate(groups):
            if g["kind"] != "move":
                continue
            self.lmp.command(f"unfix granel_move{k}")
            self.lmp.command(f"velocity {g['name']} set 0.0 0.0 0.0 units box")
            g.pop("velocity", None)
            if frozen is None:
                g["kind"] = "freeze"
                frozen = g
                self.lmp.command(self._hold_fix(k, g))
            else:
                g["kind"] = "stopped"
                self.lmp.command(f"group {frozen['name']} union {frozen['name']} {g['name']}")

    @staticmethod
    def _hold_fix(k: int, group: dict) -> str | None:
        """The fix that holds group number ``k``: frozen, moved rigidly at its velocity, or none for a
        stopped group (its particles belong to the frozen group)."""
        if group["kind"] == "freeze":
            return f"fix granel_freeze{k} {group['name']} freeze"
        if group["kind"] == "stopped":
            return None
        vx, vy, vz = group["velocity"]
        return f"fix granel_move{k} {group['name']} move linear {vx!r} {vy!r} {vz!r}"

    def _hold(self, kind: str, block: Block, velocity=None) -> None:
        """Put the particles now in ``block`` (and not already held) in a new static group, frozen or moved."""
        k = len(self.state["groups"])
        name = f"granel_{kind}_group{k}"
        self.lmp.command(block_region(f"granel_region{k}", block))
        self.lmp.command(f"group {name} region granel_region{k}")
        for g in self.state["groups"]:
            self.lmp.command(f"group {name} subtract {name} {g['name']}")
        entry = {"kind": kind, "name": name}
        if velocity is not None:
            entry["velocity"] = [float(v) for v in velocity]
        vx, vy, vz = entry.get("velocity", (0.0, 0.0, 0.0))
        self.lmp.command(f"velocity {name} set {vx!r} {vy!r} {vz!r} units box")
        self.state["groups"].append(entry)
        self._define_dynamics()

    def freeze(self, block: Block) -> None:
        """From now on the particles in ``block`` stay where they are, feeling nothing (``fix freeze``)."""
        self._hold("freeze", block)

    def move(self, block: Block, velocity) -> None:
        """From now on the particles in ``block`` move rigidly at ``velocity`` (d/tau; ``fix move linear``)."""
        self._hold("move", block, velocity)

    # ------------------------------------------------------------------ particles

    def _tag_max(self) -> int:
        return max(0, int(self.lmp.extract_global("map_tag_max")))

    def n_particles(self) -> int:
        return int(self.lmp.get_natoms())

    def insert_random(self, block: Block, n: int, *, seed: int, diameter: float, density: float,
                      velocity=(0.0, 0.0, 0.0), min_distance: float | None = None, max_tries: int = 1000) -> np.ndarray:
        """Up to ``n`` particles at random in ``block``, no closer than ``min_distance`` (default: touching).

        Returns the new particles' ids (the same array on every rank), all above every id used before.
        """
        if n <= 0:
            return np.zeros(0, np.int64)
        if not 1 <= int(seed) <= LAMMPS_MAX_SEED:
            raise InputError(f"insert_random: seed {seed} is outside LAMMPS's range 1..{LAMMPS_MAX_SEED}")
        before = self._tag_max()
        if before < self._max_id:
            raise EngineError(
                f"insert_random: LAMMPS would give new particles ids from {before + 1}, but ids up to {self._max_id} "
                "were used by particles since deleted; LAMMPS cannot insert with fresh ids after deleting the "
                "highest one (insert before deleting)"
            )
        n_before = self.n_particles()
        gap = float(diameter if min_distance is None else min_distance)
        if self.lmp.has_id("region", "granel_insert"):
            self.lmp.command("region granel_insert delete")
        self.lmp.command(block_region("granel_insert", block))
        self.lmp.command(f"create_atoms 1 random {int(n)} {int(seed)} granel_insert overlap {gap!r} "
                         f"maxtry {int(max_tries)}")
        made = self.n_particles() - n_before
        if made == 0:
            return np.zeros(0, np.int64)
        first, last = before + 1, self._tag_max()
        if last - first + 1 != made:
            raise EngineError(f"insert_random: {made} particles created but ids {first}..{last} assigned")
        return self._give_properties(first, last, diameter, density, velocity)

    def _give_properties(self, first: int, last: int, diameter: float, density: float, velocity) -> np.ndarray:
        """Size, density and (unless ``velocity`` is None) one velocity for the new particles with ids
        first..last; returns their ids."""
        self.lmp.command(f"group granel_new id {first}:{last}")
        self.lmp.commands_list(particle_commands("granel_new", diameter, density))
        if velocity is not None:
            vx, vy, vz = (float(v) for v in velocity)
            self.lmp.command(f"velocity granel_new set {vx!r} {vy!r} {vz!r} units box")
        self.lmp.command("group granel_new delete")
        self._max_id = last
        return np.arange(first, last + 1, dtype=np.int64)

    def insert(self, x, v, omega, *, diameter: float, density: float) -> np.ndarray:
        """Particles at given positions (N, 3) with velocities and spins; returns their new ids.

        All at once through the library's ``create_atoms`` (every rank passes the same arrays and keeps
        the particles in its subdomain), then ``set`` for their size and density; spins one ``set`` per
        spinning particle.
        """
        x, v, omega = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (x, v, omega))
        if not len(x) == len(v) == len(omega):
            raise InputError(f"insert: x, v and omega need one row per particle, got {len(x)}, {len(v)}, {len(omega)}")
        first = self._tag_max() + 1
        if first <= self._max_id:
            raise EngineError("insert: LAMMPS would reuse the id of a deleted particle; insert before deleting")
        if len(x) == 0:
            return np.zeros(0, np.int64)
        n, n_before = len(x), self.n_particles()
        ids = list(range(first, first + n))
        made = self.lmp.create_atoms(n, ids, [1] * n, x.ravel().tolist(), v.ravel().tolist())
        if self.n_particles() - n_before != n:
            lo, hi = self.lmp.extract_box()[:2]
            raise EngineError(f"insert: {self.n_particles() - n_before} of {n} particles created ({made} on this "
                              f"rank): every position must lie inside the box {lo} - {hi}")
        ids = self._give_properties(first, first + n - 1, diameter, density, None)
        for tag, wk in zip(ids.tolist(), omega.tolist()):
            if any(wk):
                self.lmp.command(f"set atom {tag} omega {wk[0]!r} {wk[1]!r} {wk[2]!r}")
        return ids

    def delete_below(self, z: float) -> int:
        """Delete every particle with its centre below ``z``; ids of the others are kept. Returns how many."""
        n_before = self.n_particles()
        if self.lmp.has_id("region", "granel_gone"):
            self.lmp.command("region granel_gone delete")
        self.lmp.command(block_region("granel_gone", Block.below(z)))
        self.lmp.command("delete_atoms region granel_gone compress no")
        return n_before - self.n_particles()

    # ------------------------------------------------------------------ time

    @property
    def step(self) -> int:
        return int(self.lmp.extract_global("ntimestep"))

    def advance(self, n_steps: int) -> None:
        if n_steps > 0:
            self.lmp.command(f"run {int(n_steps)}")

    def kinetic_energy(self) -> float:
        """Translational kinetic energy of all particles (m g d), summed over the MPI ranks."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR  # noqa: PLC0415

        if self.n_particles() == 0:
            return 0.0
        return float(self.lmp.extract_compute("granel_ke", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR))

    def quench(self) -> None:
        """Zero every velocity and spin (shear histories and positions are kept)."""
        self.lmp.command("velocity all set 0 0 0")
        self.lmp.command("set group all omega 0 0 0")

    def refresh(self) -> None:
        """Evaluate the forces anew without moving (``run 0``): the next snapshot describes this instant."""
        self.lmp.command("run 0 post no")

    # ------------------------------------------------------------------ relaxation (granel.simulation.fire)

    def continue_advance(self, n_steps: int) -> None:
        """``n_steps`` steps continuing the last run (``run N pre no post no``: no setup, no new force
        evaluation first): only velocities may have changed since it (:meth:`mix_velocities`, :meth:`quench`)."""
        if n_steps > 0:
            self.lmp.command(f"run {int(n_steps)} pre no post no")

    def _define_fire(self):
        lmp = self.lmp
        if lmp.has_id("compute", "granel_fire"):
            return
        lmp.commands_list([
            "variable granel_fire_p atom fx*vx+fy*vy+fz*vz",
            "variable granel_fire_v2 atom vx*vx+vy*vy+vz*vz",
            "variable granel_fire_f2 atom fx*fx+fy*fy+fz*fz",
            "compute granel_fire all reduce sum v_granel_fire_p v_granel_fire_v2 v_granel_fire_f2",
            "variable granel_fire_keep equal 1.0",
            "variable granel_fire_along equal 0.0",
            *(f"variable granel_fire_v{a} atom v_granel_fire_keep*v{a}+v_granel_fire_along*f{a}" for a in "xyz"),
        ])

    def velocity_force_sums(self) -> tuple[float, float, float]:
        """Sums over every particle (all ranks) of F.v, v.v and F.F, with F the total force of the last
        step (contacts, walls, gravity) and v the velocity after it."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR  # noqa: PLC0415

        if self.n_particles() == 0:
            return 0.0, 0.0, 0.0
        self._define_fire()
        sums = self.lmp.extract_compute("granel_fire", LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR)
        return float(sums[0]), float(sums[1]), float(sums[2])

    def mix_velocities(self, keep: float, along_force: float) -> None:
        """v <- keep v + along_force F for every particle (spins kept)."""
        self._define_fire()
        self.lmp.commands_list([f"variable granel_fire_keep equal {float(keep)!r}",
                                f"variable granel_fire_along equal {float(along_force)!r}",
                                "velocity all set v_granel_fire_vx v_granel_fire_vy v_granel_fire_vz units box"])

    # ------------------------------------------------------------------ output

    def wall_fix_ids(self) -> list[str]:
        return wall_fix_ids(self.container, self.state["removed"])

    def positions(self) -> np.ndarray:
        """Every particle's centre on every rank (LAMMPS's gather_atoms, ordered by id), y wrapped into the
        periodic depth (LAMMPS wraps only when it rebuilds its neighbour lists)."""
        n = self.n_particles()
        if n == 0:
            return np.zeros((0, 3))
        x = np.ctypeslib.as_array(self.lmp.gather_atoms("x", 1, 3)).reshape(n, 3).copy()
        depth = self.container.depth
        x[:, 1] -= depth * np.floor(x[:, 1] / depth)
        if self.container.periodic_x:
            h = self.container.half_width
            x[:, 0] -= self.container.width * np.floor((x[:, 0] + h) / self.container.width)
        return x

    def snapshot(self, time: float, contacts: bool = True):
        """The current state as a Frame on rank 0 (None on the other ranks); call :meth:`refresh` first
        if nothing has run since the last change."""
        walls = self.wall_fix_ids() if contacts else ()
        if self.nprocs == 1:
            return frame_from_lammps(self.lmp, time=time, pair_compute="gpair" if contacts else None,
                                     wall_fixes=walls)
        folder = self._dump_dir if self.is_root else Path("granel-unused")
        return snapshot_via_dumps(self.lmp, time, folder, walls, contacts)


def _removed_parts(state: dict) -> dict:
    """An engine state with its removed parts (a state of an older granel says ``slit_open`` instead)."""
    if "removed" not in state:
        state["removed"] = ["slit"] if state.pop("slit_open", False) else []
    return state
