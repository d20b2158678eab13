"""Fill protocols side by side: wall time, simulated time and the packing each one makes.

Runs ``granel run PRESET --size SIZE --until 0 --fill F --np N`` (fill and settle only) for every
protocol and seed, one after the other on the same machine, and prints for each run the wall time,
the settling time (tau), and the bulk packing structure (:func:`granel.measurement.packing_structure`:
packing fraction, coordination number, contact-normal fabric), then each protocol's mean and its
spread over seeds, and the ratio of wall times against ``rain`` (today's default).

    python benchmarks/bench_fill.py                          # tall silo, demo size, seeds 1 2, 2 ranks
    python benchmarks/bench_fill.py --preset wide-silo --seeds 1
    python benchmarks/bench_fill.py --json fills.json        # also write every record
    python benchmarks/bench_fill.py --fills fast fast:20     # fast on a 20th of the collision time too
    python benchmarks/bench_fill.py --fills fast fast/quench # FIRE (the default) and quenching side by side

A fill written ``NAME:N`` is fill NAME with ``protocol.fast_steps_per_collision = N`` (run from a
scenario TOML); ``NAME/RELAX`` is fill NAME with ``protocol.settle_relax = RELAX`` (fire or quench);
``NAME@F`` is fill NAME with ``protocol.settle_force = F``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def one_fill(preset: str, size: str, fill: str, seed: int, np_: int, folder: Path, engine: str) -> dict:
    import granel
    from granel.measurement import packing_structure
    from granel.model.scenario import preset as preset_of

    label = fill
    tag = fill.replace(":", "-").replace("/", "-").replace("@", "-")
    out = folder / f"{preset}-{size}-{tag}-{seed}.h5"
    relax = []
    if "/" in fill:  # NAME/RELAX, a fill with protocol.settle_relax = RELAX
        fill, how = fill.split("/")
        relax = ["--settle-relax", how]
    if ":" in fill or "@" in fill:  # NAME:N, a fill on a time step of the collision time over N; @F: settle_force F
        name, _, force = fill.partition("@")
        name, _, steps = name.partition(":")
        changes = {"protocol__fill": name}
        if steps:
            changes["protocol__fast_steps_per_collision"] = float(steps)
        if force:
            changes["protocol__settle_force"] = float(force)
        toml = folder / f"{preset}-{size}-{tag}-{seed}.toml"
        toml.write_text(preset_of(preset, size).replace(seed=seed, **changes).to_toml())
        scenario = [str(toml), *relax]
    else:
        scenario = [preset, "--size", size, "--fill", fill, "--seed", str(seed), *relax]
    cmd = [sys.executable, "-m", "granel.cli", "run", *scenario, "--until", "0", "--out", str(out), "--quiet",
           "--engine", engine, *(["--np", str(np_)] if engine == "lammps" else ["--threads", str(np_)])]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    with granel.load(out) as run:
        frame = run[-1]
        fill_record = run.metadata.get("fill", {})
    record = {"preset": preset, "size": size, "fill": label, "seed": seed, "wall_s": wall,
              "settle_tau": fill_record.get("settle_time"), "settled": fill_record.get("settled"),
              **packing_structure(frame)}
    return record


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="tall-silo")
    ap.add_argument("--size", default="demo")
    ap.add_argument("--fills", nargs="+", default=["rain", "fast"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--np", type=int, default=2, help="MPI ranks (LAMMPS) or threads (native)")
    ap.add_argument("--engine", default="lammps")
    ap.add_argument("--json", type=Path, help="write every record here")
    args = ap.parse_args(argv)
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            for fill in args.fills:
                r = one_fill(args.preset, args.size, fill, seed, args.np, Path(tmp), args.engine)
                records.append(r)
                print(f"{r['preset']} {r['size']} {fill:7s} seed {seed}: {r['wall_s']:7.1f} s wall, settled in "
                      f"{r['settle_tau']:5.1f} tau; bulk phi {r['phi']:.4f}, Z {r['Z']:.3f}, <nz^2> {r['nz2']:.4f}, "
                      f"<nx^2> {r['nx2']:.4f}, |nz| histogram {np.round(r['nz_histogram'], 3).tolist()} "
                      f"({r['n_bulk']} bulk particles)", flush=True)
    print()
    base = np.mean([r["wall_s"] for r in records if r["fill"] == "rain"]) if any(r["fill"] == "rain" for r in records) else None
    for fill in args.fills:
        rs = [r for r in records if r["fill"] == fill]
        line = [f"{fill:7s} ({len(rs)} seeds):"]
        for key, fmt in (("wall_s", ".1f"), ("settle_tau", ".1f"), ("phi", ".4f"), ("Z", ".3f"), ("nz2", ".4f"),
                         ("nx2", ".4f")):
            v = np.array([r[key] for r in rs], float)
            line.append(f"{key} {v.mean():{fmt}} (spread {v.max() - v.min():{fmt}})")
        if base:
            line.append(f"wall time / rain's {np.mean([r['wall_s'] for r in rs]) / base:.2f}")
        print("  ".join(line))
    if args.json:
        args.json.write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
