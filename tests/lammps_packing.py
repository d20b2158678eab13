"""Test helper: a small packing settled under gravity by LAMMPS, in-process.

The contact model is exactly docs/physics.md's (the paper's): Hookean spheres,
k_n = 2e5, k_t = 2/7 k_n, gamma_n = gamma_t = 50, mu = 0.5 between particles
and with the walls, dt = 1e-4, fix nve/sphere, d = m = g = 1 (units lj,
density 6/pi).  The LAMMPS input comes from :mod:`granel.simulation.engines.lammps_input`, the
same place the engine takes it from (walls of the ``granular`` form,
docs/lammps.md).

Protocol: particles are placed at random (``create_atoms random`` with no
overlaps, never a lattice) in a loose gas filling the container up to about
twice the final height, and fall under gravity.  Once the kinetic energy per
particle is below ``quench_ke``, every velocity and spin is set to zero (a
quench) and the run goes on with the same model, in chunks, until the kinetic
energy per particle is below ``ke_tol`` (units m g d) *and* LAMMPS's net
force on every particle is below ``f_tol`` m g; if that has not happened
``requench`` chunks after a quench, it quenches again.

Why both criteria and the quench:

* a sphere rolling on the flat base without slipping feels no dissipation in
  this contact model (no rolling resistance), nor does one spinning about
  the vertical; such base-layer rattlers keep the kinetic energy per particle
  near 2e-8 long after the packing has jammed;
* kinetic energy alone is a poor test of equilibrium: slow, weakly damped
  elastic modes of the whole pile (the contact damping is proportional to
  the relative velocity, so it damps low frequencies least) pass through
  turning points where the kinetic energy is tiny and the force residuals
  largest; a snapshot taken at KE = 6e-9 had per-particle residuals of
  2% of m g and a net horizontal wall force of 0.3 m g.

Zeroing the velocities of an almost static packing leaves every contact (and
its shear history) as it was; the runs after it relax what is left under the
unchanged model.  The settled state is a static equilibrium of exactly this
contact model.  Runs in chunks: each LAMMPS ``run`` starts with a force
evaluation that skips the history increment (docs/lammps.md), harmless here.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from granel.model.geometry import Block, SlitSilo
from granel.model.contact_law import HookeanHistory
from granel.simulation.engines.lammps_extract import define_contact_computes, frame_from_lammps
from granel.simulation.engines.lammps_input import box_commands, block_region, pair_commands, particle_commands, wall_commands
from granel.simulation.engines.lammps_library import new_lammps

LAW = HookeanHistory()  # the study's: k_n = 2e5, k_t = 2/7 k_n, gamma_n = gamma_t = 50, mu = 0.5
KN, KT, GAMMA_N, GAMMA_T, MU_P, MU_W = LAW.kn, LAW.kt, LAW.gamma_n, LAW.gamma_t, LAW.mu_particles, LAW.mu_walls
DT = 1.0e-4
GRAVITY = 1.0
DENSITY = 6.0 / math.pi  # m = 1 for d = 1

WALL_FIXES = ("walls", "base")


def _kinetic_energy_per_particle(lmp, n: int) -> float:
    v = lmp.numpy.extract_atom("v")[:n]
    w = lmp.numpy.extract_atom("omega")[:n]
    m = lmp.numpy.extract_atom("rmass")[:n]
    r = lmp.numpy.extract_atom("radius")[:n]
    trans = 0.5 * np.sum(m * np.einsum("ij,ij->i", v, v))
    rot = 0.5 * np.sum(0.4 * m * r**2 * np.einsum("ij,ij->i", w, w))
    return float((trans + rot) / n)


def settled_packing(
    n: int = 600,
    width: float = 10.0,
    depth: float = 8.0,
    seed: int = 1,
    fill_height: float | None = None,
    ke_tol: float = 1e-8,
    f_tol: float = 1e-4,
    quench_ke: float = 1e-5,
    chunk: int = 2000,
    requench: int = 10,
    max_steps: int = 600_000,
):
    """Settle ``n`` spheres of diameter 1 under gravity in a box periodic in y.

    Walls at x = -width/2 and +width/2 and a base at z = 0; period ``depth``
    in y.  Returns ``(frame, info)``: ``frame`` from
    :func:`granel.simulation.engines.lammps_extract.frame_from_lammps`; ``info`` holds
    ``f`` (LAMMPS's per-atom total force, rows as in the frame, copied at the
    same instant), ``gravity`` (g), ``g_vec``, ``steps``, ``seed``, ``n``,
    ``ke_per_particle``, ``max_net_force`` (max |f| at the end, m g),
    ``quenches``, ``ke_history`` ((step, KE per particle, max |f|) after each
    chunk), ``wall_fixes``, ``walls`` (wall positions), ``wall_seconds`` and
    the model parameters.  About 25-40 s on one core for the defaults.
    """
    if fill_height is None:
        # loose gas: the final packing (phi ~ 0.6) is about n V_p / (0.6 W D)
        fill_height = 2.0 * n * (math.pi / 6.0) / (0.6 * width * depth) + 1.0
    zbox = 2.5 * math.ceil((fill_height + 1.0) / 2.5)  # a whole number of 2.5d cells
    half = 0.5 * width
    eps = 1e-3
    t0 = _time.perf_counter()
    lmp = new_lammps()
    try:
        container = SlitSilo(width, depth)  # side walls and a flat base, periodic in y
        fill = Block((-half + 0.5 + eps, 0.0, 0.5 + eps), (half - 0.5 - eps, depth, fill_height))
        lmp.commands_list(
            box_commands(container, 0.0, zbox)
            + [block_region("fill", fill), f"create_atoms 1 random {n} {seed} fill overlap 1.0 maxtry 1000"]
            + particle_commands("all", 1.0, DENSITY)
            + ["velocity all set 0 0 0"]
            + pair_commands(LAW)
            + ["neighbor 0.2 bin", "neigh_modify delay 0 every 1 check yes", f"timestep {DT!r}",
               "fix integrate all nve/sphere", f"fix gravity all gravity {GRAVITY!r} vector 0 0 -1"]
            + wall_commands(container, LAW)
            + ["thermo 0"]
        )
        define_contact_computes(lmp, "gpair")
        natoms = lmp.get_natoms()
        if natoms != n:
            raise RuntimeError(f"create_atoms placed {natoms} of {n} particles; raise fill_height")

        steps = 0
        ke = fmax = math.inf
        history = []
        quenches = 0
        since_quench = None  # chunks run since the last quench; None before the first
        while True:
            if steps >= max_steps:
                raise RuntimeError(
                    f"packing not settled after {steps} steps: KE per particle {ke:.3g}, max |f| {fmax:.3g} m g"
                )
            lmp.command(f"run {chunk}")
            steps += chunk
            ke = _kinetic_energy_per_particle(lmp, n)
            fmax = float(np.max(np.linalg.norm(lmp.numpy.extract_atom("f")[:n], axis=1)))
            history.append((steps, ke, fmax))
            if since_quench is not None:
                since_quench += 1
                if ke < ke_tol and fmax < f_tol:
                    break
            if (since_quench is None and ke < quench_ke) or (since_quench is not None and since_quench >= requench):
                lmp.command("velocity all set 0.0 0.0 0.0")
                lmp.command("set group all omega 0.0 0.0 0.0")
                quenches += 1
                since_quench = 0

        frame = frame_from_lammps(lmp, pair_compute="gpair", wall_fixes=WALL_FIXES)
        nloc = lmp.extract_global("nlocal")
        f = np.array(lmp.numpy.extract_atom("f")[:nloc], copy=True)
        torque = np.array(lmp.numpy.extract_atom("torque")[:nloc], copy=True)
        ids = np.array(lmp.numpy.extract_atom("id")[:nloc], dtype=np.int64)
        if not np.array_equal(ids, frame.ids):
            raise RuntimeError("atom order changed between the frame and the force copy")
        info = {
            "f": f,
            "torque": torque,
            "gravity": GRAVITY,
            "g_vec": np.array([0.0, 0.0, -GRAVITY]),
            "steps": steps,
            "seed": seed,
            "n": n,
            "ke_per_particle": ke,
            "max_net_force": fmax,
            "quenches": quenches,
            "ke_history": history,
            "wall_fixes": WALL_FIXES,
            "walls": {"x": (-half, half), "z": 0.0},
            "depth": depth,
            "wall_seconds": _time.perf_counter() - t0,
            "params": {"kn": KN, "kt": KT, "gamma_n": GAMMA_N, "gamma_t": GAMMA_T, "mu_p": MU_P, "mu_w": MU_W, "dt": DT},
            "lammps_version": lmp.version(),
        }
    finally:
        lmp.close()
    return frame, info


if __name__ == "__main__":  # quick look: python tests/lammps_packing.py
    fr, inf = settled_packing()
    print(fr)
    print({k: inf[k] for k in ("steps", "ke_per_particle", "wall_seconds")})
