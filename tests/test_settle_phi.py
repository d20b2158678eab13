"""protocol.settle_phi: the frictionless settling ends once the landed packing reaches the bulk packing fraction.

Checked on the fill's own decision (granel.simulation.fill.Filling.settle) with a scripted engine: the kinetic
energy per particle and the particles' centres are what the script says at each 0.5 tau, so the test
knows when the target must be met and when not (during the landing; in a loose gas).
"""

from __future__ import annotations

import numpy as np
import pytest

from granel.errors import InputError
from granel.model.scenario import Scenario, preset
from granel.simulation.driver import _Driver
from granel.simulation.triggers import Progress


def _lattice(spacing: float, width: float = 12.0, height: float = 20.0, depth: float = 8.0) -> np.ndarray:
    """Centres of a simple cubic lattice filling the container's lower ``height`` d."""
    g = np.arange(spacing / 2, 1e9, spacing)
    xs = g[g < width] - width / 2
    ys, zs = g[g < depth], g[g < height]
    return np.array(np.meshgrid(xs, ys, zs, indexing="ij")).reshape(3, -1).T


class ScriptedEngine:
    """Kinetic energy per particle and centres per call, from a script of (ke, positions)."""

    is_root = True

    def __init__(self, script):
        self.script = list(script)
        self.k = -1
        self.quenches = 0

    def advance(self, n):
        self.k = min(self.k + 1, len(self.script) - 1)

    def n_particles(self):
        return len(self.script[self.k][1])

    def kinetic_energy(self):
        return self.script[self.k][0] * self.n_particles()

    def positions(self):
        return self.script[self.k][1]

    def quench(self):
        self.quenches += 1


def _settle(script, settle_phi):
    s = preset("tall-silo", "demo").replace(protocol__settle_phi=settle_phi, protocol__fill="rain")
    driver = _Driver(s, ScriptedEngine(script), False, {})
    return driver.settle(10.0, Progress(False, 10.0, "test"), 0.0, "test", phi_target=settle_phi)


DENSE = _lattice(0.9)   # simple cubic at spacing 0.9 d: phi = (pi/6)/0.729 = 0.718 in the bulk
LOOSE = _lattice(1.2)   # phi = 0.303


def test_the_target_ends_the_settling_while_the_gas_is_still_landing():
    """The bed passes the target before the last particles land (the paper tall silo's bed read 0.6393
    when the kinetic energy first fell below 0.1 m g d per particle), so the target is read from the start."""
    t, settled = _settle([(5.0, LOOSE), (5.0, DENSE), (2.0, DENSE), (1e-3, DENSE)], settle_phi=0.7)
    assert settled and t == pytest.approx(1.0), "at the first chunk whose bed reaches it, kinetic energy or not"


def test_a_loose_packing_settles_by_its_kinetic_energy_only():
    t, settled = _settle([(0.05, LOOSE), (1e-3, LOOSE), (1e-6, LOOSE)], settle_phi=0.7)
    assert settled and t == pytest.approx(1.5), "the phi target is never met; the kinetic energy criterion ends it"


def test_off_by_default_and_in_every_reduced_preset():
    t, settled = _settle([(0.05, DENSE), (1e-6, DENSE)], settle_phi=0.0)
    assert settled and t == pytest.approx(1.0)
    for name in ("tall-silo", "wide-silo", "wide-push"):
        assert preset(name, "demo").protocol.settle_phi == 0.0 and preset(name, "quick").protocol.settle_phi == 0.0
        assert preset(name, "paper").protocol.settle_phi == pytest.approx(0.635)


@pytest.mark.parametrize("value", [-0.1, 0.75, float("nan")])
def test_a_bad_target_is_refused(value):
    with pytest.raises(InputError, match="protocol.settle_phi"):
        Scenario().replace(protocol__settle_phi=value)


def test_near_the_target_the_packing_fraction_is_read_every_tenth_of_a_tau():
    """Within PHI_NEAR below the target the checks come every PHI_CHUNK tau (a reading every 0.5 tau
    overshot the paper tall silo's target by 0.004); far from it, every SETTLE_CHUNK."""
    from granel.simulation.fill import PHI_CHUNK, PHI_NEAR, SETTLE_CHUNK

    s = preset("tall-silo", "demo").replace(protocol__fill="rain")
    probe = _Driver(s, ScriptedEngine([(0.05, DENSE)]), False, {})
    probe.engine.advance(1)
    dense_phi = probe.bulk_phi_now()
    assert 0.6 < dense_phi < 0.74
    near = dense_phi + PHI_NEAR / 2  # the dense packing reads just below it: never met, but near
    t, settled = _settle([(0.05, DENSE), (0.05, DENSE), (0.05, DENSE), (1e-6, DENSE)], settle_phi=near)
    assert settled and t == pytest.approx(SETTLE_CHUNK + 3 * PHI_CHUNK), "after the first near reading, tenths of a tau"
    far = dense_phi + 2 * PHI_NEAR
    t, settled = _settle([(0.05, DENSE), (0.05, DENSE), (0.05, DENSE), (1e-6, DENSE)], settle_phi=far)
    assert settled and t == pytest.approx(4 * SETTLE_CHUNK)


def test_particles_still_landing_do_not_lift_the_region_the_target_is_read_on():
    """A settled bed under a loose layer of particles still falling onto it: read with the top of its
    region following the particles' tops, the loose cells enter the mean and the target is missed; held
    at the height the particles fill at the target (Filling.height_at_phi), the reading is the bed's.
    (On the paper tall silo a reading that followed the tops jumped 0.005 in 0.1 tau as the last
    particles landed, and friction came back at 0.638 for a target of 0.635: docs/reproduce.md.)"""
    s = preset("tall-silo", "demo").replace(protocol__fill="rain")
    bed = _lattice(0.9, height=20.0)
    above = _lattice(1.6, height=20.0) + np.array([0.0, 0.0, 21.0])  # a gas at phi 0.13, 21-41 d
    landing = np.concatenate([bed, above])
    probe = _Driver(s, ScriptedEngine([(0.05, bed)]), False, {})
    probe.engine.advance(1)
    bed_phi = probe.bulk_phi_now()
    target = bed_phi - 0.005
    probe = _Driver(s, ScriptedEngine([(0.05, landing)]), False, {})
    probe.engine.advance(1)
    followed, held = probe.bulk_phi_now(), probe.bulk_phi_now(target)
    assert followed < bed_phi - 0.1, "the region that follows the tops takes in the loose cells"
    assert probe.height_at_phi(len(landing), target) < 41.0
    assert held == pytest.approx(bed_phi, abs=0.02), "held at the target's height, the region is (nearly) the bed"
    t, settled = _settle([(2.0, landing), (1e-3, landing)], settle_phi=target)
    assert settled and t == pytest.approx(0.5), "the target is met at the first reading"


def test_the_height_at_the_target_is_the_volume_over_the_cross_section():
    s = preset("tall-silo", "demo")
    probe = _Driver(s, ScriptedEngine([(0.05, DENSE)]), False, {})
    g = s.geometry
    assert probe.height_at_phi(2000, 0.635) == pytest.approx(2000 * (np.pi / 6) / (0.635 * g.width * g.depth))
    assert probe.height_at_phi(2000, 0.0) is None
