"""Scenarios: what to simulate (geometry, material, protocol, output, seed), as data.

A :class:`Scenario` can be built and inspected before any simulation exists,
round-trips through TOML, and is validated on construction with errors that
name the offending key. Presets reproduce the study's three flows
(docs/physics.md, "The three flows") at three sizes:

========  ==========================================================
paper     the study's containers: tall silo 50d wide with 55,000
          particles, wide silo 150d wide with 100,000, poured from
          z = 160d
quick     reduced containers, all three flows in about 30 minutes on
          2 cores
demo      smaller still, all three flows in about 10 minutes on 2 cores
========  ==========================================================

Reduced sizes shrink widths and heights only; particle size, orifice width
(6d), periodic depth (8d), pusher speed (0.2 d/tau) and the frozen-layer
depth (7.5d) stay as in the study. Units: d, m, g, tau (docs/physics.md).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from .contact_law import HookeanHistory
from .fills import FILL_PROTOCOLS
from .flows import FLOW_PROTOCOLS
from .material import MIN_STEPS_PER_COLLISION, Material, ScenarioError, _positive
from .geometry import ChuteDrive, InclinedChute, Pusher, SlitSilo, SplitDrive, WedgeHopper
from .preset_tables import CHUTE_FLOW_TIME, FAST_GAS_PHI, FLOW_TIME, GEOMETRY, PROTOCOL, SETTLE_PHI, SPLIT_FLOW_TIME
from ..errors import MissingInputError

__all__ = ["Geometry", "Material", "Protocol", "Output", "Scenario", "ScenarioError", "PRESETS", "SIZES", "preset"]

#: the flows a scenario may ask for (granel.model.flows)
FLOWS = tuple(FLOW_PROTOCOLS)
FILLS = tuple(FILL_PROTOCOLS)  #: the fills a scenario may ask for (granel.model.fills)
SETTLE_RELAX = ("fire", "quench")  #: Protocol.settle_relax
SIZES = ("paper", "quick", "demo")


#: largest scenario seed: a pour uses seed, seed + 1, ... per batch, and LAMMPS's seeds are below 2^31
MAX_SEED = 2_000_000_000
#: longest container length (d) and fastest push (d/tau) a scenario may ask for
MAX_LENGTH = 1e6
#: most time steps a run may be set up for (settling at most plus the flow; the paper's runs are ~3e6)
MAX_STEPS = 1e10
#: steepest chute a scenario may ask for (degrees)
MAX_CHUTE_ANGLE = 60.0
#: most particles a scenario may ask for (the study's largest flow has 100,000)
MAX_PARTICLES = 100_000_000


@dataclass(frozen=True)
class Geometry:
    """The container: walls at x = -width/2 and +width/2, base at z = 0, periodic in y.

    n_particles : how many particles to fill with.
    orifice_width : width of the slit |x| < orifice_width/2 in the base (d); 0 for none.
    fill_top : top of the region particles are poured or rained from (d).
    frozen_below, push_speed : the pushing flow: particles with centres
        below ``frozen_below`` are frozen; those with x > 0 move up at
        ``push_speed`` (d/tau).
    hopper_angle : 0 (a silo with a flat base), or a wedge hopper's inclined walls' angle from vertical
        (degrees): they converge on the slit (:func:`granel.model.geometry.WedgeHopper`).
    split_speed, rough_layer : the split-bottom flow (:class:`granel.model.geometry.SplitDrive`): the
        particles with centres below ``rough_layer`` (d) or within it of a side wall are held, those with
        x >= 0 sliding along +y at ``split_speed`` (d/tau).
    angle : the inclined chute's angle (degrees; :class:`granel.model.geometry.ChuteDrive`): gravity is
        tilted by it from -z towards +x when the chute flow starts; its rough base is the particles with
        centres below ``rough_layer``. The chute's container is periodic in x with period ``width``.
    """

    width: float = 50.0
    depth: float = 8.0
    n_particles: int = 55_000
    orifice_width: float = 6.0
    fill_top: float = 160.0
    frozen_below: float = 7.5
    push_speed: float = 0.2
    hopper_angle: float = 0.0
    split_speed: float = 0.5
    rough_layer: float = 1.5
    angle: float = 0.0

    def validate(self):
        for name in ("width", "depth", "fill_top", "frozen_below", "push_speed", "split_speed", "rough_layer"):
            _positive("geometry", name, getattr(self, name))
        _positive("geometry", "orifice_width", self.orifice_width, allow_zero=True)
        for name in ("width", "depth", "fill_top", "frozen_below", "orifice_width", "push_speed", "split_speed",
                     "rough_layer"):
            if getattr(self, name) > MAX_LENGTH:
                raise ScenarioError(f"geometry.{name}: {getattr(self, name)!r} is more than the limit of "
                                    f"{MAX_LENGTH:g} (lengths are in particle diameters d, speeds in d/tau)")
        if not isinstance(self.n_particles, int) or isinstance(self.n_particles, bool) or self.n_particles < 1:
            raise ScenarioError(f"geometry.n_particles: expected a positive whole number, got {self.n_particles!r}")
        if self.n_particles > MAX_PARTICLES:
            raise ScenarioError(f"geometry.n_particles: {self.n_particles:,} is more than the limit of "
                                f"{MAX_PARTICLES:,} (the study's largest flow has 100,000)")
        if self.orifice_width >= self.width:
            raise ScenarioError(
                f"geometry.orifice_width: the slit ({self.orifice_width} d) must be narrower than the base "
                f"(width {self.width} d)"
            )
        for name in ("width", "depth"):
            if getattr(self, name) < 2.0:
                raise ScenarioError(
                    f"geometry.{name}: must be at least 2 d (two particle diameters), got {getattr(self, name)!r}"
                )
        _positive("geometry", "hopper_angle", self.hopper_angle, allow_zero=True)
        if self.hopper_angle and not (self.hopper_angle < 80 and self.orifice_width > 0):
            raise ScenarioError(f"geometry.hopper_angle: a hopper's walls lie below 80 degrees from vertical and "
                                f"converge on a slit (orifice_width > 0); got {self.hopper_angle!r} degrees and "
                                f"a {self.orifice_width!r} d slit")
        _positive("geometry", "angle", self.angle, allow_zero=True)
        if not self.angle < MAX_CHUTE_ANGLE:
            raise ScenarioError(f"geometry.angle: a chute's angle below {MAX_CHUTE_ANGLE:g} degrees (a dense flow "
                                f"accelerates without bound beyond about 27, Silbert et al. 2001), got {self.angle!r}")
        if self.rough_layer < 0.5:
            raise ScenarioError(f"geometry.rough_layer: the held layer must be at least 0.5 d (a particle's radius: "
                                f"the base's first layer), got {self.rough_layer!r}")
        settled = self.settled_height()
        if self.fill_top <= settled:
            raise ScenarioError(
                f"geometry.fill_top: {self.fill_top} d is below the expected packing height {settled:.1f} d; "
                "raise fill_top or use fewer particles"
            )

    def settled_height(self, phi: float = 0.635) -> float:
        """Expected height of the settled packing at packing fraction phi (d) above the top of a hopper's
        wedge (:meth:`wedge_top`; a silo's is its base)."""
        if not self.hopper_angle:
            return self.n_particles * (math.pi / 6.0) / (phi * self.width * self.depth)
        volume = self.n_particles * (math.pi / 6.0) / phi - self.wedge_volume()
        if volume <= 0:  # the packing stays within the wedge (a bound: the wedge's volume grows faster than z)
            return self.wedge_top()
        return self.wedge_top() + volume / (self.width * self.depth)

    def gas_height(self, phi: float) -> float:
        """Height (d) of a gas of every particle at packing fraction phi between the side walls (a fill's,
        above a hopper's wedge)."""
        return self.n_particles * (math.pi / 6.0) / (phi * self.width * self.depth)

    def wedge_top(self) -> float:
        """Height (d) where a hopper's inclined walls meet the side walls; 0 without a hopper."""
        if not self.hopper_angle:
            return 0.0
        return 0.5 * (self.width - self.orifice_width) / math.tan(math.radians(self.hopper_angle))

    def wedge_volume(self) -> float:
        """The space (d^3) between a hopper's inclined walls (0 without a hopper)."""
        return 0.5 * (self.width + self.orifice_width) * self.wedge_top() * self.depth


@dataclass(frozen=True)
class Protocol:
    """How the container is filled, settled and then made to flow.

    flow : "drain" (open the slit at t = 0, remove particles that leave) or
        "push" (freeze z < frozen_below, move the frozen x > 0 upward).
    fill : "pour" (insert from the top at ``pour_rate`` particles per tau, as
        the study), "rain" (all particles placed loosely at once, under
        ``fill_top``) or "fast" (the default: all at once in a gas at packing
        fraction ``fast_gas_phi``, settled on a time step of a 25th of the collision
        time; docs/reproduce.md compares the three).
    settle_friction : friction used while settling (particles and walls);
        the study's packings (phi = 0.635) are reached by settling
        frictionless and restoring friction before the flow starts.
    settle_ke : settling ends when the kinetic energy per particle is below
        this (m g d). The default 1e-5 (rms speed about 4e-3 d/tau) is where a
        frictionless packing's slow creep leaves it; its packing fraction no
        longer changes there (the 2,000-particle demo tall silo: 0.636 at 1e-5, 0.637 at 1e-6).
    settle_phi : if above 0, the settling with ``settle_friction`` also ends once the bulk packing
        fraction (:func:`granel.measurement.bulk_packing_fraction` below the height the particles fill
        at this phi, read every 0.5 tau from the start, every 0.1 tau within 0.01 of it) reaches this.
        Off (0) by default; the paper-size presets set the study's 0.635: a 110d column settled
        frictionless keeps compacting under its own weight, to phi 0.640 within 6 tau of its landing
        and further (docs/reproduce.md), where the demo's 17d column stops near 0.635.
    fast_gas_phi : the packing fraction of the gas a ``fast`` fill rains from (at most 0.3); where
        granel's random insertion cannot place every particle in it, the gas is loosened to 0.25, then
        0.22 (:data:`granel.simulation.fill.FAST_GAS_FALLBACKS`). The paper-size presets keep 0.22.
    settle_relax : how the frictionless settling removes energy once the particles have landed (kinetic
        energy below 1e-3 m g d per particle): "fire" (the default; :mod:`granel.simulation.fire`, FIRE
        velocity mixing every 10 steps, and the settling ends only once the rms force on a particle is
        also below ``settle_force``) or "quench" (every velocity zeroed every 2 tau, the protocol
        before FIRE). docs/reproduce.md compares them.
    settle_force : with ``settle_relax = "fire"``, the frictionless settling also needs the root mean
        square of the total force on a particle (contacts, walls and gravity) below this fraction of its
        weight: a kinetic-energy reading alone can fall on a quiet moment of the descent.
    fast_steps_per_collision : a ``fast`` fill integrates on a time step of the collision time over
        this many steps (never finer than ``material.dt``), and goes back to ``material.dt`` before the
        flow. The study's step resolves a collision in 50; at the default 25 the head-on restitution is
        within gamma_n dt (1 + e) / (2 e), 1.1 %, of the exact one
        (tests/engines/test_conformance_physics.py); 20 is the least the material allows.
    flow_time : how long the drainage or pushing runs after t = 0 (tau).
    arrest_time : when the flow is arrested (tau; default inf, never): the slit closes or the pusher
        stops, and the packing settles while snapshots go on until flow_time (the study's fig. S4).
    """

    flow: str = "drain"
    fill: str = "fast"
    pour_rate: float = 123.0
    settle_friction: float = 0.0
    settle_ke: float = 1.0e-5
    settle_phi: float = 0.0
    max_settle_time: float = 200.0
    fast_steps_per_collision: float = 25.0
    fast_gas_phi: float = 0.27
    settle_relax: str = "fire"
    settle_force: float = 0.05
    flow_time: float = 20.0
    arrest_time: float = math.inf

    def validate(self):
        if self.flow not in FLOWS:
            raise ScenarioError(f"protocol.flow: expected one of {FLOWS}, got {self.flow!r}")
        if self.fill not in FILLS:
            raise ScenarioError(f"protocol.fill: expected one of {FILLS}, got {self.fill!r}")
        if self.settle_relax not in SETTLE_RELAX:
            raise ScenarioError(f"protocol.settle_relax: expected one of {SETTLE_RELAX}, got {self.settle_relax!r}")
        for name in ("pour_rate", "settle_ke", "max_settle_time", "flow_time"):
            _positive("protocol", name, getattr(self, name))
        _positive("protocol", "settle_friction", self.settle_friction, allow_zero=True)
        _positive("protocol", "settle_phi", self.settle_phi, allow_zero=True)
        _positive("protocol", "settle_force", self.settle_force)
        _positive("protocol", "fast_gas_phi", self.fast_gas_phi)
        if self.fast_gas_phi > 0.3:
            raise ScenarioError(f"protocol.fast_gas_phi: at most 0.3 (random insertion placed 3,980 of 4,000 "
                                f"spheres at 0.30), got {self.fast_gas_phi!r}")
        _positive("protocol", "fast_steps_per_collision", self.fast_steps_per_collision)
        if self.fast_steps_per_collision < MIN_STEPS_PER_COLLISION:
            raise ScenarioError(f"protocol.fast_steps_per_collision: at least {MIN_STEPS_PER_COLLISION} (a collision "
                                f"needs 20 or more steps), got {self.fast_steps_per_collision!r}")
        if self.settle_phi >= 0.75:
            raise ScenarioError(f"protocol.settle_phi: a packing fraction below 0.74 (spheres pack no denser), or "
                                f"0 for off; got {self.settle_phi!r}")
        if not isinstance(self.arrest_time, (int, float)) or isinstance(self.arrest_time, bool) or \
                math.isnan(self.arrest_time) or self.arrest_time <= 0:
            raise ScenarioError(f"protocol.arrest_time: expected a time > 0 tau (inf: never), got {self.arrest_time!r}")


@dataclass(frozen=True)
class Output:
    """What is written: snapshots every ``snapshot_interval`` tau, checkpoints every ``checkpoint_interval``."""

    snapshot_interval: float = 0.2
    checkpoint_interval: float = 5.0
    contacts: bool = True
    precision: str = "mixed"

    def validate(self):
        _positive("output", "snapshot_interval", self.snapshot_interval)
        _positive("output", "checkpoint_interval", self.checkpoint_interval)
        if not isinstance(self.contacts, bool):
            raise ScenarioError(f"output.contacts: expected true or false, got {self.contacts!r}")
        if self.precision not in ("mixed", "double"):
            raise ScenarioError(f"output.precision: expected 'mixed' or 'double', got {self.precision!r}")


_SECTIONS = {"geometry": Geometry, "material": Material, "protocol": Protocol, "output": Output}


@dataclass(frozen=True)
class Scenario:
    """A whole simulation: geometry, material, protocol, output and seed."""

    name: str = "custom"
    geometry: Geometry = field(default_factory=Geometry)
    material: Material = field(default_factory=Material)
    protocol: Protocol = field(default_factory=Protocol)
    output: Output = field(default_factory=Output)
    seed: int = 1

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise ScenarioError(f"name: expected a string, got {self.name!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not 1 <= self.seed <= MAX_SEED:
            raise ScenarioError(f"seed: expected a whole number from 1 to {MAX_SEED:,} (pouring counts up from "
                                f"it, and the engines take 32-bit seeds), got {self.seed!r}")
        for section in ("geometry", "material", "protocol", "output"):
            value = getattr(self, section)
            if not isinstance(value, _SECTIONS[section]):
                raise ScenarioError(f"{section}: expected a {_SECTIONS[section].__name__}, got {type(value).__name__}")
            value.validate()
        dt_out = self.output.snapshot_interval / self.material.dt
        if dt_out < 1 - 1e-9:
            raise ScenarioError(f"output.snapshot_interval: {self.output.snapshot_interval} tau is shorter than "
                                f"one time step ({self.material.dt} tau)")
        g = self.geometry
        if self.protocol.flow == "split-bottom" and not g.rough_layer < min(0.25 * g.width, g.settled_height()):
            raise ScenarioError(f"geometry.rough_layer: the split bottom's held layer must be thinner than a quarter "
                                f"of the width and than the packing ({0.25 * g.width:g} d, {g.settled_height():.1f} d); "
                                f"got {g.rough_layer!r}")
        if self.protocol.flow == "chute" and (g.angle <= 0 or g.hopper_angle):
            raise ScenarioError(f"geometry.angle: a chute flow needs an angle above 0 degrees and no hopper "
                                f"(hopper_angle 0), got angle {g.angle!r}, hopper_angle {g.hopper_angle!r}")
        if self.protocol.flow == "chute" and not g.rough_layer < g.settled_height():
            raise ScenarioError(f"geometry.rough_layer: the chute's rough base must be thinner than the layer "
                                f"({g.settled_height():.1f} d), got {g.rough_layer!r}")
        pour = self.fill_protocol().insertion_time(self)
        steps = (pour + self.protocol.max_settle_time + self.protocol.flow_time) / self.material.dt
        if steps > MAX_STEPS:
            raise ScenarioError("protocol.max_settle_time + protocol.flow_time"
                                + (f" + the pour (n_particles / pour_rate = {pour:.3g} tau)" if pour else "")
                                + f": {steps:.3g} time steps of {self.material.dt:g} tau, more than the limit of "
                                f"{MAX_STEPS:.0e}; shorten them (the study's flows run 25-40 tau)"
                                + ("" if not pour else ", or raise protocol.pour_rate"))
        if abs(dt_out - round(dt_out)) > 1e-6 * dt_out:
            raise ScenarioError(
                f"output.snapshot_interval: {self.output.snapshot_interval} tau is not a whole number of time steps "
                f"({self.material.dt} tau)"
            )

    def fill_timestep(self) -> float:
        """The time step of the fill (tau): for a ``fast`` fill the collision time over
        ``protocol.fast_steps_per_collision`` (never finer than ``material.dt``), else ``material.dt``."""
        return self.fill_protocol().timestep(self)

    def contact_law(self):
        """The material's contact law as a :class:`granel.model.contact_law.HookeanHistory`."""
        m = self.material
        return HookeanHistory(m.kn, m.kt, m.gamma_n, m.gamma_t, m.mu_particles, m.mu_walls)

    def container(self):
        """The geometry as a :class:`granel.model.geometry.Walls`: a :func:`~granel.model.geometry.SlitSilo`
        (its slit only for a flow that opens one, :attr:`granel.model.flows.FlowProtocol.has_slit`), or with
        ``geometry.hopper_angle`` a :func:`~granel.model.geometry.WedgeHopper`; for a chute flow
        (:attr:`~granel.model.flows.FlowProtocol.periodic_x`) an :func:`~granel.model.geometry.InclinedChute`."""
        g = self.geometry
        if self.flow_protocol().periodic_x:
            return InclinedChute(g.width, g.depth)
        if g.hopper_angle > 0:
            return WedgeHopper(g.width, g.depth, g.orifice_width, g.hopper_angle)
        return SlitSilo(g.width, g.depth, g.orifice_width if self.flow_protocol().has_slit else 0.0)

    def fill_protocol(self):
        """The :class:`granel.model.fills.FillProtocol` of ``protocol.fill``: how the container is filled."""
        return FILL_PROTOCOLS[self.protocol.fill]

    def flow_protocol(self):
        """The :class:`granel.model.flows.FlowProtocol` of ``protocol.flow``: what the flow does."""
        return FLOW_PROTOCOLS[self.protocol.flow]

    def pusher(self):
        """The pushing flow's frozen and moving layers as a :class:`granel.model.geometry.Pusher`."""
        return Pusher(self.geometry.frozen_below, self.geometry.push_speed)

    def split_drive(self):
        """The split-bottom flow's held layers as a :class:`granel.model.geometry.SplitDrive`."""
        return SplitDrive(self.geometry.width, self.geometry.rough_layer, self.geometry.split_speed)

    def chute_drive(self):
        """The chute flow's rough base and gravity's tilt as a :class:`granel.model.geometry.ChuteDrive`."""
        return ChuteDrive(self.geometry.angle, self.geometry.rough_layer)

    @property
    def steps_per_snapshot(self) -> int:
        return int(round(self.output.snapshot_interval / self.material.dt))

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level fields or ``section__key`` values changed, e.g. ``geometry__width=20``."""
        top = {k: v for k, v in changes.items() if "__" not in k}
        known = {f.name for f in fields(self)}
        for key in top:
            if key not in known:
                raise ScenarioError(f"{key}: unknown key; a scenario has {sorted(known)}")
        for key, value in changes.items():
            if "__" in key:
                section, name = key.split("__", 1)
                if section not in _SECTIONS:
                    raise ScenarioError(f"{section}: unknown section; expected one of {list(_SECTIONS)}")
                current = top.get(section, getattr(self, section))
                if name not in {f.name for f in fields(current)}:
                    raise ScenarioError(f"{section}.{name}: unknown key")
                top[section] = dataclasses.replace(current, **{name: value})
        return dataclasses.replace(self, **top)

    # ------------------------------------------------------------------ TOML

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "Scenario":
        if not isinstance(data, dict):
            raise ScenarioError(f"scenario: expected a table, got {type(data).__name__}")
        known = {"name", "seed", *_SECTIONS}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ScenarioError(f"{unknown[0]}: unknown key; a scenario has {sorted(known)}")
        kwargs = {k: data[k] for k in ("name", "seed") if k in data}
        for section, kind in _SECTIONS.items():
            table = data.get(section, {})
            if not isinstance(table, dict):
                raise ScenarioError(f"{section}: expected a table [{section}], got {table!r}")
            names = {f.name: f for f in fields(kind)}
            bad = sorted(set(table) - set(names))
            if bad:
                raise ScenarioError(f"{section}.{bad[0]}: unknown key; [{section}] has {sorted(names)}")
            values = {}
            for key, value in table.items():
                default = getattr(kind(), key)
                if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
                    value = float(value)
                values[key] = value
            kwargs[section] = kind(**values)
        return cls(**kwargs)

    def to_toml(self) -> str:
        lines = [f"name = {_toml_value(self.name)}", f"seed = {self.seed}", ""]
        for section in _SECTIONS:
            lines.append(f"[{section}]")
            for f in fields(getattr(self, section)):
                lines.append(f"{f.name} = {_toml_value(getattr(getattr(self, section), f.name))}")
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def from_toml(cls, text: str) -> "Scenario":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"scenario TOML: {exc}") from None
        return cls.from_dict(data)

    @classmethod
    def load(cls, path) -> "Scenario":
        path = Path(path)
        if not path.exists():
            raise MissingInputError(f"{path}: no such scenario file (or give a preset: {', '.join(PRESETS)})")
        if path.is_dir():
            raise ScenarioError(f"{path} is a directory, not a scenario TOML file")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ScenarioError(f"{path}: not a text file, so not a scenario TOML file "
                                "(write one with granel run PRESET --save-scenario FILE.toml)") from None
        if not any(line.strip() and not line.strip().startswith("#") for line in text.splitlines()):
            raise ScenarioError(f"{path}: the scenario file is empty; an empty scenario would be the paper-size "
                                "defaults. Write one with granel run PRESET --save-scenario FILE.toml, or give "
                                "at least name = \"...\"")
        try:
            return cls.from_toml(text)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: {exc}") from None

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(self.to_toml())
        return path


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        text = value.replace("\\", "\\\\").replace('"', '\\"')
        return '"' + "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c for c in text) + '"'
    raise TypeError(f"cannot write {value!r} to TOML")


# ---------------------------------------------------------------------- presets

PRESETS = tuple(PROTOCOL)


def preset(name: str, size: str = "demo") -> Scenario:
    """The scenario of one of the study's flows at one size (see the module docstring)."""
    if name not in PRESETS:
        raise ScenarioError(f"unknown preset {name!r}; presets are {', '.join(PRESETS)} (or give a TOML file)")
    if size not in SIZES:
        raise ScenarioError(f"unknown size {size!r}; sizes are {', '.join(SIZES)}")
    geometry = Geometry(**GEOMETRY[name][size])
    flow_time = {"split-bottom": SPLIT_FLOW_TIME, "inclined-chute": CHUTE_FLOW_TIME}.get(name, FLOW_TIME)[size]
    protocol = Protocol(flow_time=flow_time, settle_phi=SETTLE_PHI[size], fast_gas_phi=FAST_GAS_PHI[size],
                        **PROTOCOL[name])
    return Scenario(name=f"{name}/{size}", geometry=geometry, protocol=protocol)
