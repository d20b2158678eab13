"""Demo tall-silo drainage with LAMMPS: particle-steps per second and bytes per particle per frame, 1 and 2 MPI ranks.

Fills the demo tall silo once (or takes --packing), then drains it from that
same packing for --flow-time tau on 1 rank (in process) and on 2 ranks
(mpiexec), and prints for each: wall time, particle-steps per second over
the whole drainage run (snapshots and their writing included) and the run
file's bytes per particle per frame.

    python benchmarks/bench_lammps_drain.py [--packing FILE] [--flow-time 4] [--workdir DIR] [--baseline-src DIR]

``--baseline-src DIR``: also run the same drainage with the granel package
found in DIR (e.g. a ``git worktree`` of an earlier commit), interleaved
with this checkout's runs, and print the ratio of particle-steps per second.
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import granel
from granel.simulation.engines import make_engine
from granel.model.scenario import preset
from granel.simulation.driver import simulate


def drain(packing, out, np_ranks, flow_time, src=None):
    cmd = [sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", "demo", "--packing", str(packing),
           "--until", str(flow_time), "--out", str(out), "--overwrite", "--quiet", "--np", str(np_ranks)]
    t0 = time.perf_counter()
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    with granel.load(out) as run:
        steps = run.metadata["scenario"]["output"]["snapshot_interval"] / run.metadata["scenario"]["material"]["dt"]
        counts = [len(f) for f in run]
        particle_steps = sum(counts[:-1]) * steps  # each interval is run with the particles present at its start
        rows = sum(counts)
    size = out.stat().st_size
    return wall, particle_steps / wall, size / rows, counts


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packing", type=Path, help="settled demo tall-silo packing (RUN.h5.packing); default: fill one")
    ap.add_argument("--flow-time", type=float, default=4.0)
    ap.add_argument("--workdir", type=Path, default=Path("bench-out"))
    ap.add_argument("--baseline-src", type=Path, help="folder holding an earlier granel package to compare with")
    args = ap.parse_args()
    args.workdir.mkdir(exist_ok=True)
    scenario = preset("tall-silo", "demo")
    print(f"scenario {scenario.name}: {scenario.geometry.n_particles} particles, width {scenario.geometry.width} d, "
          f"slit {scenario.geometry.orifice_width} d")
    packing = args.packing
    if packing is None:
        fill_out = args.workdir / "fill.h5"
        t0 = time.perf_counter()
        summary = simulate(scenario, make_engine("lammps"), fill_out, until=0.0, overwrite=True)
        print(f"fill (1 rank): {summary.fill}; {time.perf_counter() - t0:.0f} s")
        packing = fill_out.with_name(fill_out.name + ".packing")
    for ranks in (1, 2):
        wall, rate, bpp, counts = drain(packing, args.workdir / f"drain-np{ranks}.h5", ranks, args.flow_time)
        print(f"{ranks} rank(s): drainage {args.flow_time:g} tau in {wall:.1f} s, {rate:.3g} particle-steps/s, "
              f"{bpp:.1f} bytes per particle per frame; particles {counts[0]} -> {counts[-1]}", flush=True)
        if args.baseline_src is not None:
            bwall, brate, bbpp, bcounts = drain(packing, args.workdir / f"base-np{ranks}.h5", ranks, args.flow_time,
                                                src=args.baseline_src.resolve())
            print(f"{ranks} rank(s), baseline {args.baseline_src}: {bwall:.1f} s, {brate:.3g} particle-steps/s, "
                  f"{bbpp:.1f} bytes per particle per frame; particles {bcounts[0]} -> {bcounts[-1]}; "
                  f"this checkout / baseline = {rate / brate:.3f}", flush=True)


if __name__ == "__main__":
    main()
