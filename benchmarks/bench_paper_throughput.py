"""Throughput at the study's full size (the paper tall silo, 55,000 particles): granel's driver against a
plain LAMMPS run of the same input on the same packing, and the ETA of ``granel reproduce --size paper``.

A full fill (pouring 55,000 particles at 123 per tau) takes many hours here, so the packing is made in
seconds instead: a simple-cubic lattice of touching particles filling the container to 138 d, jittered,
which collapses under gravity as soon as it runs. That collapse is a dense, fast flow; both runs start
from the same saved packing and simulate the same ``--flow-time`` tau of it, with the slit open:

* granel: ``granel run tall-silo --size paper --packing P --until T --np N`` (snapshots with contacts
  every 0.2 tau written to the run file, deletion below the base, progress, checkpoints);
* plain LAMMPS: the same LAMMPS input granel builds (``LammpsEngine.restore`` of the packing, the slit
  opened), advanced as a LAMMPS input loop would be: ``run`` 0.2 tau, delete the particles that fell
  out, again; no snapshot, no output, no contacts extracted.

    python benchmarks/bench_paper_throughput.py [--np 2] [--flow-time 2] [--workdir bench-paper]

and ``granel run`` with each of ``--engines`` (default lammps on ``--np`` ranks, then native on ``--np``
threads) on the same packing. Prints particle-steps per second of each, their ratios, and the ETA of every
stage of the paper reproduction from the measured rate.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HEIGHT = 138.0  #: lattice height (d): 50 x 8 particles per layer, 137.5 layers


def make_packing(path: Path) -> None:
    """(Under mpiexec) the jittered lattice packing of the paper tall silo, saved as a granel packing."""
    from granel.simulation.engines import make_engine
    from granel.model.scenario import preset
    from granel.simulation.fill import BOX_BOTTOM

    s = preset("tall-silo", "paper")
    engine = make_engine("lammps")
    container, law = s.container(), s.contact_law()
    engine.build(container, law, dt=s.material.dt, gravity=1.0, bottom=BOX_BOTTOM, top=s.geometry.fill_top + 5.0)
    n = s.geometry.n_particles
    lmp = engine.lmp
    half = s.geometry.width / 2
    lmp.commands_list([
        "lattice sc 1.0 origin 0.5 0.5 0.5",
        f"region bench_lattice block {-half} {half} 0 {s.geometry.depth} 0 {HEIGHT} units box",
        "create_atoms 1 region bench_lattice",
    ])
    made = engine.n_particles()
    if made > n:  # the top layer only partly: delete the highest ids
        lmp.command(f"group bench_extra id {n + 1}:{made}")
        lmp.command("delete_atoms group bench_extra")
    engine._give_properties(1, n, s.material.diameter, s.material.density, (0.0, 0.0, 0.0))
    lmp.command("displace_atoms all random 0.02 0.0 0.02 12345 units box")
    lmp.command("run 0 post no")
    engine.save(path)
    frame = engine.snapshot(0.0, contacts=False)
    if engine.is_root:  # the same positions for the other engines' packings (native_packing)
        np.save(path.with_suffix(".positions.npy"), frame.x[np.argsort(frame.ids)])
        print(f"packing: {engine.n_particles()} particles on a lattice to z = {HEIGHT} d", flush=True)
    engine.close()


def native_packing(lammps_packing: Path, path: Path) -> None:
    """The native engine's packing of the same particles at the same positions as the LAMMPS one."""
    from granel.model.scenario import preset
    from granel.simulation.engines import make_engine
    from granel.simulation.fill import BOX_BOTTOM

    s = preset("tall-silo", "paper")
    x = np.load(lammps_packing.with_suffix(".positions.npy"))
    engine = make_engine("native")
    engine.build(s.container(), s.contact_law(), dt=s.material.dt, gravity=1.0, bottom=BOX_BOTTOM,
                 top=s.geometry.fill_top + 5.0)
    zeros = np.zeros_like(x)
    engine.insert(x, zeros, zeros, diameter=s.material.diameter, density=s.material.density)
    engine.save(path)
    engine.close()


def plain_lammps(packing: Path, flow_time: float) -> None:
    """(Under mpiexec) the same input, from the same packing, advanced in one run command."""
    from granel.simulation.engines import make_engine
    from granel.model.scenario import preset

    s = preset("tall-silo", "paper")
    engine = make_engine("lammps")
    engine.restore(packing, s.container(), s.contact_law(), dt=s.material.dt, gravity=1.0, state=None)
    engine.remove_part("slit")
    from granel.model.flows import BELOW_BASE

    chunk = int(round(s.output.snapshot_interval / s.material.dt))
    n_chunks = int(round(flow_time / s.output.snapshot_interval))
    n0 = engine.n_particles()
    particle_steps = 0
    t0 = time.perf_counter()
    for _ in range(n_chunks):  # as a LAMMPS input loop would: run, delete what fell out, run again
        particle_steps += engine.n_particles() * chunk
        engine.advance(chunk)
        engine.delete_below(-BELOW_BASE)
    wall = time.perf_counter() - t0
    n1 = engine.n_particles()
    if engine.is_root:
        print(json.dumps({"wall": wall, "particle_steps": particle_steps, "n0": n0, "n1": n1}), flush=True)
    engine.close()


def mpi(np_ranks: int, *args) -> subprocess.CompletedProcess:
    from granel.simulation.engines.mpi import mpiexec_path

    cmd = [mpiexec_path(), "-n", str(np_ranks), sys.executable, __file__, *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--flow-time", type=float, default=2.0)
    ap.add_argument("--workdir", type=Path, default=Path("bench-paper"))
    ap.add_argument("--engines", default="lammps,native",
                    help="engines granel runs on the packing, one after the other (native: --np threads)")
    ap.add_argument("--worker", choices=("packing", "plain"), help=argparse.SUPPRESS)
    ap.add_argument("--packing", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker == "packing":
        return make_packing(args.packing)
    if args.worker == "plain":
        return plain_lammps(args.packing, args.flow_time)

    import granel
    from granel.study.plans import PLANS, estimate_seconds

    args.workdir.mkdir(exist_ok=True)
    packing = (args.workdir / "lattice.packing").resolve()
    t0 = time.perf_counter()
    print(mpi(args.np, "--worker", "packing", "--packing", str(packing)).stdout.strip(),
          f"({time.perf_counter() - t0:.0f} s)")

    result = mpi(args.np, "--worker", "plain", "--packing", str(packing), "--flow-time", str(args.flow_time))
    plain = json.loads(result.stdout.strip().splitlines()[-1])
    plain_rate = plain["particle_steps"] / plain["wall"]
    print(f"plain LAMMPS, {args.np} ranks: {args.flow_time:g} tau in {plain['wall']:.0f} s, "
          f"{plain_rate:.3g} particle-steps/s ({plain['n0']} to {plain['n1']} particles)")

    rates = {}
    for engine in args.engines.split(","):
        workers = ["--np", str(args.np)] if engine == "lammps" else ["--engine", engine, "--threads", str(args.np)]
        out = args.workdir / f"granel-{engine}.h5"
        start = packing
        if engine == "native":
            start = args.workdir / "lattice-native.packing"
            native_packing(packing, start)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", "paper", "--packing",
                        str(start), "--until", str(args.flow_time), "--out", str(out), "--overwrite", "--quiet",
                        *workers], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        with granel.load(out) as run:
            counts = run.particle_counts
            steps = 0.2 / 1e-4
            particle_steps = float(sum(counts[:-1])) * steps
        rates[engine] = rate = particle_steps / wall
        what = f"{args.np} ranks" if engine == "lammps" else f"{engine}, {args.np} threads"
        print(f"granel run, {what}: {args.flow_time:g} tau in {wall:.0f} s (start-up and the run file "
              f"included), {rate:.3g} particle-steps/s ({counts[0]} to {counts[-1]} particles, "
              f"{out.stat().st_size / 1e6:.0f} MB)")
        print(f"  ratio to plain LAMMPS: {rate / plain_rate:.2f}"
              + (f"; to granel run with LAMMPS: {rate / rates['lammps']:.2f}" if "lammps" in rates and engine != "lammps"
                 else ""))
    rate = rates.get("lammps", next(iter(rates.values())))
    per_rank = rate / args.np ** 0.9
    eta = estimate_seconds(PLANS["paper"], args.np)
    print(f"ETA of granel reproduce --size paper --np {args.np} (from granel.study.plans.estimate_seconds, "
          "its rates measured on the quick size):")
    for name, seconds in eta.items():
        print(f"  {name}: {seconds / 3600:.1f} h")
    print(f"  total simulation: {sum(eta.values()) / 3600:.1f} h; the flow rate measured here at full size is "
          f"{per_rank:.3g} particle-steps/s per rank against the estimate's "
          f"{__import__('granel.study.plans', fromlist=['x']).RATE_PER_RANK_FLOW:.3g}")


if __name__ == "__main__":
    main()
