"""LAMMPS's contact law against analytic results of the damped linear spring (docs/physics.md).

Single collisions without gravity: two spheres head-on (``pair
gran/hooke/history``), a sphere on a plane wall (``fix wall/gran granular
hooke ... tangential linear_history ... damping mass_velocity``) head-on,
obliquely with spin in gross sliding, and obliquely in sticking; the pair
also sticking.  Parameters of the paper: k_n = 2e5, k_t = 2/7 k_n,
gamma_n = gamma_t = 50, mu = 0.5, dt = 1e-4; d = m = 1 (R = 1/2).  Every
step is recorded by a ``dump`` inside one ``run`` (a run split in pieces
would re-evaluate the forces at each start, docs/lammps.md).

Analytic results
----------------
Normal (overlap delta, approach speed v0 at touch, m_eff = m/2 for the pair,
m for the wall): m_eff delta'' = -(k_n delta + m_eff gamma_n delta'), so with
w0^2 = k_n/m_eff, beta = gamma_n/2, wd = sqrt(w0^2 - beta^2), zeta = beta/w0:

    delta(t) = (v0/wd) exp(-beta t) sin(wd t),    t_c = pi/wd,
    e = exp(-beta t_c) = exp(-pi zeta / sqrt(1 - zeta^2)).

The contact ends when delta returns to 0, but the normal force
F_n = k_n delta + m_eff gamma_n delta' (damping included) turns attractive
earlier, at t* where delta'' = 0: wd t* = pi - atan(2 beta wd/(wd^2 - beta^2)).

Sliding on the wall (Coulomb limit |F_t| = mu |F_n| with F_n including the
damping, docs/lammps.md; the slip velocity u = v_x - R w_y keeps its sign):
the tangential impulse is mu times the integral of |F_n|, not of F_n, and

    int |F_n| dt = m v0 [(1 + e) + 2 (|delta'(t*)|/v0 - e)],
    dv_x = -sign(u0) mu int|F_n| dt / m,

0.57% more than the naive mu (1 + e) v0 for these parameters.  The friction
force acts at the contact point r = (0, 0, -R), so its torque is
tau_y = -R F_x and, for a solid sphere (I = 2/5 m R^2), dw_y = -(5/2) dv_x / R
exactly, whatever the history of the force.

Sticking: with u the relative tangential surface velocity (rotation
included) and s its integral (the tangential spring), F_t = -k_t s -
m_eff gamma_t u, and u' = F_t (1/m_eff + R^2/I_eff) = 3.5 F_t/m_eff for equal
solid spheres or a sphere on a wall, so

    s'' + 3.5 gamma_t s' + 3.5 (k_t/m_eff) s = 0,   s(0) = 0, s'(0) = u0,
    s(t) = (u0/W) exp(-b t) sin(W t), b = 1.75 gamma_t, W = sqrt(3.5 k_t/m_eff - b^2),

valid while |F_t| < mu |F_n| (until about 0.96 t_c here, when F_n fades).

Tolerances, from the time step
------------------------------
Velocity Verlet as in ``fix nve/sphere`` evaluates the damping with the
half-step velocity, so the scheme solves the oscillator with k and gamma
scaled by 1/(1 - gamma dt/2): the contact time comes out shorter by
gamma dt/4 + (w0 dt)^2/24 (the second term is Verlet's phase error), 1.42e-3
(pair) and 1.33e-3 (wall); the test checks that shift to 2e-4.  The damping
force jumps to m_eff gamma v0 at touch and from -m_eff gamma e v0 at
separation, and a step samples each jump up to dt/2 off, so the impulse errs
by up to m_eff gamma v0 (1 + e) dt/2: a relative error in e of up to
gamma dt (1 + e)/(2 e), 5.3e-3 (pair) and 5.5e-3 (wall), and in the sliding
impulse gamma dt (1 + e)/(2 int|F_n|/(m v0)) = 2.5e-3.  The tangential
damping rate 3.5 gamma_t = 175 /tau is large, and the sticking force follows
the analytic solution only to first order in dt (1.4% of its amplitude at
dt = 1e-4); the test checks the first order by halving dt.  Where the
scheme's own sampling is followed (the spring integrates the half-step
velocities, the first contact step sees the pre-contact velocity) the law
holds to round-off at every step.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pytest

from granel.simulation.engines.lammps_input import pair_commands, particle_commands, wall_law
from granel.simulation.engines.lammps_library import new_lammps

pytestmark = pytest.mark.lammps

from tests.helpers import skip_without_lammps  # noqa: E402

skip_without_lammps()

from tests.lammps_packing import DENSITY, DT, GAMMA_N, GAMMA_T, KN, KT, LAW, MU_P, MU_W  # noqa: E402

R = 0.5
M = 1.0  # d = 1 at density 6/pi
I_SPHERE = 0.4 * M * R**2
PHASES = (0.001, 0.25, 0.5, 0.75)  # where in a step the touch falls
PRE_STEPS = 5  # steps of free flight before the touch


# --------------------------------------------------------------------------
# simulation


def _collide(atoms, steps, wall=False, dt=DT):
    """Run ``steps`` steps of the given spheres (no gravity); record every step.

    ``atoms``: list of (position, velocity, angular velocity).  With ``wall``
    a plane wall at z = 0 (below).  Returns arrays of shape (steps + 1,
    n_atoms, 3): ``x``, ``v``, ``w`` at the end of each step (full-step
    velocities) and ``f``, ``tq``, the force and torque computed in that step
    (with the half-step velocities), row 0 being the initial state.
    """
    fd, path = tempfile.mkstemp(prefix="granel_contact_", suffix=".dump")
    os.close(fd)
    lmp = new_lammps()
    try:
        cmds = [
            "units lj",
            "atom_style sphere",
            "boundary f f f",
            "comm_modify vel yes",
            "region box block -5 5 -5 5 -5 5 units box",
            "create_box 1 box",
        ]
        cmds += [f"create_atoms 1 single {x[0]!r} {x[1]!r} {x[2]!r} units box" for x, _, _ in atoms]
        cmds += particle_commands("all", 1.0, DENSITY)
        for k, (_, v, w) in enumerate(atoms, start=1):
            cmds += [
                f"group a{k} id {k}",
                f"velocity a{k} set {v[0]!r} {v[1]!r} {v[2]!r} units box",
                f"set atom {k} omega {w[0]!r} {w[1]!r} {w[2]!r}",
            ]
        cmds += [
            *pair_commands(LAW),
            "neighbor 0.3 bin",
            "neigh_modify delay 0 every 1 check yes",
            f"timestep {dt!r}",
            "fix integrate all nve/sphere",
        ]
        if wall:
            cmds.append(f"fix wall all wall/gran {wall_law(LAW)} zplane 0.0 NULL")
        cmds += [
            f"dump rec all custom 1 {path} id x y z vx vy vz fx fy fz omegax omegay omegaz tqx tqy tqz",
            "dump_modify rec format float %.17g sort id",
            f"run {steps}",
        ]
        lmp.commands_list(cmds)
        lmp.close()
        lines = open(path).read().splitlines()
    finally:
        os.unlink(path)
    n = len(atoms)
    rows, k = [], 0
    while k < len(lines):
        assert lines[k].startswith("ITEM: TIMESTEP") and lines[k + 8].startswith("ITEM: ATOMS")
        rows.append(np.array([[float(t) for t in lines[k + 9 + i].split()] for i in range(n)]))
        k += 9 + n
    a = np.array(rows)
    assert a.shape[0] == steps + 1
    cols = {"x": slice(1, 4), "v": slice(4, 7), "f": slice(7, 10), "w": slice(10, 13), "tq": slice(13, 16)}
    return {name: a[:, :, c] for name, c in cols.items()}


def _half_step(rec, dt):
    """Velocities and spins the step's forces were computed with: v_(n-1/2) = v_n - dt/2 f_n/m."""
    return rec["v"] - 0.5 * dt * rec["f"] / M, rec["w"] - 0.5 * dt * rec["tq"] / I_SPHERE


def _crossings(t, y):
    """Times where y changes sign, by linear interpolation."""
    k = np.flatnonzero(np.sign(y[1:]) != np.sign(y[:-1]))
    return t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])


# --------------------------------------------------------------------------
# analytic results


def _normal(meff, kn=KN, gamma=GAMMA_N):
    """The damped linear spring in the normal direction (module docstring)."""
    w0 = math.sqrt(kn / meff)
    beta = gamma / 2
    wd = math.sqrt(w0**2 - beta**2)
    zeta = beta / w0
    e = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    tc = math.pi / wd
    assert e == pytest.approx(math.exp(-beta * tc), rel=1e-14)
    t_star = (math.pi - math.atan(2 * beta * wd / (wd**2 - beta**2))) / wd
    ddelta_star = math.exp(-beta * t_star) * (math.cos(wd * t_star) - beta / wd * math.sin(wd * t_star))  # /v0
    assert ddelta_star < -e, "the separation speed peaks before the end of the contact"
    abs_impulse = (1 + e) + 2 * (-ddelta_star - e)  # int |F_n| dt / (m_eff v0)
    return {"w0": w0, "beta": beta, "wd": wd, "e": e, "tc": tc, "t_star": t_star, "abs_impulse": abs_impulse}


def _normal_force(t, v0, meff):
    a = _normal(meff)
    delta = v0 / a["wd"] * np.exp(-a["beta"] * t) * np.sin(a["wd"] * t)
    ddelta = v0 * np.exp(-a["beta"] * t) * (np.cos(a["wd"] * t) - a["beta"] / a["wd"] * np.sin(a["wd"] * t))
    return KN * delta + meff * GAMMA_N * ddelta


def _sticking_force(t, u0, meff):
    """F_t(t) = -k_t s - m_eff gamma_t s' of the sticking tangential oscillator (module docstring)."""
    b = 1.75 * GAMMA_T
    W = math.sqrt(3.5 * KT / meff - b**2)
    s = u0 / W * np.exp(-b * t) * np.sin(W * t)
    ds = u0 * np.exp(-b * t) * (np.cos(W * t) - b / W * np.sin(W * t))
    return -KT * s - meff * GAMMA_T * ds


def _dt_shift(meff, dt=DT):
    """First-order relative shortening of the contact time by the scheme (module docstring)."""
    return GAMMA_N * dt / 4 + (math.sqrt(KN / meff) * dt) ** 2 / 24


def _restitution_tol(meff, dt=DT):
    e = _normal(meff)["e"]
    return GAMMA_N * dt * (1 + e) / (2 * e)


# --------------------------------------------------------------------------
# head-on


@pytest.mark.parametrize("phase", PHASES)
def test_pair_head_on(phase):
    v0 = 1.0
    gap = v0 * (PRE_STEPS + phase) * DT
    rec = _collide(
        [((-R - gap / 2, 0, 0), (v0 / 2, 0, 0), (0, 0, 0)), ((R + gap / 2, 0, 0), (-v0 / 2, 0, 0), (0, 0, 0))], 80
    )
    meff = M * M / (M + M)
    a = _normal(meff)
    t = np.arange(rec["x"].shape[0]) * DT
    delta = 2 * R - np.linalg.norm(rec["x"][:, 0] - rec["x"][:, 1], axis=1)
    t_in, t_out = _crossings(t, delta)
    assert t_in == pytest.approx(gap / v0, rel=1e-9), "free flight is exact"
    e = (rec["v"][-1, 1, 0] - rec["v"][-1, 0, 0]) / v0
    tc = t_out - t_in
    err_e, err_tc = e / a["e"] - 1, tc / a["tc"] - 1
    print(
        f"\npair, touch at {phase:.3f} of a step: e = {e:.6f} (analytic {a['e']:.6f}, {err_e:+.2e}); "
        f"t_c = {tc:.6e} (analytic {a['tc']:.6e}, {err_tc:+.2e}; predicted scheme shift {-_dt_shift(meff):+.2e})"
    )
    assert abs(err_e) < _restitution_tol(meff)
    assert abs(err_tc) < 2e-3
    assert err_tc == pytest.approx(-_dt_shift(meff), abs=2e-4)
    # momentum is conserved, the motion stays on the line of centres, nothing spins
    assert np.allclose(rec["v"][:, 0] + rec["v"][:, 1], 0.0, atol=1e-12)
    assert np.all(rec["v"][:, :, 1:] == 0) and np.all(rec["w"] == 0)
    # step by step: F_n = k_n delta + m_eff gamma_n (approach speed at the half step), on atom 1 along -x
    vh, _ = _half_step(rec, DT)
    on = delta > 0
    approach = vh[on, 0, 0] - vh[on, 1, 0]
    expect = KN * delta[on] + meff * GAMMA_N * approach
    assert np.allclose(-rec["f"][on, 0, 0], expect, rtol=0, atol=1e-9 * KN * delta.max())


@pytest.mark.parametrize("phase", PHASES)
def test_wall_head_on(phase):
    v0 = 1.0
    gap = v0 * (PRE_STEPS + phase) * DT
    rec = _collide([((0, 0, R + gap), (0, 0, -v0), (0, 0, 0))], 120, wall=True)
    a = _normal(M)
    t = np.arange(rec["x"].shape[0]) * DT
    delta = R - rec["x"][:, 0, 2]
    t_in, t_out = _crossings(t, delta)
    assert t_in == pytest.approx(gap / v0, rel=1e-9)
    e = rec["v"][-1, 0, 2] / v0
    tc = t_out - t_in
    err_e, err_tc = e / a["e"] - 1, tc / a["tc"] - 1
    print(
        f"\nwall, touch at {phase:.3f} of a step: e = {e:.6f} (analytic {a['e']:.6f}, {err_e:+.2e}); "
        f"t_c = {tc:.6e} (analytic {a['tc']:.6e}, {err_tc:+.2e}; predicted scheme shift {-_dt_shift(M):+.2e})"
    )
    assert abs(err_e) < _restitution_tol(M)
    assert abs(err_tc) < 2e-3
    assert err_tc == pytest.approx(-_dt_shift(M), abs=2e-4)
    vh, _ = _half_step(rec, DT)
    on = delta > 0
    expect = KN * delta[on] - M * GAMMA_N * vh[on, 0, 2]
    assert np.allclose(rec["f"][on, 0, 2], expect, rtol=0, atol=1e-9 * KN * delta.max())


# --------------------------------------------------------------------------
# oblique, sliding throughout


@pytest.mark.parametrize("phase", (0.001, 0.3, 0.6))
@pytest.mark.parametrize(("vx", "wy"), [(3.0, -8.0), (-5.0, 2.0)])
def test_wall_oblique_sliding(vx, wy, phase):
    """Gross sliding: dv_x = -sign(u0) mu int|F_n| dt/m and dw_y = -(5/2) dv_x/R."""
    v0 = 1.0
    gap = v0 * (PRE_STEPS + phase) * DT
    rec = _collide([((0, 0, R + gap), (vx, 0, -v0), (0, wy, 0))], 140, wall=True)
    a = _normal(M)
    u0 = vx - R * wy  # slip velocity of the contact point: v + w x (0, 0, -R)
    assert abs(u0) > 3.5 * MU_W * a["abs_impulse"] * v0, "chosen to slide throughout"
    dvx = rec["v"][-1, 0, 0] - vx
    dwy = rec["w"][-1, 0, 1] - wy
    exact = -np.sign(u0) * MU_W * a["abs_impulse"] * v0
    naive = -np.sign(u0) * MU_W * (1 + a["e"]) * v0
    err, err_naive = dvx / exact - 1, dvx / naive - 1
    tol = GAMMA_N * DT * (1 + a["e"]) / (2 * a["abs_impulse"])
    print(
        f"\nsliding u0 = {u0:+.1f}, touch at {phase:.3f}: dv_x = {dvx:+.6f}; mu int|F_n| = {exact:+.6f} ({err:+.2e}); "
        f"mu (1+e) v0 = {naive:+.6f} ({err_naive:+.2e}); R dw_y/dv_x = {R * dwy / dvx:.12f}"
    )
    assert abs(err) < tol
    assert abs(err) < abs(err_naive), "the attractive end of F_n counts in |F_n|"
    # spin: the friction's torque about the centre, arm R
    assert R * dwy / dvx == pytest.approx(-2.5, rel=1e-9)
    # the normal motion does not feel the friction on a flat wall
    assert rec["v"][-1, 0, 2] / v0 / a["e"] - 1 == pytest.approx(0.0, abs=_restitution_tol(M))
    # every contact step is at the Coulomb limit, against the slip, with the torque -R F_x
    on = R - rec["x"][:, 0, 2] > 0
    f, tq = rec["f"][on, 0], rec["tq"][on, 0]
    assert np.allclose(f[:, 0], -np.sign(u0) * MU_W * np.abs(f[:, 2]), rtol=1e-12, atol=0)
    assert np.allclose(tq[:, 1], -R * f[:, 0], rtol=1e-12, atol=0)
    assert np.all(np.abs(f[:, 2]) > 0) and np.any(f[:, 2] < 0), "F_n turns attractive before the end"
    u_end = rec["v"][-1, 0, 0] - R * rec["w"][-1, 0, 1]
    assert np.sign(u_end) == np.sign(u0), "still sliding when the contact ends"


# --------------------------------------------------------------------------
# sticking


def _sticking_window(u0, v0, meff):
    """Analytic end of sticking: the first time |F_t| reaches mu |F_n|."""
    tc = _normal(meff)["tc"]
    tg = np.linspace(0.0, tc, 200_001)
    slip = np.abs(_sticking_force(tg, u0, meff)) >= MU_P * np.abs(_normal_force(tg, v0, meff))
    return tg[np.argmax(slip)] if slip.any() else tc


def _wall_sticking(vx, wy, dt):
    v0 = 1.0
    phase = 0.001
    gap = v0 * (PRE_STEPS + phase) * dt
    rec = _collide([((0, 0, R + gap), (vx, 0, -v0), (0, wy, 0))], int(round(0.012 / dt)), wall=True, dt=dt)
    t = np.arange(rec["x"].shape[0]) * dt - (PRE_STEPS + phase) * dt
    on = R - rec["x"][:, 0, 2] > 0
    return rec, t, on


@pytest.mark.parametrize(("vx", "wy"), [(0.05, -0.1), (-0.02, 0.3)])
def test_wall_sticking(vx, wy):
    """The tangential spring: F_t = -k_t s - m gamma_t u, with s the integral of u (rotation included)."""
    v0 = 1.0
    u0 = vx - R * wy
    rec, t, on = _wall_sticking(vx, wy, DT)
    k = np.flatnonzero(on)
    f = rec["f"][:, 0]
    # the first contact step: the spring holds u0 dt, the damping sees u0 (the pre-contact velocity)
    first = -KT * u0 * DT - M * GAMMA_T * u0
    assert f[k[0], 0] == pytest.approx(first, rel=1e-12)
    # every step until the slip: s = sum of the half-step slip velocities times dt
    vh, wh = _half_step(rec, DT)
    uh = vh[:, 0, 0] - R * wh[:, 0, 1]
    s = np.cumsum(uh[k]) * DT
    law = -KT * s - M * GAMMA_T * uh[k]
    clipped = np.abs(f[k, 0]) >= MU_W * np.abs(f[k, 2]) * (1 - 1e-12)
    t_slip = _sticking_window(u0, v0, M)
    assert not np.any(clipped & (t[k] < t_slip - 3 * DT)), "sticks as long as the analytic solution says"
    n_stick = int(np.argmax(clipped)) if clipped.any() else k.size  # at the limit only near the end, if at all
    assert np.allclose(f[k[:n_stick], 0], law[:n_stick], rtol=0, atol=1e-10 * np.abs(law).max())
    # against the continuous analytic solution, while it sticks: first order in dt
    errs = {}
    for dt in (DT, DT / 2):
        r2, t2, on2 = _wall_sticking(vx, wy, dt) if dt != DT else (rec, t, on)
        sel = on2 & (t2 < t_slip - 3 * DT)
        exact = _sticking_force(t2[sel], u0, M)
        errs[dt] = np.max(np.abs(r2["f"][sel, 0, 0] - exact)) / np.max(np.abs(exact))
    print(
        f"\nwall sticking u0 = {u0:+.3f}: sticks until {t_slip / _normal(M)['tc']:.3f} t_c; first step "
        f"F_t = {f[k[0], 0]:.6f}; max |F_t - analytic| / max |F_t|: {errs[DT]:.2e} at dt = {DT:g}, "
        f"{errs[DT / 2]:.2e} at dt/2 (ratio {errs[DT] / errs[DT / 2]:.3f})"
    )
    assert errs[DT] < 2e-2
    assert errs[DT] / errs[DT / 2] == pytest.approx(2.0, rel=0.05), "converges to the analytic solution at first order"


def test_pair_sticking():
    """Two spheres head-on, spinning: the pair's tangential spring with rotation and projection."""
    v0, vz = 1.0, 0.02
    w1, w2 = 0.2, 0.08  # about y
    t0 = (PRE_STEPS + 0.001) * DT
    gap = v0 * t0
    z0 = vz * t0  # so that the centres line up along x at the touch
    rec = _collide(
        [((-R - gap / 2, 0, -z0), (v0 / 2, 0, vz), (0, w1, 0)), ((R + gap / 2, 0, z0), (-v0 / 2, 0, -vz), (0, w2, 0))],
        80,
    )
    meff = M / 2
    t = np.arange(rec["x"].shape[0]) * DT - (PRE_STEPS + 0.001) * DT
    x = rec["x"]
    d = x[:, 0] - x[:, 1]
    r = np.linalg.norm(d, axis=1)
    on = r < 2 * R
    k = np.flatnonzero(on)
    # relative surface velocity at the contact: v_r - ((R w_1 + R w_2)/r) x d; n = d/r = -x at touch
    u0 = (2 * vz) - R * (w1 + w2)  # along z: (w y) x (-x) = w z
    vh, wh = _half_step(rec, DT)
    vr = vh[:, 0] - vh[:, 1]
    vn = d * (np.einsum("ij,ij->i", vr, d) / r**2)[:, None]
    vtr = vr - vn - np.cross(R * wh[:, 0] + R * wh[:, 1], d) / r[:, None]
    assert vtr[k[0], 2] == pytest.approx(u0, rel=1e-4)  # the line of centres has turned by 4e-6 rad
    # LAMMPS_NOTES's history: s += v_tr dt, then projected on the tangent plane
    s = np.zeros(3)
    law = []
    for n in k:
        s = s + vtr[n] * DT
        s = s - d[n] * np.dot(s, d[n]) / r[n] ** 2
        law.append(-KT * s - meff * GAMMA_T * vtr[n])
    law = np.array(law)
    f1 = rec["f"][k, 0]
    ft = f1 - d[k] * (np.einsum("ij,ij->i", f1, d[k]) / r[k] ** 2)[:, None]  # tangential part of the force on 1
    fn = np.einsum("ij,ij->i", f1, d[k]) / r[k]
    clipped = np.linalg.norm(ft, axis=1) >= MU_P * np.abs(fn) * (1 - 1e-12)
    t_slip = _sticking_window(u0, v0, meff)
    assert not np.any(clipped & (t[k] < t_slip - 3 * DT))
    n_stick = int(np.argmax(clipped)) if clipped.any() else k.size
    assert np.allclose(ft[:n_stick], law[:n_stick], rtol=0, atol=1e-10 * np.abs(law).max())
    # against the continuous solution (the line of centres turns by ~1e-4 rad: negligible)
    sel = t[k] < t_slip - 3 * DT
    exact = _sticking_force(t[k][sel], u0, meff)
    err = np.max(np.abs(ft[sel, 2] - exact)) / np.max(np.abs(exact))
    # torques: tau_i = -R_i (d x f_s)/r, the same on both spheres
    tq_expect = -R * np.cross(d[k], ft) / r[k][:, None]
    print(
        f"\npair sticking u0 = {u0:+.3f}: sticks until {t_slip / _normal(meff)['tc']:.3f} t_c; "
        f"max |F_t - analytic| / max |F_t| = {err:.2e}"
    )
    assert err < 2e-2
    assert np.allclose(rec["tq"][k, 0], tq_expect, rtol=0, atol=1e-10 * np.abs(tq_expect).max())
    assert np.allclose(rec["tq"][k, 1], tq_expect, rtol=0, atol=1e-10 * np.abs(tq_expect).max())
