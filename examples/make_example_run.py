"""Make granel's bundled example run: a small "pushing" flow simulated with LAMMPS.

A reduced version of the study's third flow (PHYSICS.md, "The three flows"):
a quasi-3D container 10d wide (walls at x = -5d and +5d), periodic in
y with period 8d, a flat base at z = 0, filled with about 2,000 spheres.
Every particle with its centre below z = 7.5d is frozen; the frozen ones with
x > 0 then move upward at 0.2 d/tau, shearing the packing above the line
x = 0. Snapshots every 0.2 tau from t = 0 (when the pushing starts) to
t = 2 tau are written to a granel run file.

Contact model exactly PHYSICS.md's (gran/hooke/history, k_n = 2e5,
k_t = 2/7 k_n, gamma_n = gamma_t = 50, mu = 0.5, dt = 1e-4; walls with the
`granular` form of fix wall/gran). Filling: a loose random gas (never a
lattice) settles under gravity with friction switched off (particles and
walls), which packs near the study's phi = 0.635; friction 0.5 is then
restored and the packing settles again before the pushing starts.

    python examples/make_example_run.py [--out granel/data/example-push.h5] [--seed 3]

Takes a few minutes on one core. Needs the LAMMPS extra (pip install -e .[lammps]).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

import granel
from granel.engines.lammps_frame import define_contact_computes, frame_from_lammps, new_lammps

KN = 2.0e5
KT = 2.0 / 7.0 * KN
GAMMA = 50.0
MU = 0.5
DT = 1.0e-4
DENSITY = 6.0 / math.pi
STEPS_PER_FRAME = 2000  # 0.2 tau
FROZEN_BELOW = 7.5
PUSH_SPEED = 0.2


def wall_fix(name, mu, plane):
    return (
        f"fix {name} all wall/gran granular hooke {KN!r} {GAMMA!r} tangential linear_history {KT!r} 1.0 {mu!r} "
        f"damping mass_velocity {plane} contacts"
    )


def set_friction(lmp, mu, half):
    """(Re)define the particle and wall contact laws with friction coefficient mu."""
    lmp.command(f"pair_style gran/hooke/history {KN!r} {KT!r} {GAMMA!r} {GAMMA!r} {mu!r} 1")
    lmp.command("pair_coeff * *")
    for fid in ("walls", "base"):
        if lmp.has_id("fix", fid):
            lmp.command(f"unfix {fid}")
    lmp.command(wall_fix("walls", mu, f"xplane {-half!r} {half!r}"))
    lmp.command(wall_fix("base", mu, "zplane 0.0 NULL"))


def kinetic_energy_per_particle(lmp):
    n = lmp.extract_global("nlocal")
    v = lmp.numpy.extract_atom("v")[:n]
    m = lmp.numpy.extract_atom("rmass")[:n]
    return float(0.5 * np.sum(m * np.einsum("ij,ij->i", v, v)) / n)


def settle(lmp, ke_tol, max_steps, label):
    steps = 0
    t0 = time.perf_counter()
    while True:
        lmp.command("run 5000")
        steps += 5000
        ke = kinetic_energy_per_particle(lmp)
        print(f"  {label}: t = {steps * DT:6.1f} tau, KE per particle {ke:.2e} m g d, {time.perf_counter() - t0:.0f} s", flush=True)
        if ke < ke_tol or steps >= max_steps:
            return steps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "granel" / "data" / "example-push.h5")
    ap.add_argument("--width", type=float, default=10.0)
    ap.add_argument("--height", type=float, default=20.0, help="approximate height of the settled packing, d")
    ap.add_argument("--frames", type=int, default=11, help="snapshots, every 0.2 tau from t = 0")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args()

    depth = 8.0
    half = args.width / 2
    n = int(round(0.635 * args.width * depth * args.height / (math.pi / 6)))
    fill_top = 2.6 * args.height + 1.0
    lmp = new_lammps()
    lmp.commands_list(
        [
            "units lj",
            "atom_style sphere",
            "boundary f p fm",
            "newton on",
            "comm_modify vel yes",
            f"region box block {-half!r} {half!r} 0 {depth!r} 0 {fill_top + 2!r} units box",
            "create_box 1 box",
            f"region fill block {-half + 0.501!r} {half - 0.501!r} 0 {depth!r} 0.501 {fill_top!r} units box",
            f"create_atoms 1 random {n} {args.seed} fill overlap 1.0 maxtry 1000",
            "set type 1 diameter 1.0",
            f"set type 1 density {DENSITY!r}",
            "velocity all set 0 0 0",
            "neighbor 0.2 bin",
            "neigh_modify delay 0 every 1 check yes",
            f"timestep {DT!r}",
            "fix integrate all nve/sphere",
            "fix gravity all gravity 1.0 vector 0 0 -1",
            "thermo 0",
        ]
    )
    if lmp.get_natoms() != n:
        raise SystemExit(f"create_atoms placed {lmp.get_natoms()} of {n} particles")
    print(f"{n} particles in a {args.width} x {depth} container; settling without friction", flush=True)
    set_friction(lmp, 0.0, half)
    settle(lmp, 1e-6, 400_000, "frictionless")
    lmp.command("velocity all set 0 0 0")
    print("friction 0.5 restored", flush=True)
    set_friction(lmp, MU, half)
    settle(lmp, 1e-7, 100_000, "friction 0.5")
    lmp.command("velocity all set 0 0 0")
    lmp.command("set group all omega 0 0 0")

    # the pushing flow: freeze z < 7.5; the frozen particles with x > 0 move up
    lmp.commands_list(
        [
            f"region low block INF INF INF INF INF {FROZEN_BELOW!r} units box",
            "region right block 0 INF INF INF INF INF units box",
            "group low region low",
            "group right region right",
            "group pusher intersect low right",
            "group frozen subtract low pusher",
            "group mobile subtract all low",
            "unfix integrate",
            "fix integrate mobile nve/sphere",
            "fix freeze frozen freeze",  # after gravity and walls: frozen atoms keep zero force
            f"fix push pusher move linear 0 0 {PUSH_SPEED!r}",
        ]
    )
    define_contact_computes(lmp, "gpair")
    metadata = {
        "scenario": "example-push",
        "description": "reduced wide-silo pushing flow: freeze z < 7.5 d, frozen particles with x > 0 move up at 0.2 d/tau",
        "engine": "LAMMPS 22 Jul 2025 (PyPI wheel 2025.7.22.4.0), in process",
        "made_by": "examples/make_example_run.py",
        "seed": args.seed,
        "width": args.width,
        "depth": depth,
        "n_particles": n,
        "contact_model": {"kn": KN, "kt": KT, "gamma_n": GAMMA, "gamma_t": GAMMA, "mu_particles": MU, "mu_walls": MU, "dt": DT},
        "frozen_below": FROZEN_BELOW,
        "push_speed": PUSH_SPEED,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    lmp.command("run 0")
    with granel.RunWriter(args.out, metadata=metadata, overwrite=args.overwrite) as writer:
        for k in range(args.frames):
            if k:
                lmp.command(f"run {STEPS_PER_FRAME}")
            frame = frame_from_lammps(lmp, time=k * STEPS_PER_FRAME * DT, pair_compute="gpair", wall_fixes=("walls", "base"))
            writer.append(frame)
            print(f"  frame {k}: t = {frame.time:.1f} tau, {len(frame.contacts)} contacts", flush=True)
    grid = granel.CellGrid.for_box(frame.box)
    first = granel.load(args.out)[0]
    ds = granel.measure(first, grid)
    bulk = ds.phi.isel(x=slice(1, -1), z=slice(1, int(args.height / 2.5) - 1))
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.1f} MB); bulk phi at t = 0: {float(bulk.mean()):.3f}")
    lmp.close()


if __name__ == "__main__":
    main()
