"""How a container is filled: each fill protocol an object with its own rules, chosen by name.

``protocol.fill`` in a scenario names one of :data:`FILL_PROTOCOLS`; the scenario asks it how long the
insertion takes and on which time step the fill settles, the driver's fill phase
(:class:`granel.simulation.fill.Filling`) asks it to insert the particles. Nothing tests a fill's name.

The insertion hook acts through the filling it is given (its ``rain``, ``rain_gas`` and ``pour``), as a
flow protocol's hooks act through the Engine protocol (:mod:`granel.model.flows`). Adding a fill: a
subclass of :class:`FillProtocol` and one entry in :data:`FILL_PROTOCOLS` (docs/extending.md).
"""

from __future__ import annotations

__all__ = ["FillProtocol", "Pour", "Rain", "Fast", "FILL_PROTOCOLS", "fill_protocol"]


class FillProtocol:
    """A fill protocol: its name and its rules (the defaults: every particle placed at once, settled on
    the material's time step).

    name : ``protocol.fill`` in a scenario.
    places_gas : the particles are placed by granel as one gas at ``protocol.fast_gas_phi`` (its top is
        the gas's, not ``geometry.fill_top``).
    """

    name = ""
    description = ""
    places_gas = False

    def insertion_time(self, scenario) -> float:
        """How long (tau) inserting the particles takes before the settling."""
        return 0.0

    def timestep(self, scenario) -> float:
        """The time step (tau) the fill and its settling run on."""
        return scenario.material.dt

    def insert(self, filling, bar) -> float:
        """Put the particles into the built container; returns the time (tau) the insertion ran."""
        raise NotImplementedError


class Pour(FillProtocol):
    """Insert from the top (``fill_top - 2`` to ``fill_top``) at ``pour_rate`` particles per tau, as the study."""

    name = "pour"
    description = "insert from the top at pour_rate particles per tau, as the study"

    def insertion_time(self, scenario) -> float:
        return scenario.geometry.n_particles / scenario.protocol.pour_rate

    def insert(self, filling, bar) -> float:
        return filling.pour(bar)


class Rain(FillProtocol):
    """Every particle placed loosely at once at random under ``fill_top`` (the protocol of earlier versions)."""

    name = "rain"
    description = "all particles placed loosely at once, under fill_top"

    def insert(self, filling, bar) -> float:
        filling.rain()
        return 0.0


class Fast(FillProtocol):
    """Every particle at once in a gas at ``protocol.fast_gas_phi`` (placed by granel), settled on a time
    step of the collision time over ``protocol.fast_steps_per_collision`` (never finer than ``material.dt``)."""

    name = "fast"
    description = "all at once in a gas at fast_gas_phi, settled on a coarser time step"
    places_gas = True

    def timestep(self, scenario) -> float:
        m = scenario.material
        return max(m.dt, m.collision_time() / scenario.protocol.fast_steps_per_collision)

    def insert(self, filling, bar) -> float:
        filling.rain_gas()
        return 0.0


#: name -> protocol: every fill a scenario may ask for
FILL_PROTOCOLS: dict[str, FillProtocol] = {p.name: p for p in (Rain(), Fast(), Pour())}


def fill_protocol(name: str) -> FillProtocol:
    from ..errors import InputError  # noqa: PLC0415

    if name not in FILL_PROTOCOLS:
        raise InputError(f"unknown fill {name!r}; fills are {', '.join(FILL_PROTOCOLS)}")
    return FILL_PROTOCOLS[name]
