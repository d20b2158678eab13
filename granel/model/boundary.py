"""A flow's moving boundary: the part of a flow that is a wall rather than granular material, as it moves.

A flow protocol (:mod:`granel.model.flows`) says which boundary its scenario has
(:meth:`~granel.model.flows.FlowProtocol.boundary`): None, or a :class:`Boundary`. The study asks the
boundary, at each time, which elements (cells, boxes) and which tracers it excludes from the statistics,
instead of reading a pair of numbers as a rising floor in each place that needs it. The push's boundary is
a :class:`RisingFloor`: the frozen layer below ``frozen_below`` and the block above its right half rising at
``speed`` until the arrest; the statistics leave out everything below the block's top (the conservative
reading: the left half of the frozen layer stays lower).

Adding a boundary (a moving side wall, a rotating drum's wall): a subclass with :meth:`Boundary.floor`
where it is a floor, and :meth:`Boundary.excludes_elements` and :meth:`Boundary.excludes_points`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Boundary", "RisingFloor"]


class Boundary:
    """What a flow's moving boundary leaves out of the statistics at time t.

    description : what the boundary is, as the report names it (the base of the away-from-walls test).
    """

    description = "a moving boundary"

    def floor(self, times, arrest_time: float = math.inf) -> np.ndarray:
        """The height (d) below which everything is boundary at each of ``times`` (tau); the flow's
        arrest at ``arrest_time`` stops it."""
        raise NotImplementedError

    def excludes_elements(self, times, z, dz: float, arrest_time: float = math.inf) -> np.ndarray:
        """(len(times), len(z)) booleans: True where an element (a cell or box row of centre ``z`` and
        height ``dz``) overlaps the boundary at that time, its bottom below :meth:`floor`."""
        top = np.asarray(self.floor(np.asarray(times, dtype=float), arrest_time))
        return ~((np.asarray(z, dtype=float)[None, :] - dz / 2) >= top[:, None])

    def excludes_points(self, t: float, positions, arrest_time: float = math.inf) -> np.ndarray:
        """One boolean per point of ``positions`` (n, 3): True where it lies inside the boundary at time
        ``t`` (a tracer seeded in a pusher's frozen layer at t = 0)."""
        top = float(np.asarray(self.floor(np.asarray([float(t)]), arrest_time))[0])
        return ~(np.asarray(positions, dtype=float)[:, 2] >= top)

    def record(self) -> dict:
        """What numbers.json records of the boundary left out."""
        raise NotImplementedError


@dataclass(frozen=True)
class RisingFloor(Boundary):
    """A floor at ``frozen_below`` (d) rising at ``speed`` (d/tau) from t = 0 until the arrest: the push's
    frozen layer and moving block (:class:`granel.model.flows.Push`)."""

    frozen_below: float
    speed: float

    description = "the top of the frozen layer and moving block"

    def floor(self, times, arrest_time: float = math.inf) -> np.ndarray:
        return self.frozen_below + self.speed * np.minimum(times, arrest_time)

    def record(self) -> dict:
        return {"frozen_below": self.frozen_below, "speed": self.speed}
