"""FIRE: relaxing a landed packing toward mechanical equilibrium on the engine's own dynamics.

The fast inertial relaxation engine of Bitzek, Koskinen, Gaehler, Moseler & Gumbsch (Phys. Rev. Lett.
97, 170201, 2006), at a fixed time step: every ``every`` steps of the engine's dynamics (contacts with
their damping, walls, gravity), with P = F.v summed over the particles,

* P > 0 (moving downhill): v <- (1 - alpha) v + alpha |v| F / |F|, and after ``n_min`` such mixes in a
  row alpha shrinks by ``f_alpha``;
* P <= 0 (uphill): every velocity and spin is zeroed and alpha goes back to ``alpha0``.

The time step is not grown (FIRE's dt_max): it is bounded by the contacts' collision time, not by
accuracy. The engines provide ``continue_advance``, ``velocity_force_sums`` and ``mix_velocities``
(:mod:`granel.simulation.engines`); the fill (:mod:`granel.simulation.fill`) uses :class:`Fire` where it
used to quench every 2 tau. Measured on the demo silos (docs/reproduce.md, "Fill protocols").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Fire"]

ALPHA0 = 0.1  #: Bitzek et al.'s alpha_start
F_ALPHA = 0.99  #: Bitzek et al.'s f_alpha
N_MIN = 5  #: Bitzek et al.'s N_min: mixes downhill before alpha shrinks
EVERY = 10  #: engine steps between two mixes


@dataclass
class Fire:
    """The state of one FIRE relaxation (alpha, downhill mixes in a row) and its counts."""

    alpha0: float = ALPHA0
    f_alpha: float = F_ALPHA
    n_min: int = N_MIN
    every: int = EVERY

    def __post_init__(self):
        self.alpha = self.alpha0
        self.downhill = 0
        self.mixes = 0
        self.restarts = 0

    def mix(self, engine) -> None:
        """One FIRE update of the engine's velocities from its last step's forces."""
        power, v2, f2 = engine.velocity_force_sums()
        if power > 0.0:
            scale = self.alpha * math.sqrt(v2 / f2) if f2 > 0.0 else 0.0
            engine.mix_velocities(1.0 - self.alpha, scale)
            self.downhill += 1
            self.mixes += 1
            if self.downhill > self.n_min:
                self.alpha *= self.f_alpha
        else:
            engine.quench()
            self.alpha = self.alpha0
            self.downhill = 0
            self.restarts += 1

    def advance(self, engine, n_steps: int) -> None:
        """``n_steps`` of the engine's dynamics, mixed every :attr:`every` steps (the last block shorter)."""
        done = 0
        while done < n_steps:
            k = min(self.every, n_steps - done)
            engine.continue_advance(k)
            done += k
            self.mix(engine)
