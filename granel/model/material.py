"""A scenario's material (:class:`Material`: the contact law, particle size and density, the time step)
and the error every scenario check raises (:class:`ScenarioError`, naming the key)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .contact_law import HookeanHistory
from ..errors import InputError

__all__ = ["Material", "ScenarioError", "MIN_STEPS_PER_COLLISION", "MATERIAL_MIN", "MATERIAL_MAX"]

_STUDY_LAW = HookeanHistory()


class ScenarioError(InputError):
    """An invalid scenario; the message names the key (``section.key``) and the fix."""


#: the fewest time steps a collision may take (the study's take about 50)
MIN_STEPS_PER_COLLISION = 20


def _positive(section, name, value, allow_zero=False):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ScenarioError(f"{section}.{name}: expected a number, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise ScenarioError(f"{section}.{name}: must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")


#: the range of every material parameter (and the particle mass): in granel's units the study's
#: values are all within 1e-4 .. 2e5, and this keeps every product and square of them finite
MATERIAL_MIN, MATERIAL_MAX = 1e-12, 1e12


@dataclass(frozen=True)
class Material:
    """Contact law of docs/physics.md (LAMMPS ``pair gran/hooke/history``; defaults those of
    :class:`granel.model.contact_law.HookeanHistory`: the study's stiffness and damping, friction 0.5
    assumed), particle size and density, and the time step (1e-4 tau: assumed where the study's text
    gives none; granel.study.assumptions)."""

    kn: float = _STUDY_LAW.kn
    kt: float = _STUDY_LAW.kt
    gamma_n: float = _STUDY_LAW.gamma_n
    gamma_t: float = _STUDY_LAW.gamma_t
    mu_particles: float = _STUDY_LAW.mu_particles
    mu_walls: float = _STUDY_LAW.mu_walls
    diameter: float = 1.0
    density: float = 6.0 / math.pi
    dt: float = 1.0e-4

    def validate(self):
        for name in ("kn", "kt", "diameter", "density", "dt"):
            _positive("material", name, getattr(self, name))
        for name in ("gamma_n", "gamma_t", "mu_particles", "mu_walls"):
            _positive("material", name, getattr(self, name), allow_zero=True)
        # every quantity the contact law and the time step are built from must stay a finite, normal
        # float: a value near the float limits overflows (or underflows) in m, m_eff, kn/m or gamma^2
        for name in ("kn", "kt", "gamma_n", "gamma_t", "diameter", "density", "dt"):
            value = getattr(self, name)
            if value != 0 and not MATERIAL_MIN <= value <= MATERIAL_MAX:
                raise ScenarioError(f"material.{name}: {value!r} is outside the range {MATERIAL_MIN:g} to "
                                    f"{MATERIAL_MAX:g} that granel's units allow (d = m = g = 1: the study has "
                                    "k_n = 2e5, gamma_n = 50, dt = 1e-4)")
        if not MATERIAL_MIN <= self.mass <= MATERIAL_MAX:
            raise ScenarioError(f"material.density, material.diameter: the particle mass {self.mass:g} m is outside "
                                f"{MATERIAL_MIN:g} to {MATERIAL_MAX:g}; granel's unit of mass is the particle's "
                                "(density 6/pi for diameter 1)")
        tc = self.collision_time()
        if self.dt > tc / MIN_STEPS_PER_COLLISION:
            step = 10.0 ** (math.floor(math.log10(tc / MIN_STEPS_PER_COLLISION)) - 1)
            safe = math.floor(tc / MIN_STEPS_PER_COLLISION / step) * step  # tc/20 to 2 significant digits
            raise ScenarioError(
                f"material.dt: {self.dt:g} tau is too large for the collision time {tc:.3g} tau "
                f"(k_n = {self.kn:g}); use dt <= {safe:.2g} "
                "(a collision needs 20 or more steps; the study uses about 50)"
            )

    @property
    def mass(self) -> float:
        return self.density * math.pi / 6.0 * self.diameter**3

    def collision_time(self) -> float:
        """Duration of a head-on collision of two particles (tau): pi / sqrt(kn/m_eff - gamma_n^2/4)."""
        omega2 = self.kn / (0.5 * self.mass) - 0.25 * self.gamma_n**2
        if omega2 <= 0:
            raise ScenarioError("material.gamma_n: the contact is overdamped (gamma_n^2/4 >= k_n/m_eff); lower gamma_n")
        return math.pi / math.sqrt(omega2)
