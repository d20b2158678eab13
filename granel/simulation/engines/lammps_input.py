"""Every LAMMPS command granel issues for the model and the geometry, in one place.

The contact law (:class:`granel.model.contact_law.HookeanHistory`), the container
(:class:`granel.model.geometry.SlitSilo`) and blocks of space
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
* a base with a slit: three block regions with ``side out`` (left of the
  slit, the slit, right of it), one ``fix wall/gran/region`` each, so that
  the slit opens by ``unfix`` of the middle piece (``fix wall/gran`` refuses
  dynamic groups); a base without a slit is one ``zplane`` wall;
* fixes in the order gravity, walls, then freeze (a frozen particle must
  not feel the walls).

Numbers are written with ``repr``, so nothing is rounded.
"""

from __future__ import annotations

import math

from ...model.contact_law import HookeanHistory
from ...model.geometry import Block, SlitSilo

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
    "wall_law",
]

#: ID of the side walls' fix.
SIDE_WALLS = "walls"
#: IDs of the base's pieces when it has a slit (left, slit, right); regions and fixes share them.
BASE_PIECES = ("base_left", "base_slit", "base_right")
#: Columns of the ``compute pair/local`` the frame converter reads, in order.
CONTACT_COLUMNS = ("p1", "p2", "p3", "fx", "fy", "fz", "dist")


def _num(value: float) -> str:
    """A LAMMPS number: repr of the float, INF for infinities."""
    value = float(value)
    if math.isinf(value):
        return "INF"  # LAMMPS's INF is infinite in the direction of the bound it stands for
    return repr(value)


def box_commands(container: SlitSilo, bottom: float, top: float) -> list[str]:
    """Units, atom style and the simulation box: walls' x range, periodic y, z from ``bottom`` to ``top``.

    ``boundary f p fm``: the top grows if a particle rises above it.
    ``atom_modify map array`` lets granel look atoms up by id.
    """
    h = container.half_width
    return [
        "units lj",
        "atom_style sphere",
        "atom_modify map array",
        "dimension 3",
        "boundary f p fm",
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


def base_fix_ids(container: SlitSilo, slit_open: bool = False) -> list[str]:
    """IDs of the base's wall fixes: the three pieces (two once the slit is open), or one plane."""
    if not container.has_slit:
        return ["base"]
    return [p for p in BASE_PIECES if not (slit_open and p == "base_slit")]


def base_region_commands(container: SlitSilo) -> list[str]:
    """Regions of the base's pieces (only for a base with a slit): blocks below z = 0 with ``side out``."""
    if not container.has_slit:
        return []
    w = 0.5 * container.slit_width
    inf = math.inf
    pieces = {
        "base_left": Block((-inf, -inf, -inf), (-w, inf, 0.0)),
        "base_slit": Block((-w, -inf, -inf), (w, inf, 0.0)),
        "base_right": Block((w, -inf, -inf), (inf, inf, 0.0)),
    }
    return [block_region(pid, pieces[pid], side="out") for pid in BASE_PIECES]


def wall_commands(container: SlitSilo, law: HookeanHistory, mu_walls: float | None = None,
                  slit_open: bool = False, contacts: bool = True) -> list[str]:
    """The side walls and the base as wall fixes (``contacts``: with the per-atom arrays granel reads).

    Issue :func:`base_region_commands` once before the first call.
    """
    model = wall_law(law, mu_walls)
    tail = " contacts" if contacts else ""
    h = container.half_width
    cmds = [f"fix {SIDE_WALLS} all wall/gran {model} xplane {_num(-h)} {_num(h)}{tail}"]
    if container.has_slit:
        cmds += [f"fix {p} all wall/gran/region {model} region {p}{tail}" for p in base_fix_ids(container, slit_open)]
    else:
        cmds.append(f"fix base all wall/gran {model} zplane 0.0 NULL{tail}")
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
