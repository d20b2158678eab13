"""The Engine protocol: the primitives the simulation driver (:mod:`granel.simulation.driver`) calls.

An engine owns one simulation's state (particles, contact histories, walls,
groups) and knows nothing of phases, schedules or files beyond its own
checkpoint format: the driver decides when to fill, settle, restore
friction, remove and restore a part of the container (the slit's plug), push,
delete, snapshot and checkpoint, and the
same driver runs every engine.

Rules every engine follows (checked by ``tests/engines/``, the conformance
suite, for every engine in :data:`granel.simulation.engines.ENGINES`):

* **Identity.** A particle id names one particle for the whole simulation:
  deletion keeps the others' ids, insertion gives ids never used before,
  :meth:`Engine.save` / :meth:`Engine.restore` keep them.
* **Units** are granel's (docs/physics.md): d, m, g, tau; gravity along -z unless
  :meth:`Engine.tilt_gravity` tilts it (an inclined chute).
* **MPI.** An engine that runs on several processes makes every rank take
  the same calls; :meth:`Engine.snapshot` returns the Frame on the root rank
  and None on the others; ``is_root`` tells which.
* **Errors** it raises on purpose are :class:`granel.errors.EngineError`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ...model.contact_law import HookeanHistory
from ...model.geometry import Block, Walls
from ...model.frame import Frame

__all__ = ["Engine"]


@runtime_checkable
class Engine(Protocol):
    """What a simulation engine provides. Times are in steps of the ``dt`` given to :meth:`build`."""

    #: registry name, e.g. "lammps"; recorded in the run file
    name: str
    #: True on the process that writes files (rank 0); always True for a single process
    is_root: bool

    def build(self, container: Walls, law: HookeanHistory, *, dt: float, gravity: float = 1.0,
              bottom: float = -10.0, top: float) -> None:
        """Create an empty container between z = ``bottom`` and ``top`` with the contact law: every surface of
        ``container`` a wall (:mod:`granel.model.geometry`; an engine refuses a kind it cannot build with an
        :class:`~granel.errors.EngineError`), every part in place."""

    def restore(self, path, container: Walls, law: HookeanHistory, *, dt: float, gravity: float = 1.0,
                state: dict | None = None) -> None:
        """Continue from what :meth:`save` wrote to ``path``; ``state`` is what it returned (None: a packing)."""

    def save(self, path) -> dict:
        """Write the whole simulation state to ``path`` (atomically) and return a JSON-serialisable dict that
        :meth:`restore` needs with it (friction, removed parts, groups, the largest id used)."""

    def close(self) -> None:
        """Release the engine's resources; the instance cannot be used afterwards."""

    def versions(self) -> dict:
        """Engine name and versions, recorded in the run file's metadata."""

    def insert_random(self, block: Block, n: int, *, seed: int, diameter: float, density: float,
                      velocity=(0.0, 0.0, 0.0), min_distance: float | None = None,
                      max_tries: int = 1000) -> np.ndarray:
        """Up to ``n`` spheres at random, without overlap, inside ``block``; returns their (new) ids."""

    def insert(self, x, v, omega, *, diameter: float, density: float) -> np.ndarray:
        """Spheres at the given positions (N, 3), velocities and spins; returns their (new) ids."""

    def n_particles(self) -> int:
        """Particles in the simulation now (all ranks)."""

    @property
    def step(self) -> int:
        """Time steps taken since the simulation was built (kept by save/restore)."""

    def advance(self, n_steps: int) -> None:
        """Integrate ``n_steps`` steps."""

    def refresh(self) -> None:
        """Bring forces and contacts up to date with the current positions without taking a step."""

    def kinetic_energy(self) -> float:
        """Total translational kinetic energy (m g d)."""

    def quench(self) -> None:
        """Zero every velocity and spin, keeping positions and contact histories."""

    def continue_advance(self, n_steps: int) -> None:
        """Integrate ``n_steps`` steps continuing the last ones, where only velocities have changed since
        (:meth:`mix_velocities`, :meth:`quench`): an engine may skip its per-run setup (FIRE's short
        blocks, :mod:`granel.simulation.fire`)."""

    def velocity_force_sums(self) -> tuple[float, float, float]:
        """Sums over every particle of F.v, v.v and F.F (F: the total force of the last step, contacts,
        walls and gravity together); the same on every MPI rank."""

    def mix_velocities(self, keep: float, along_force: float) -> None:
        """Set every velocity to ``keep`` v + ``along_force`` F (F as in :meth:`velocity_force_sums`);
        spins are kept."""

    def set_friction(self, mu_particles: float, mu_walls: float) -> None:
        """Change the friction coefficients of the contact law (particles, walls) from now on."""

    def set_timestep(self, dt: float) -> None:
        """Integrate with the time step ``dt`` (tau) from now on (a fill may settle on a coarser one)."""

    def remove_part(self, part: str) -> None:
        """Remove the walls of the container's part ``part`` (the slit's plug, ``"slit"``: the slit opens);
        an :class:`~granel.errors.EngineError` if the container has no such part."""

    def restore_part(self, part: str) -> int:
        """Put the walls of part ``part`` back (the plug: arresting a drainage). Particles whose centres
        lie in a restored piece of base or less than the largest radius above its top are deleted first
        (the wall would overlap them); returns how many."""

    def tilt_gravity(self, angle: float) -> None:
        """From now on gravity (the magnitude given to :meth:`build`) points ``angle`` degrees from -z towards
        +x: (sin, 0, -cos) (an inclined chute's flow runs along +x); kept by :meth:`save` / :meth:`restore`.
        An engine that cannot tilt it refuses any angle but 0 (:class:`~granel.errors.EngineError`)."""

    def stop_moving(self) -> None:
        """The rigidly moved particles stop and stay where they are (arresting a push)."""

    def freeze(self, block: Block) -> None:
        """Hold the particles now in ``block`` where they are, from now on."""

    def move(self, block: Block, velocity) -> None:
        """Move the particles now in ``block`` rigidly at ``velocity`` (d/tau) from now on."""

    def delete_below(self, z: float) -> int:
        """Delete every particle whose centre is below ``z``; returns how many."""

    def positions(self) -> np.ndarray:
        """(N, 3) particle centres (d), periodic coordinates wrapped into the box, in no particular order:
        the same array on every MPI rank (collective), so that every rank can take the same decision
        from it (a fill's packing fraction)."""

    def snapshot(self, time: float, contacts: bool = True) -> Frame | None:
        """The current state as a Frame (particle and wall contacts with ``contacts``); None on non-root ranks."""
