"""Physics every engine must get right, checked through the Engine primitives alone.

* Single collisions without gravity against the damped linear spring, on every
  device each engine declares (the CUDA one through numba-cuda's simulator where
  there is no GPU: tests/native/test_cuda_simulator.py)
  (docs/physics.md): the restitution of a pair and of a sphere on the base,
  and gross sliding on the base (the tangential impulse is mu times the
  integral of |F_n|, and the spin change is exactly -(5/2) dv_x / R).
  Tolerances come from the time step, as derived in tests/test_contact_law.py
  (which also checks the LAMMPS engine step by step).
* A packing settled to rest by the engine: the walls carry the weight, every
  particle is in force balance with its contacts and gravity, and the
  contact stress obeys the static virial identity.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import granel
from granel.model.geometry import SlitSilo
from granel.model.contact_law import HookeanHistory
from granel.simulation.engines import make_engine
from tests.helpers import net_contact_force

pytestmark = pytest.mark.engine

LAW = HookeanHistory()
DT = 1e-4
DENSITY = 6.0 / math.pi  # m = 1 for d = 1
R = 0.5


def _normal(meff):
    """(wd, beta, t_c, e) of the damped normal spring at effective mass meff."""
    beta = LAW.gamma_n / 2.0
    wd = math.sqrt(LAW.kn / meff - beta**2)
    tc = math.pi / wd
    return wd, beta, tc, math.exp(-beta * tc)


def _restitution_tol(meff):
    """A step samples the damping jumps at touch and separation up to dt/2 off: gamma dt (1 + e) / (2 e)."""
    *_, e = _normal(meff)
    return LAW.gamma_n * DT * (1 + e) / (2 * e) * 1.15


def _collide(new_engine, atoms, steps, gravity=0.0):
    """Spheres (x, v, omega) in a wide empty silo without gravity; the final Frame after ``steps`` steps."""
    eng = new_engine()
    try:
        eng.build(SlitSilo(20.0, 20.0), LAW, dt=DT, gravity=gravity, bottom=-5.0, top=10.0)
        x, v, w = (np.array([a[k] for a in atoms], dtype=float) for k in range(3))
        ids = eng.insert(x, v, w, diameter=2 * R, density=DENSITY)
        eng.advance(steps)
        frame = eng.snapshot(steps * DT)
    finally:
        eng.close()
    order = np.argsort(frame.ids)
    assert np.array_equal(frame.ids[order], ids)
    return frame.v[order], frame.omega[order]


def test_pair_head_on_restitution(engine_on_device):
    v0 = 1.0
    atoms = [((-0.51, 10.0, 5.0), (v0 / 2, 0, 0), (0, 0, 0)), ((0.51, 10.0, 5.0), (-v0 / 2, 0, 0), (0, 0, 0))]
    v, _ = _collide(engine_on_device, atoms, 400)
    e = (v[1, 0] - v[0, 0]) / v0
    *_, e_exact = _normal(0.5)
    assert e == pytest.approx(e_exact, rel=_restitution_tol(0.5))
    assert v[0, 0] + v[1, 0] == pytest.approx(0.0, abs=1e-12), "momentum is conserved"


def test_set_timestep_integrates_on_the_new_step(engine_on_device):
    """A fast fill settles on a coarser step: after set_timestep(2 dt), 200 steps are the time 400 steps of
    dt were, and the collision's restitution is within that step's bound."""
    v0, coarse = 1.0, 2 * DT
    eng = engine_on_device()
    try:
        eng.build(SlitSilo(20.0, 20.0), LAW, dt=DT, gravity=0.0, bottom=-5.0, top=10.0)
        eng.insert([(-0.51, 10.0, 5.0), (0.51, 10.0, 5.0)], [(v0 / 2, 0, 0), (-v0 / 2, 0, 0)], np.zeros((2, 3)),
                   diameter=2 * R, density=DENSITY)
        eng.set_timestep(coarse)
        eng.advance(200)
        frame = eng.snapshot(200 * coarse)
    finally:
        eng.close()
    v = frame.v[np.argsort(frame.ids)]
    *_, e_exact = _normal(0.5)
    tol = _restitution_tol(0.5) * coarse / DT
    assert (v[1, 0] - v[0, 0]) / v0 == pytest.approx(e_exact, rel=tol)
    assert (v[1, 0] - v[0, 0]) / v0 != pytest.approx(e_exact, rel=1e-6), "the coarse step is not the exact one"
    # they touch after 0.02 tau and part after about 0.025: 200 steps of dt would end inside the collision
    assert np.ptp(frame.x[:, 0]) > 1.005, "apart again: 200 coarse steps lasted 0.04 tau"


def test_positions_are_the_snapshots_wrapped_into_the_box(engine_on_device):
    """Engine.positions: every centre, the periodic y wrapped (a fill decides from it on every rank)."""
    eng = engine_on_device()
    try:
        eng.build(SlitSilo(10.0, 8.0), LAW, dt=DT, gravity=0.0, bottom=-5.0, top=20.0)
        x = np.array([[0.0, 7.9, 5.0], [1.0, 0.2, 5.0], [2.0, 4.0, 1.0]])
        eng.insert(x, np.tile([0.0, 1.0, 0.0], (3, 1)), np.zeros((3, 3)), diameter=2 * R, density=DENSITY)
        eng.advance(2000)  # 0.2 tau at 1 d/tau in y: the first leaves y = 8 and comes back at 0.1
        positions, frame = eng.positions(), eng.snapshot(2000 * DT, contacts=False)
    finally:
        eng.close()
    assert positions.shape == (3, 3)
    np.testing.assert_allclose(np.sort(positions, axis=0), np.sort(frame.x, axis=0), atol=1e-12)
    np.testing.assert_allclose(np.sort(positions[:, 1]), [0.1, 0.4, 4.2], atol=1e-9)


def test_wall_head_on_restitution(engine_on_device):
    v0 = 1.0
    v, _ = _collide(engine_on_device, [((0.0, 10.0, 0.51), (0, 0, -v0), (0, 0, 0))], 400)
    *_, e_exact = _normal(1.0)
    assert v[0, 2] / v0 == pytest.approx(e_exact, rel=_restitution_tol(1.0))


@pytest.mark.parametrize("vx, wy", [(3.0, -8.0), (-5.0, 2.0)])
def test_wall_oblique_sliding(engine_on_device, vx, wy):
    """Gross sliding throughout: dv_x = -sign(u0) mu int|F_n| dt / m, dw_y = -(5/2) dv_x / R."""
    v0 = 1.0
    v, w = _collide(engine_on_device, [((0.0, 10.0, 0.51), (vx, 0, -v0), (0, wy, 0))], 400)
    wd, beta, _, e = _normal(1.0)
    t_star = (math.pi - math.atan(2 * beta * wd / (wd**2 - beta**2))) / wd
    ddelta = v0 * math.exp(-beta * t_star) * (math.cos(wd * t_star) - beta / wd * math.sin(wd * t_star))
    impulse = v0 * ((1 + e) + 2 * (abs(ddelta) / v0 - e))
    u0 = vx - R * wy
    assert abs(u0) > 3.5 * LAW.mu_walls * impulse, "chosen to slide throughout"
    dvx = v[0, 0] - vx
    assert dvx == pytest.approx(-math.copysign(LAW.mu_walls * impulse, u0), rel=4e-3)
    assert w[0, 1] - wy == pytest.approx(-2.5 * dvx / R, rel=1e-9)
    assert np.sign(v[0, 0] - R * w[0, 1]) == np.sign(u0), "the slip keeps its sign: sliding throughout"


# --------------------------------------------------------------------------
# a packing settled to rest through the Engine primitives


@pytest.fixture(scope="session")
def settled(engine_name):
    """300 spheres rained into a 10d x 8d silo and settled: quench once landed, again every 10 checks,
    until the kinetic energy per particle is below 1e-12 m g d at two checks in a row (2,000 steps apart)."""
    n, width, depth = 300, 10.0, 8.0  # a whole number of 2.5d cells across
    silo = SlitSilo(width, depth)
    fill_h = 2.0 * n * (math.pi / 6.0) / (0.6 * width * depth) + 1.0
    eng = make_engine(engine_name)
    try:
        eng.build(silo, LAW, dt=DT, gravity=1.0, bottom=-1.0, top=fill_h + 2.0)
        ids = eng.insert_random(silo.interior(R + 1e-3, fill_h, margin=R + 1e-3), n, seed=3, diameter=1.0,
                                density=DENSITY)
        assert len(ids) == n
        since, quiet, steps = None, 0, 0
        while True:
            eng.advance(2000)
            steps += 2000
            ke = eng.kinetic_energy() / n
            if since is not None:
                since += 1
                quiet = quiet + 1 if ke < 1e-12 else 0
                if quiet >= 2:
                    break
            if (since is None and ke < 1e-5) or (since is not None and since >= 10 and quiet == 0):
                eng.quench()
                since = 0
            assert steps < 800_000, f"not settled after {steps} steps (KE per particle {ke:.2e})"
        frame = eng.snapshot(steps * DT)
    finally:
        eng.close()
    return frame, silo


def test_walls_carry_the_weight(settled):
    frame, _ = settled
    c = frame.contacts
    weight = frame.mass.sum()
    wall = c.force[c.is_wall].sum(axis=0)
    assert wall[2] == pytest.approx(weight, rel=1e-3)
    assert abs(wall[0]) < 1e-3 * weight and abs(wall[1]) < 1e-3 * weight


def test_each_particle_is_in_force_balance(settled):
    frame, _ = settled
    weight = np.zeros((len(frame), 3))
    weight[:, 2] = -frame.mass  # g = 1 along -z
    residual = np.linalg.norm(net_contact_force(frame) + weight, axis=1)
    assert residual.max() < 1e-2, f"max |sum F + m g| = {residual.max():.2e} m g"
    assert np.median(residual) < 1e-3


def test_contact_stress_obeys_the_virial_identity(settled):
    """Static equilibrium: sum over cells of T V = sum over wall contacts of x_c (x) F + sum of m x (x) g.

    Pair contacts appear twice with opposite forces at one point, so only wall
    terms survive of sum_l sum_k x_c (x) F_k; each particle's balance turns
    -sum_l x_l (x) sum_k F_k into sum_l m x_l (x) g. Rows x and z only (across
    the periodic y boundary the two copies of a contact point differ by the
    period). The derivation is in tests/test_lammps_crosscheck.py.
    """
    frame, _ = settled
    grid = granel.CellGrid.for_box(frame.box, cell=(2.5, 8.0, 2.5))
    ds = granel.measure(frame, grid)
    T = ds["T"].transpose("x", "y", "z", "i", "j").values
    total = np.nansum(T, axis=(0, 1, 2)) * grid.cell_volume
    c = frame.contacts
    w = c.is_wall
    expected = np.einsum("ki,kj->ij", c.point[w], c.force[w]) + np.einsum(
        "k,ki,j->ij", frame.mass, frame.x, np.array([0.0, 0.0, -1.0]))
    zz = abs(expected[2, 2])
    assert total[2, 2] < 0 and total[0, 0] < 0, "a packing under gravity is compressed"
    for name, (a, b) in {"xx": (0, 0), "zz": (2, 2), "xz": (0, 2), "zx": (2, 0)}.items():
        assert abs(total[a, b] - expected[a, b]) < 1e-2 * zz, name


# ---------------------------------------------------------------------------
# FIRE's primitives (granel.simulation.fire): force and velocity sums, velocity mixing


def test_fire_sums_and_mixing_in_free_fall(engine_on_device):
    """Three spheres falling apart in gravity: F = -m g z exactly, so the sums are analytic; after
    mix_velocities(keep, along) every velocity is keep v + along F, and the spins are kept."""
    eng = engine_on_device()
    try:
        eng.build(SlitSilo(20.0, 20.0), LAW, dt=DT, gravity=1.0, bottom=-5.0, top=20.0)
        x = np.array([[-5.0, 5.0, 10.0], [0.0, 10.0, 12.0], [5.0, 15.0, 14.0]])
        v0 = np.array([[0.3, -0.2, 0.5], [-1.0, 0.0, 0.0], [0.0, 0.7, -0.4]])
        w0 = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
        eng.insert(x, v0, w0, diameter=2 * R, density=DENSITY)
        eng.advance(100)
        eng.continue_advance(100)
        before = eng.snapshot(0.0, contacts=False)
        power, v2, f2 = eng.velocity_force_sums()
        eng.mix_velocities(0.25, 0.5)
        eng.continue_advance(1)
        after = eng.snapshot(0.0, contacts=False)
    finally:
        eng.close()
    o1, o2 = np.argsort(before.ids), np.argsort(after.ids)
    v, m = before.v[o1], before.mass[o1]
    np.testing.assert_allclose(v, v0 + [0.0, 0.0, -200 * DT], atol=1e-12), "200 steps of free fall"
    assert power == pytest.approx(float(np.sum(-m * v[:, 2])), rel=1e-12)
    assert v2 == pytest.approx(float(np.sum(v * v)), rel=1e-12)
    assert f2 == pytest.approx(float(np.sum(m * m)), rel=1e-12)
    mixed = 0.25 * v + 0.5 * np.outer(m, [0.0, 0.0, -1.0])
    np.testing.assert_allclose(after.v[o2], mixed + [0.0, 0.0, -DT], atol=1e-12), "mixed, then one step of fall"
    np.testing.assert_allclose(after.omega[o2], w0, atol=1e-12), "spins kept"


def test_fire_force_sum_is_the_contact_forces_and_gravity(engine_on_device):
    """Two spheres at rest, overlapping by 1e-3 d, one of them pressed 1e-4 d into the base (the other
    just touching it): F.F from the
    engine equals the sum over particles of (their contacts' net force - m g z)^2, from the snapshot's
    own contact list. (At rest, as the contact list's damping force need not be the one applied at the
    last step's half-step velocity: 0.25 % apart in LAMMPS for spheres 5 steps into a collision.)"""
    eng = engine_on_device()
    try:
        eng.build(SlitSilo(20.0, 20.0), LAW, dt=DT, gravity=1.0, bottom=-5.0, top=20.0)
        eng.insert([(-0.4995, 10.0, 0.4999), (0.4995, 10.0, 0.5)], np.zeros((2, 3)), np.zeros((2, 3)),
                   diameter=2 * R, density=DENSITY)
        eng.refresh()  # the forces of this state, without a step
        frame = eng.snapshot(0.0)
        power, v2, f2 = eng.velocity_force_sums()
    finally:
        eng.close()
    force = net_contact_force(frame) - np.outer(frame.mass, [0.0, 0.0, 1.0])
    assert len(frame.contacts.force) == 2, "the pair, and the lower sphere on the base (the other just touches it)"
    assert f2 == pytest.approx(float(np.sum(force * force)), rel=1e-9)
    assert f2 > 2 * (LAW.kn * 1e-3) ** 2, "the pair's spring force is in it"
    assert power == 0.0 and v2 == 0.0
