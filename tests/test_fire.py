"""FIRE (granel.simulation.fire) and the fill's use of it, on scripted engines: the update rule of Bitzek et
al. (2006) step by step, and the settling's end (kinetic energy and rms force both low).

The engines' primitives are checked in tests/engines/test_conformance_physics.py (analytic sums in free
fall, the force sum against the contact list) and the packing FIRE makes in tests/test_fill.py (slow).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granel.model.scenario import ScenarioError, preset
from granel.simulation.driver import _Driver
from granel.simulation.fire import ALPHA0, F_ALPHA, N_MIN, Fire
from granel.simulation.triggers import Progress


class ArrayEngine:
    """Velocities and forces as arrays; the forces are given, the steps do nothing."""

    def __init__(self, v, f):
        self.v, self.f = np.array(v, float), np.array(f, float)
        self.steps, self.quenches = [], 0

    def continue_advance(self, n):
        self.steps.append(n)

    def velocity_force_sums(self):
        return float(np.sum(self.f * self.v)), float(np.sum(self.v * self.v)), float(np.sum(self.f * self.f))

    def mix_velocities(self, keep, along):
        self.v = keep * self.v + along * self.f

    def quench(self):
        self.v[:] = 0.0
        self.quenches += 1


def test_downhill_mixes_toward_the_force_keeping_the_speed_scale():
    eng = ArrayEngine([[1.0, 0.0, 0.0]], [[1.0, 1.0, 0.0]])
    fire = Fire()
    fire.mix(eng)
    a = ALPHA0
    expect = (1 - a) * np.array([1.0, 0.0, 0.0]) + a * 1.0 / math.sqrt(2.0) * np.array([1.0, 1.0, 0.0])
    np.testing.assert_allclose(eng.v[0], expect, rtol=1e-14)
    assert fire.alpha == ALPHA0 and fire.mixes == 1 and fire.restarts == 0


def test_alpha_shrinks_only_after_n_min_downhill_mixes_and_resets_uphill():
    eng = ArrayEngine([[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
    fire = Fire()
    for _ in range(N_MIN):
        fire.mix(eng)
    assert fire.alpha == ALPHA0
    fire.mix(eng)
    assert fire.alpha == pytest.approx(ALPHA0 * F_ALPHA)
    eng.f = -eng.f  # uphill: P < 0
    fire.mix(eng)
    assert eng.quenches == 1 and np.all(eng.v == 0.0)
    assert fire.alpha == ALPHA0 and fire.downhill == 0 and fire.restarts == 1


def test_no_force_and_zero_power_do_not_divide_by_zero():
    eng = ArrayEngine([[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]])
    Fire().mix(eng)  # P = 0: a restart, not a mix
    assert eng.quenches == 1


def test_advance_splits_into_blocks_of_every_steps():
    eng = ArrayEngine([[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]])
    Fire(every=10).advance(eng, 25)
    assert eng.steps == [10, 10, 5]


class SettlingEngine:
    """Kinetic energy per particle and rms force per particle weight, scripted per 0.5 tau chunk; records
    which chunks ran under FIRE (continue_advance) and which as plain steps (advance)."""

    is_root = True

    def __init__(self, script, n=100, mass=1.0):
        self.script, self.k, self.n, self.mass = list(script), -1, n, mass
        self.plain, self.fire_steps, self.quenches = 0, 0, 0
        self._chunk_started = False

    def _next(self):
        self.k = min(self.k + 1, len(self.script) - 1)

    def advance(self, n):
        self.plain += 1
        self._next()

    def continue_advance(self, n):
        if not self._chunk_started:
            self._next()
        self._chunk_started = True
        self.fire_steps += n

    def n_particles(self):
        return self.n

    def kinetic_energy(self):
        self._chunk_started = False
        return self.script[self.k][0] * self.n

    def velocity_force_sums(self):
        force = self.script[self.k][1] * self.mass
        return 1.0, 1.0, force * force * self.n

    def mix_velocities(self, keep, along):
        pass

    def quench(self):
        self.quenches += 1


def _settle(script, relax, **protocol):
    s = preset("tall-silo", "demo").replace(protocol__fill="rain", **{f"protocol__{k}": v for k, v in protocol.items()})
    eng = SettlingEngine(script, mass=s.material.mass)
    driver = _Driver(s, eng, False, {})
    t, settled = driver.settle(20.0, Progress(False, 20.0, "test"), 0.0, "test", relax=relax)
    return t, settled, eng


def test_fire_takes_over_once_landed_and_ends_when_force_and_energy_are_low():
    # (KE per particle, rms force per weight) per chunk: landing, landed, quiet but forces high, settled
    script = [(1.0, 5.0), (5e-4, 2.0), (5e-6, 0.2), (5e-6, 0.04)]
    t, settled, eng = _settle(script, "fire")
    assert settled and t == pytest.approx(2.0), "not at 1.5 tau: the kinetic energy was low, the force not"
    assert eng.plain == 2 and eng.fire_steps > 0, "plain steps until the landing, FIRE after it"


def test_the_force_threshold_is_the_protocols():
    script = [(5e-4, 2.0), (5e-6, 0.2), (5e-6, 0.04)]
    t, settled, _ = _settle(script, "fire", settle_force=0.3)
    assert settled and t == pytest.approx(1.0)
    with pytest.raises(ScenarioError, match="settle_force"):
        preset("tall-silo", "demo").replace(protocol__settle_force=0.0)


def test_quench_ignores_the_force_and_quenches_every_two_tau():
    script = [(5e-4, 2.0)] * 6 + [(5e-6, 9.0)]
    t, settled, eng = _settle(script, "quench")
    assert settled and t == pytest.approx(3.5), "the kinetic energy alone ends it"
    assert eng.fire_steps == 0 and eng.quenches == 2, "quenched at 0.5 and 2.5 tau"


def test_an_unknown_relaxation_is_refused():
    with pytest.raises(ScenarioError, match="settle_relax"):
        preset("tall-silo", "demo").replace(protocol__settle_relax="anneal")


# the fast fill's gas: at protocol.fast_gas_phi, or looser where not every particle fits

def _gas(**changes):
    s = preset("tall-silo", "demo").replace(**changes)
    driver = _Driver(s, SettlingEngine([(0.0, 0.0)]), False, {})
    x, top = driver._gas
    return s, x, top


def test_the_gas_is_placed_at_the_protocols_packing_fraction():
    s, x, top = _gas(seed=1)
    assert len(x) == s.geometry.n_particles
    assert top == pytest.approx(s.geometry.settled_height(0.27))
    assert x[:, 2].max() <= top


def test_a_gas_that_does_not_fit_is_loosened():
    from granel.simulation.fill import FAST_GAS_FALLBACKS

    s, x, top = _gas(seed=2)  # 1,999 of 2,000 fit at 0.27 (measured)
    assert len(x) == s.geometry.n_particles
    assert top == pytest.approx(s.geometry.settled_height(FAST_GAS_FALLBACKS[0]))
    with pytest.raises(ScenarioError, match="fast_gas_phi"):
        preset("tall-silo", "demo").replace(protocol__fast_gas_phi=0.35)
