"""CPU loops of the native engine: ``numba.njit(parallel=True)`` maps over particles and their neighbours.

Arrays in, arrays out; the physics is :mod:`.physics`'s (compiled here with
``njit``). Each particle gathers its own contacts from a full neighbour list
(both partners of a pair hold it, with histories of opposite sign that
evolve identically), so no force is accumulated by two threads and a run is
bitwise reproducible for any number of threads.

Wall slots (per particle, ``wall_slot``): 0 the side walls (``xplane``: the
nearer one acts), then the base: one ``zplane`` at z = 0 (no slit), or the
block pieces left of the slit, the slit, right of it (each a ``block`` region
with ``side out``, below z = 0; ``wall_active`` switches one on and off).
Particle kinds: 0 integrated, 1 frozen (forces zeroed, not moved; partners
see its partner's mass as the effective mass), 2 moved rigidly at its
group's velocity.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

from . import physics

__all__ = ["advance_block", "build_neighbours", "evaluate_forces", "final_kick", "kinetic_energy", "sort_into_cells"]

_jit = numba.njit(cache=True, fastmath=False, error_model="numpy")
pair_contact = _jit(physics.pair_contact)
wall_contact = _jit(physics.wall_contact)
plane_gap = _jit(physics.plane_gap)
block_gap = _jit(physics.block_gap)

MOBILE, FROZEN, MOVING = 0, 1, 2


@_jit
def _minimum_image(dy, period):
    half = 0.5 * period
    if dy > half:
        return dy - period
    if dy < -half:
        return dy + period
    return dy


@numba.njit(cache=True, parallel=True, error_model="numpy")
def evaluate_forces(x, v, omega, radius, mass, kind, nbr, nnbr, hist, whist, wall_geom, wall_active,
                    params, update, record, cforce, ctouch, wforce, wtouch, f, torque):
    """Forces and torques on every particle from its contacts, gravity and the walls (one evaluation).

    ``params`` = (kn, kt, gamma_n, gamma_t, mu_particles, mu_walls, xgamma_t, dt, gravity, period_y).
    ``wall_geom`` (n_walls, 5): slot 0 (lo, hi) of the side planes; slot 1 either a plane (kind 0, lo)
    or blocks (kind 1, xlo, xhi): columns (kind, a, b, zlo, zhi). ``update``: increment histories
    (False: re-evaluate at the present state, as LAMMPS does when a run starts). ``record``: keep each
    contact's force (``cforce``/``ctouch`` per neighbour slot, ``wforce``/``wtouch`` per wall slot).
    """
    kn, kt, gamman, gammat, mup, muw, xgt, dt, grav, period = (params[0], params[1], params[2], params[3],
                                                                 params[4], params[5], params[6], params[7],
                                                                 params[8], params[9])
    n = x.shape[0]
    n_walls = wall_geom.shape[0]
    for i in prange(n):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        radi, mi = radius[i], mass[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for k in range(nnbr[i]):
            j = nbr[i, k]
            dx = xi0 - x[j, 0]
            dy = _minimum_image(xi1 - x[j, 1], period)
            dz = xi2 - x[j, 2]
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            if kind[i] == FROZEN:
                meff = mj
            if kind[j] == FROZEN:
                meff = mi
            touching, pfx, pfy, pfz, t1, t2, t3, s1, s2, s3 = pair_contact(
                dx, dy, dz, v[i, 0] - v[j, 0], v[i, 1] - v[j, 1], v[i, 2] - v[j, 2],
                omega[i, 0], omega[i, 1], omega[i, 2], omega[j, 0], omega[j, 1], omega[j, 2],
                radi, radius[j], meff, hist[i, k, 0], hist[i, k, 1], hist[i, k, 2],
                kn, kt, gamman, gammat, mup, dt, update)
            hist[i, k, 0] = s1
            hist[i, k, 1] = s2
            hist[i, k, 2] = s3
            if touching:
                fx += pfx
                fy += pfy
                fz += pfz
                tx -= radi * t1
                ty -= radi * t2
                tz -= radi * t3
            if record:
                ctouch[i, k] = touching
                cforce[i, k, 0] = pfx
                cforce[i, k, 1] = pfy
                cforce[i, k, 2] = pfz
        fz -= mi * grav
        for w in range(n_walls):
            touching = False
            wx = 0.0
            wy = 0.0
            wz = 0.0
            if wall_active[w]:
                gkind = wall_geom[w, 0]
                if w == 0:
                    dx = plane_gap(xi0, wall_geom[w, 1], wall_geom[w, 2], True, True)
                    touching = dx * dx < radi * radi
                    dy = 0.0
                    dz = 0.0
                    r = abs(dx)
                elif gkind == 0.0:
                    dz = plane_gap(xi2, wall_geom[w, 1], 0.0, True, False)
                    touching = dz * dz < radi * radi
                    dx = 0.0
                    dy = 0.0
                    r = abs(dz)
                else:
                    outside, dx, dy, dz, r = block_gap(xi0, xi1, xi2, wall_geom[w, 1], wall_geom[w, 2],
                                                       wall_geom[w, 3], wall_geom[w, 4])
                    touching = outside and r < radi
            if touching:
                wx, wy, wz, wtx, wty, wtz, h1, h2, h3 = wall_contact(
                    dx, dy, dz, r, v[i, 0], v[i, 1], v[i, 2], omega[i, 0], omega[i, 1], omega[i, 2],
                    radi, mi, whist[i, w, 0], whist[i, w, 1], whist[i, w, 2], kn, kt, gamman, xgt, muw, dt, update)
                whist[i, w, 0] = h1
                whist[i, w, 1] = h2
                whist[i, w, 2] = h3
                fx += wx
                fy += wy
                fz += wz
                tx += wtx
                ty += wty
                tz += wtz
            else:
                whist[i, w, 0] = 0.0
                whist[i, w, 1] = 0.0
                whist[i, w, 2] = 0.0
            if record:
                wtouch[i, w] = touching
                wforce[i, w, 0] = wx
                wforce[i, w, 1] = wy
                wforce[i, w, 2] = wz
        if kind[i] == FROZEN:
            fx = 0.0
            fy = 0.0
            fz = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
        f[i, 0] = fx
        f[i, 1] = fy
        f[i, 2] = fz
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _kick_drift(x, v, omega, f, torque, radius, mass, kind, vhold, x_built, dt, final_first, half_skin_sq):
    """``fix nve/sphere``'s half kick (after the previous step's forces, when ``final_first``), then the
    next step's half kick and drift; held particles: frozen stay, moved ones go at their velocity.
    Returns how many particles moved more than half the skin since the neighbour list was built."""
    dtf = 0.5 * dt
    dtfrotate = dtf / physics.SPHERE_INERTIA
    n = x.shape[0]
    moved = 0
    for i in prange(n):
        if kind[i] == MOBILE:
            dtfm = dtf / mass[i]
            dtirotate = dtfrotate / (radius[i] * radius[i] * mass[i])
            for a in range(3):
                if final_first:
                    v[i, a] += dtfm * f[i, a]
                    omega[i, a] += dtirotate * torque[i, a]
                v[i, a] += dtfm * f[i, a]
                x[i, a] += dt * v[i, a]
                omega[i, a] += dtirotate * torque[i, a]
        elif kind[i] == MOVING:
            for a in range(3):
                v[i, a] = vhold[i, a]
                x[i, a] += dt * vhold[i, a]
        d0 = x[i, 0] - x_built[i, 0]
        d1 = x[i, 1] - x_built[i, 1]
        d2 = x[i, 2] - x_built[i, 2]
        if d0 * d0 + d1 * d1 + d2 * d2 > half_skin_sq:
            moved += 1
    return moved


@numba.njit(cache=True, parallel=True, error_model="numpy")
def final_kick(v, omega, f, torque, radius, mass, kind, dt):
    """The second half kick of the last step: velocities and spins at the full step."""
    dtf = 0.5 * dt
    dtfrotate = dtf / physics.SPHERE_INERTIA
    for i in prange(v.shape[0]):
        if kind[i] == MOBILE:
            dtfm = dtf / mass[i]
            dtirotate = dtfrotate / (radius[i] * radius[i] * mass[i])
            for a in range(3):
                v[i, a] += dtfm * f[i, a]
                omega[i, a] += dtirotate * torque[i, a]


@numba.njit(cache=True, error_model="numpy")
def _steps(x, v, omega, f, torque, radius, mass, kind, vhold, x_built, nbr, nnbr, hist, whist, wall_geom,
           wall_active, params, cforce, ctouch, wforce, wtouch, n_steps, first_has_final, record_last, half_skin_sq):
    dt = params[7]
    for k in range(n_steps):
        moved = _kick_drift(x, v, omega, f, torque, radius, mass, kind, vhold, x_built, dt,
                            first_has_final or k > 0, half_skin_sq)
        if moved:
            return k, True
        record = record_last and k == n_steps - 1
        evaluate_forces(x, v, omega, radius, mass, kind, nbr, nnbr, hist, whist, wall_geom, wall_active, params,
                        True, record, cforce, ctouch, wforce, wtouch, f, torque)
    return n_steps, False


def advance_block(s, n_steps: int, first_has_final: bool, record_last: bool) -> tuple[int, bool]:
    """Up to ``n_steps`` steps without the final half kick of the last one; stops early, before the
    force evaluation, when the neighbour list must be rebuilt. Returns (steps taken, rebuild needed)."""
    k, rebuild = _steps(s.x, s.v, s.omega, s.f, s.torque, s.radius, s.mass, s.kind, s.vhold, s.x_built, s.nbr,
                        s.nnbr, s.hist, s.whist, s.wall_geom, s.wall_active, s.params, s.cforce, s.ctouch,
                        s.wforce, s.wtouch, int(n_steps), bool(first_has_final), bool(record_last),
                        (0.5 * s.skin) ** 2)
    return int(k), bool(rebuild)


@numba.njit(cache=True, parallel=True, error_model="numpy")
def kinetic_energy(v, mass):
    total = 0.0
    for i in prange(v.shape[0]):
        total += 0.5 * mass[i] * (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2])
    return total


@numba.njit(cache=True, error_model="numpy")
def sort_into_cells(x, lo, inv_cell, n_cells, period):
    """Cell of every particle (x, y wrapped, z) on a grid from ``lo`` with ``n_cells`` per axis, and the
    particles in cell order (a counting sort: stable, so deterministic). Returns (order, cell_start)."""
    n = x.shape[0]
    nx, ny, nz = n_cells[0], n_cells[1], n_cells[2]
    cell = np.empty(n, np.int64)
    for i in range(n):
        y = x[i, 1] - period * np.floor(x[i, 1] / period)
        cx = min(max(int((x[i, 0] - lo[0]) * inv_cell[0]), 0), nx - 1)
        cy = min(max(int(y * inv_cell[1]), 0), ny - 1)
        cz = min(max(int((x[i, 2] - lo[2]) * inv_cell[2]), 0), nz - 1)
        cell[i] = (cz * ny + cy) * nx + cx
    n_total = nx * ny * nz
    start = np.zeros(n_total + 1, np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(n_total):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return order, start


@numba.njit(cache=True, parallel=True, error_model="numpy")
def build_neighbours(x, radius, ids, lo, inv_cell, n_cells, period, skin, cap,
                     old_row, old_nbr, old_nnbr, old_hist, old_ids, cell_start, nbr, nnbr, hist):
    """Full neighbour lists (every partner closer than R_i + R_j + skin), in a fixed order, with each
    pair's history carried over from the old lists by partner id (``old_row[i]`` is particle i's row in
    them, -1 for a new particle). Particles must be in cell order (:func:`sort_into_cells`). Returns
    the largest number of neighbours found (above ``cap``: the lists overflowed, build again larger)."""
    n = x.shape[0]
    nx, ny, nz = n_cells[0], n_cells[1], n_cells[2]
    dys = np.array([-1, 0, 1]) if ny >= 3 else np.array([0])
    most = 0
    for i in prange(n):
        y = x[i, 1] - period * np.floor(x[i, 1] / period)
        cx = min(max(int((x[i, 0] - lo[0]) * inv_cell[0]), 0), nx - 1)
        cy = min(max(int(y * inv_cell[1]), 0), ny - 1)
        cz = min(max(int((x[i, 2] - lo[2]) * inv_cell[2]), 0), nz - 1)
        count = 0
        for oz in range(-1, 2):
            z = cz + oz
            if z < 0 or z >= nz:
                continue
            for oy in dys:
                yy = (cy + oy) % ny
                for ox in range(-1, 2):
                    xx = cx + ox
                    if xx < 0 or xx >= nx:
                        continue
                    c = (z * ny + yy) * nx + xx
                    for j in range(cell_start[c], cell_start[c + 1]):
                        if j == i:
                            continue
                        dx = x[i, 0] - x[j, 0]
                        dy = _minimum_image(x[i, 1] - x[j, 1], period)
                        dz = x[i, 2] - x[j, 2]
                        cut = radius[i] + radius[j] + skin
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if count < cap:
                                nbr[i, count] = j
                                hist[i, count, 0] = 0.0
                                hist[i, count, 1] = 0.0
                                hist[i, count, 2] = 0.0
                                p = old_row[i]
                                if p >= 0:
                                    for k in range(old_nnbr[p]):
                                        if old_ids[old_nbr[p, k]] == ids[j]:
                                            hist[i, count, 0] = old_hist[p, k, 0]
                                            hist[i, count, 1] = old_hist[p, k, 1]
                                            hist[i, count, 2] = old_hist[p, k, 2]
                                            break
                            count += 1
        nnbr[i] = min(count, cap)
        most = max(most, count)
    return most
