"""What a flow does to a settled packing: each flow protocol with its own hooks, chosen by name.

The driver (:mod:`granel.simulation.driver`) asks the scenario's protocol (``protocol.flow``) what to do
at the start of the flow, at its arrest and after every snapshot; the analysis asks it which series tells
a steady flow and which region is a boundary rather than material. Nothing tests a flow's name.

The hooks act on an engine through the :class:`~granel.simulation.engines.base.Engine` protocol only.
Adding a flow: a subclass of :class:`FlowProtocol` with its hooks and one entry in :data:`FLOW_PROTOCOLS`,
plus the geometry each engine needs for it (docs/extending.md).
"""

from __future__ import annotations

from ..statistics.steady import DISCHARGE, MEAN_SPEED
from .boundary import Boundary, RisingFloor

from .geometry import SLIT

__all__ = ["FlowProtocol", "Drain", "Push", "SplitBottom", "Chute", "FLOW_PROTOCOLS", "flow_protocol", "BELOW_BASE"]

BELOW_BASE = 2.0  #: particles this far below the base (d) have left the silo: deleted


class FlowProtocol:
    """A flow protocol: its name, its container and its hooks (the defaults do nothing).

    name : ``protocol.flow`` in a scenario.
    has_slit : the container has the slit in its base (closed until the flow opens it).
    steady_signal : the series that tells a steady flow (a :class:`~granel.statistics.steady.SteadySignal`:
        called on a run, it gives the series; it says whether the series is cumulative and what it is).
    moving_boundary : what the protocol's moving boundary is, where it has one (:meth:`boundary`), else None.
    periodic_x : the container is periodic along x, without side walls (an inclined chute's).
    """

    name = "none"
    description = ""
    has_slit = False
    periodic_x = False
    steady_signal = MEAN_SPEED
    moving_boundary: str | None = None

    def start(self, engine, scenario) -> None:
        """At t = 0, on a settled packing."""

    def arrest_at(self, scenario) -> float:
        """When the flow is arrested (tau after t = 0; inf: never): ``protocol.arrest_time`` by default.
        The driver and the study ask this, never the scenario's key."""
        return scenario.protocol.arrest_time

    def arrest(self, engine, scenario) -> int:
        """At :meth:`arrest_at`: stop the flow; returns the particles removed."""
        return 0

    def after_snapshot(self, engine, scenario) -> int:
        """After each snapshot of the flow; returns the particles removed."""
        return 0

    def boundary(self, scenario) -> Boundary | None:
        """The moving boundary of ``scenario``'s flow that statistics leave out (:class:`Boundary`), or None."""
        return None


class Drain(FlowProtocol):
    """Open the slit at t = 0 (the container's part :data:`~granel.model.geometry.SLIT`, its plug, removed);
    particles more than :data:`BELOW_BASE` below the base have left and are deleted after each snapshot (a
    snapshot may still show a few falling); the arrest puts the plug back, removing the particles in the
    opening (a closing gate cannot overlap them)."""

    name = "drain"
    description = "open the slit at t = 0, remove particles that leave"
    has_slit = True
    steady_signal = DISCHARGE

    def start(self, engine, scenario) -> None:
        if scenario.container().has_slit:
            engine.remove_part(SLIT)

    def arrest(self, engine, scenario) -> int:
        return engine.restore_part(SLIT) if scenario.container().has_slit else 0

    def after_snapshot(self, engine, scenario) -> int:
        return engine.delete_below(-BELOW_BASE)


class Push(FlowProtocol):
    """Freeze the particles below ``frozen_below`` and move the frozen ones with x > 0 upward at
    ``push_speed``; the arrest stops the pusher."""

    name = "push"
    description = "freeze z < frozen_below, move the frozen x > 0 upward"
    moving_boundary = "frozen layer and pusher"

    def start(self, engine, scenario) -> None:
        pusher = scenario.pusher()
        engine.move(pusher.moving, pusher.velocity)
        engine.freeze(pusher.frozen)

    def arrest(self, engine, scenario) -> int:
        engine.stop_moving()
        return 0

    def boundary(self, scenario) -> RisingFloor:
        return RisingFloor(scenario.geometry.frozen_below, scenario.geometry.push_speed)


class SplitBottom(FlowProtocol):
    """The linear split-bottom cell (:class:`granel.model.geometry.SplitDrive`): at t = 0 the rough layers
    on the base and the side walls are held, the half with x >= 0 sliding along +y at
    ``geometry.split_speed``; a shear zone forms above the split. The arrest stops the sliding half. The
    statistics leave out the rough base (everything below ``geometry.rough_layer``)."""

    name = "split-bottom"
    description = "hold rough layers on the base and walls; slide the x > 0 half along +y"
    moving_boundary = "rough base and walls (the sliding half)"

    def start(self, engine, scenario) -> None:
        for block, velocity in scenario.split_drive().held():
            engine.move(block, velocity)

    def arrest(self, engine, scenario) -> int:
        engine.stop_moving()
        return 0

    def boundary(self, scenario) -> RisingFloor:
        return RisingFloor(scenario.geometry.rough_layer, 0.0)


class Chute(FlowProtocol):
    """Flow down a rough incline (:class:`granel.model.geometry.ChuteDrive`; Silbert et al. 2001): at t = 0
    the particles below ``geometry.rough_layer`` are frozen, a rough base, and gravity is tilted by
    ``geometry.angle`` degrees towards +x, the container being periodic in x and y. The arrest puts gravity
    back along -z. The statistics leave out the rough base."""

    name = "chute"
    description = "freeze the bottom layer as a rough base, tilt gravity by geometry.angle towards +x"
    moving_boundary = "rough base"
    periodic_x = True

    def start(self, engine, scenario) -> None:
        drive = scenario.chute_drive()
        engine.freeze(drive.rough_base)
        engine.tilt_gravity(drive.angle)

    def arrest(self, engine, scenario) -> int:
        engine.tilt_gravity(0.0)
        return 0

    def boundary(self, scenario) -> RisingFloor:
        return RisingFloor(scenario.geometry.rough_layer, 0.0)


#: name -> protocol: every flow a scenario may ask for
FLOW_PROTOCOLS: dict[str, FlowProtocol] = {p.name: p for p in (Drain(), Push(), SplitBottom(), Chute())}


def flow_protocol(name: str) -> FlowProtocol:
    from ..errors import InputError

    if name not in FLOW_PROTOCOLS:
        raise InputError(f"unknown flow {name!r}; flows are {', '.join(FLOW_PROTOCOLS)}")
    return FLOW_PROTOCOLS[name]
