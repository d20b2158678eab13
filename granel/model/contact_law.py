"""The contact law of the study as data: Hookean spheres with tangential history (docs/physics.md).

An engine turns a :class:`HookeanHistory` into its own terms (LAMMPS
commands in :mod:`granel.simulation.engines.lammps_input`); nothing else in granel
spells the parameters out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["HookeanHistory"]


@dataclass(frozen=True)
class HookeanHistory:
    r"""Hookean normal spring and dashpot, tangential spring with history, Coulomb limit.

    The model of LAMMPS ``pair gran/hooke/history`` (and of its ``fix
    wall/gran granular hooke ... tangential linear_history ... damping
    mass_velocity`` walls). For spheres i, j with centres x_i, x_j, radii
    R_i, R_j, masses m_i, m_j::

        d = x_i - x_j,  r = |d|,  n = d / r,  delta = R_i + R_j - r > 0 (overlap)
        m_eff = m_i m_j / (m_i + m_j)          (a wall, or a frozen partner: the particle's own mass)
        v_r = v_i - v_j,  v_n = (v_r . n) n,  v_t = v_r - v_n - (R_i w_i + R_j w_j) x n

        F_n = k_n delta n - m_eff gamma_n v_n                 (force on i)
        s  += v_t dt, then s is projected onto the tangent plane (s -= (s . n) n)
        F_t = -k_t s - m_eff gamma_t v_t,   |F_t| <= mu |F_n|

    When the Coulomb limit is exceeded the spring is rescaled so that it
    reproduces the limited force: s = (|F_c|/|F_t|)(s + m_eff gamma_t v_t /
    k_t) - m_eff gamma_t v_t / k_t. The history s is created at first touch,
    kept while the pair touches, and dropped when it separates. The torque on
    i is -R_i n x F_t. Walls use the same law with ``mu_walls`` and a
    tangential damping factor xgamma_t = gamma_t / gamma_n.

    Units: k in m g / d, gamma in sqrt(g / d), friction coefficients are pure
    numbers. The defaults: k_n = 2e5, k_t = 2/7 k_n, gamma_n = gamma_t = 50
    (the study's), mu = 0.5 between particles and with the walls (the team's
    physics page lists it among the paper's parameters, but a reading of the
    study's text finds no friction coefficient: an assumption, which the
    report's "What the study gives and what granel assumes" says).
    """

    kn: float = 2.0e5
    kt: float = 2.0 / 7.0 * 2.0e5
    gamma_n: float = 50.0
    gamma_t: float = 50.0
    mu_particles: float = 0.5
    mu_walls: float = 0.5

    def __post_init__(self):
        for name in ("kn", "kt", "gamma_n", "gamma_t", "mu_particles", "mu_walls"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
                raise InputError(f"contact law {name}: expected a finite number >= 0, got {value!r}")
        if self.kn == 0:
            raise InputError("contact law kn: must be > 0")

    @property
    def wall_damping_ratio(self) -> float:
        """xgamma_t of LAMMPS's granular walls: gamma_t / gamma_n (0 without normal damping)."""
        return self.gamma_t / self.gamma_n if self.gamma_n > 0 else 0.0
