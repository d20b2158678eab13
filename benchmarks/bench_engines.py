"""Every available engine drains the same settled packing for the same simulated time: particle-steps/s and ratios.

The packing is the first frame of a run file (default: the bundled example's settled 1,940-particle
packing, 10d wide), put into a tall silo of its width with the 6d slit; each engine gets it as its own
packing file (built from the same positions, at rest, no contact history) and drains it with
``granel run --packing`` for ``--flow-time`` tau, snapshots every 0.2 tau written as usual. The rate is
the one ``granel run`` prints for the flow (snapshots, deletion and writing included, start-up and
compilation excluded). Engines, side by side in one process:

* ``lammps`` on ``--np`` MPI ranks (default 2; the LAMMPS wheel);
* ``native`` on ``--threads`` CPU threads (default: all cores), and ``--device cuda`` where a GPU is.

Also printed: the native engine's memory per particle (its state arrays, neighbour lists included).

    python benchmarks/bench_engines.py [--frame RUN.h5] [--flow-time 4] [--np 2] [--threads N] [--cuda]

``--whole SIZE`` times whole runs instead: ``granel run tall-silo --size SIZE --until T`` (the fill, its
settling and ``--flow-time`` tau of flow, the same scenario and seed) on each engine, one after the
other, warm (each engine's compiled code cached by a first short run); printed: the wall time of each,
the fill's simulated time and the ratio of wall times.

    python benchmarks/bench_engines.py --whole demo --flow-time 3
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from importlib.resources import files
from pathlib import Path

import numpy as np

import granel
from granel.simulation.engines import make_engine
from granel.errors import GranelError
from granel.model.scenario import preset


def scenario_for(frame, flow_time):
    width = float(frame.box.hi[0] - frame.box.lo[0])
    return preset("tall-silo", "demo").replace(geometry__width=width, geometry__n_particles=len(frame),
                                               protocol__flow_time=flow_time)


def packing_for(engine_name, options, frame, scenario, path):
    """The frame's positions, at rest, as ``engine_name``'s own packing file."""
    engine = make_engine(engine_name, **options)
    m = scenario.material
    engine.build(scenario.container(), scenario.contact_law(), dt=m.dt, bottom=-10.0,
                 top=scenario.geometry.fill_top + 2.0)
    zeros = np.zeros_like(frame.x)
    engine.insert(frame.x, zeros, zeros, diameter=m.diameter, density=m.density)
    engine.refresh()
    engine.save(path)
    memory = native_bytes(engine) if engine_name == "native" else None
    engine.close()
    return memory


def native_bytes(engine):
    s = engine.s
    total = sum(v.nbytes for v in vars(s).values() if isinstance(v, np.ndarray))
    return total / s.n


def drain(scenario_file, packing, out, engine_args):
    cmd = [sys.executable, "-m", "granel.cli", "run", str(scenario_file), "--packing", str(packing), "--out", str(out),
           "--overwrite", "--quiet", *engine_args]
    t0 = time.perf_counter()
    result = subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    match = re.search(r"([0-9.e+]+) particle-steps/s in the flow", result.stdout)
    with granel.load(out) as run:
        counts = run.particle_counts
    return float(match.group(1)), wall, int(counts[0]), int(counts[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", type=Path, default=None, help="run file whose first frame is the packing")
    ap.add_argument("--flow-time", type=float, default=4.0)
    ap.add_argument("--np", type=int, default=2, help="MPI ranks for LAMMPS")
    ap.add_argument("--threads", type=int, default=os.cpu_count(), help="CPU threads for the native engine")
    ap.add_argument("--cuda", action="store_true", help="also the native engine on the GPU")
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--whole", choices=("demo", "quick"), help="time whole runs (fill and flow) of this size")
    args = ap.parse_args()
    if args.whole:
        return whole_runs(args)
    source = args.frame or files("granel") / "data/example-push.h5"
    with granel.load(source) as run:
        frame = run[0]
    scenario = scenario_for(frame, args.flow_time)
    work = args.workdir or Path(tempfile.mkdtemp(prefix="granel-bench-engines-"))
    work.mkdir(parents=True, exist_ok=True)
    toml = scenario.save(work / "scenario.toml")
    print(f"packing: {len(frame)} particles from {source}, silo {scenario.geometry.width:g} d wide, "
          f"slit {scenario.geometry.orifice_width:g} d; drained {args.flow_time:g} tau; cores here {os.cpu_count()}")
    runs = [("lammps", {}, ["--engine", "lammps", "--np", str(args.np)], f"lammps, {args.np} MPI ranks"),
            ("native", {"threads": args.threads}, ["--engine", "native", "--threads", str(args.threads)],
             f"native cpu, {args.threads} threads")]
    if args.cuda:
        runs.append(("native", {"device": "cuda"}, ["--engine", "native", "--device", "cuda"], "native cuda"))
    rates = {}
    for name, options, engine_args, label in runs:
        packing = work / f"{label.split(',')[0].replace(' ', '-')}.packing"
        try:
            memory = packing_for(name, options, frame, scenario, packing)
        except GranelError as exc:
            print(f"{label}: not available here ({exc})")
            continue
        rate, wall, n0, n1 = drain(toml, packing, work / f"{label.split(',')[0].replace(' ', '-')}.h5", engine_args)
        rates[label] = rate
        extra = f"; state {memory:.0f} bytes per particle" if memory is not None else ""
        print(f"{label}: {rate:.3g} particle-steps/s in the flow ({wall:.1f} s in all; particles {n0} -> {n1}){extra}",
              flush=True)
    labels = list(rates)
    for other in labels[1:]:
        print(f"{other} / {labels[0]} = {rates[other] / rates[labels[0]]:.2f}")


def whole_runs(args):
    """Whole ``granel run``s of the tall silo on each engine (module docstring, ``--whole``)."""
    work = args.workdir or Path(tempfile.mkdtemp(prefix="granel-bench-whole-"))
    work.mkdir(parents=True, exist_ok=True)
    engines = [("lammps", ["--engine", "lammps", "--np", str(args.np)], f"lammps, {args.np} MPI ranks"),
               ("native", ["--engine", "native", "--threads", str(args.threads)], f"native, {args.threads} threads")]
    walls = {}
    for name, engine_args, label in engines:
        base = [sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", args.whole, "--overwrite", "--quiet",
                *engine_args]
        subprocess.run(base + ["--until", "0", "--out", str(work / f"{name}-warm.h5")], check=True,
                       capture_output=True, text=True)  # compiled and cached: the timed run is warm
        t0 = time.perf_counter()
        result = subprocess.run(base + ["--until", str(args.flow_time), "--out", str(work / f"{name}.h5")], check=True,
                                capture_output=True, text=True)
        walls[label] = time.perf_counter() - t0
        fill = re.search(r"settled in ([0-9.]+) tau \(([0-9.]+) s\)", result.stdout)
        flow = re.search(r"([0-9.e+]+) particle-steps/s in the flow", result.stdout)
        print(f"{label}: {walls[label]:.1f} s in all (fill settled in {fill.group(1)} tau, {fill.group(2)} s; then "
              f"{args.flow_time:g} tau of flow at {flow.group(1)} particle-steps/s)", flush=True)
    lammps, native = walls.values()
    print(f"whole run, {args.whole} tall silo: native is {lammps / native:.2f} times as fast as LAMMPS (wall time)")


if __name__ == "__main__":
    main()
