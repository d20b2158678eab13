"""Every LAMMPS command granel issues for the model and the geometry, in one place.

The contact law (:class:`granel.model.contact_law.HookeanHistory`), the container
(:class:`granel.model.geometry.Walls`: its typed surfaces) and blocks of space
(:class:`granel.model.geometry.Block`) become LAMMPS input here, as lists of
command strings; :class:`granel.simulation.engines.lammps.LammpsEngine` and the tests
that drive LAMMPS directly build their input from these functions and
nothing else. Facts about LAMMPS 22 Jul 2025 they rely on are in
docs/lammps.md:

* particles: ``pair_style gran/hooke/history kn kt gamma_n gamma_t mu 1``,
  ``fix nve/sphere``, ``units lj`` with d = m = g = 1;
* walls: the ``granular`` form, ``fix wall/gran granular hooke kn gamma_n
  tangential linear_history kt xgamma_t mu damping mass_velocity`` (the
  classic ``hooke/history`` wall form is wrong in this release);
* the container's surfaces, one fix each named after the surface: side
  planes an ``xplane`` wall, a flat base a ``zplane`` wall, solid pieces
  (a slit's base pieces: blocks; inclined walls: prisms with xz tilt) a
  region with ``side out`` and ``fix wall/gran/region``, so that a removable
  part (the slit's plug) goes by ``unfix`` of its fix (``fix wall/gran``
  refuses dynamic groups);
* fixes in the order gravity, walls, then freeze (a frozen particle must
  not feel the walls).

Numbers are written with ``repr``, so nothing is rounded.
"""

from __future__ import annotations

import math

from ...model.contact_law import HookeanHistory
from ...errors import EngineError
from ...files.lammps_convert import CONTACT_COLUMNS
from ...model.geometry import SLIT, BaseBlock, Block, FlatBase, InclinedWall, PeriodicSides, SidePlanes, Walls

__all__ = [
    "BASE_PIECES",
    "CONTACT_COLUMNS",
    "SIDE_WALLS",
    "base_fix_ids",
    "base_region_commands",
    "block_region",
    "box_commands",
    "contact_compute_commands",
    "pair_commands",
    "particle_commands",
    "wall_commands",
    "wall_fix_ids",
    "wall_law",
]

#: ID of the side walls' fix.
SIDE_WALLS = "walls"
#: IDs of the base's pieces when it has a slit (left, slit, right); regions and fixes share them.
BASE_PIECES = ("base_left", "base_slit", "base_right")


def _num(value: float) -> str:
    """A LAMMPS number: repr of the float, INF for infinities."""
    value = float(value)
    if math.isinf(value):
        return "INF"  # LAMMPS's INF is infinite in the direction of the bound it stands for
    return repr(value)


def box_commands(container: Walls, bottom: float, top: float) -> list[str]:
    """Units, atom style and the simulation box: walls' x range, periodic y, z from ``bottom`` to ``top``.

    ``boundary f p fm``: the top grows if a particle rises above it (``p p fm``: a container periodic in x,
    :class:`~granel.model.geometry.PeriodicSides`).
    ``atom_modify map array`` lets granel look atoms up by id.
    """
    h = container.half_width
    return [
        "units lj",
        "atom_style sphere",
        "atom_modify map array",
        "dimension 3",
        f"boundary {'p' if container.periodic_x else 'f'} p fm",
        "newton on",
        "comm_modify vel yes",
        f"region box block {_num(-h)} {_num(h)} 0 {_num(container.depth)} {_num(bottom)} {_num(top)} units box",
        "create_box 1 box",
    ]


def block_region(region_id: str, block: Block, side: str = "in") -> str:
    """``region ID block ...`` for a :class:`~granel.model.geometry.Block` (infinite bounds become INF)."""
    bounds = " ".join(f"{_num(lo)} {_num(hi)}" for lo, hi in zip(block.lo, block.hi))
    extra = "" if side == "in" else f" side {side}"
    return f"region {region_id} block {bounds}{extra} units box"


def pair_commands(law: HookeanHistory, mu_particles: float | None = None) -> list[str]:
    """The particle-particle contact law; ``mu_particles`` overrides the law's friction (e.g. 0 to settle)."""
    mu = law.mu_particles if mu_particles is None else mu_particles
    return [
        f"pair_style gran/hooke/history {law.kn!r} {law.kt!r} {law.gamma_n!r} {law.gamma_t!r} {float(mu)!r} 1",
        "pair_coeff * *",
    ]


def wall_law(law: HookeanHistory, mu_walls: float | None = None) -> str:
    """The ``granular`` wall model of ``fix wall/gran`` equal to the particles' law (friction ``mu_walls``)."""
    mu = law.mu_walls if mu_walls is None else mu_walls
    return (
        f"granular hooke {law.kn!r} {law.gamma_n!r} tangential linear_history {law.kt!r} "
        f"{law.wall_damping_ratio!r} {float(mu)!r} damping mass_velocity"
    )


def wall_fix_ids(container: Walls, removed=()) -> list[str]:
    """IDs of the container's wall fixes (one per surface, its name, but the period of a container periodic
    in x, which is no wall) without those of the ``removed`` parts."""
    return [w.name for w in container.surfaces if w.part not in removed and not isinstance(w, PeriodicSides)]


def base_fix_ids(container: Walls, slit_open: bool = False) -> list[str]:
    """IDs of the base's wall fixes: every surface but the side walls (the slit's plug left out once open)."""
    gone = (SLIT,) if slit_open else ()
    return [w.name for w in container.surfaces[1:] if w.part not in gone]


def _region(w, depth: float) -> str | None:
    """The ``region`` command of a solid surface (``side out``), None for a plane."""
    if isinstance(w, BaseBlock):
        return block_region(w.name, Block((w.xlo, -math.inf, -math.inf), (w.xhi, math.inf, w.ztop)), side="out")
    if isinstance(w, InclinedWall):
        # y bounded, one period beyond the box on each side (farther than any particle's reach), so that
        # only the xz faces, edges and corners act; a finite solid is what region_prism.cpp is written for
        return (f"region {w.name} prism {_num(w.xlo)} {_num(w.xhi)} {_num(-depth)} {_num(2.0 * depth)} "
                f"{_num(w.zlo)} {_num(w.zhi)} 0.0 {_num(w.tilt)} 0.0 side out units box")
    return None


def base_region_commands(container: Walls) -> list[str]:
    """Regions of the container's solid walls (blocks and prisms, ``side out``); issue them once."""
    return [r for r in (_region(w, container.depth) for w in container.surfaces) if r is not None]


def wall_commands(container: Walls, law: HookeanHistory, mu_walls: float | None = None,
                  slit_open: bool = False, contacts: bool = True, removed=()) -> list[str]:
    """Every surface of the container as a wall fix (``contacts``: with the per-atom arrays granel reads),
    without those of the ``removed`` parts (``slit_open``: the slit's plug). The one place that maps
    surface kinds to LAMMPS walls (with :func:`_region`).

    Issue :func:`base_region_commands` once before the first call.
    """
    model = wall_law(law, mu_walls)
    tail = " contacts" if contacts else ""
    gone = set(removed) | ({SLIT} if slit_open else set())
    cmds = []
    for w in container.surfaces:
        if w.part in gone or isinstance(w, PeriodicSides):
            continue
        if isinstance(w, SidePlanes):
            cmds.append(f"fix {w.name} all wall/gran {model} xplane {_num(w.lo)} {_num(w.hi)}{tail}")
        elif isinstance(w, FlatBase):
            cmds.append(f"fix {w.name} all wall/gran {model} zplane {_num(w.z)} NULL{tail}")
        elif isinstance(w, (BaseBlock, InclinedWall)):
            cmds.append(f"fix {w.name} all wall/gran/region {model} region {w.name}{tail}")
        else:
            raise EngineError(f"the LAMMPS engine builds no {w.kind} wall yet ({w.name}); its walls are "
                              "planes, blocks and inclined walls (prisms)")
    return cmds


def particle_commands(group: str, diameter: float, density: float) -> list[str]:
    """Diameter and density of a group's particles (``set`` also gives them their mass)."""
    return [f"set group {group} diameter {float(diameter)!r}", f"set group {group} density {float(density)!r}"]


def contact_compute_commands(pair_compute: str = "gpair", group: str = "all") -> list[str]:
    """The two local computes the frame converter reads particle contacts from (row for row the same pairs)."""
    return [
        f"compute {pair_compute} {group} pair/local {' '.join(CONTACT_COLUMNS)} cutoff radius",
        f"compute {pair_compute}_ids {group} property/local patom1 patom2 cutoff radius",
    ]
