"""The same physics at the study's size: one paper-size packing drained by LAMMPS and by the native engine.

Issue 34, item 4. The first frame of a settled paper tall-silo run (``--frame RUN.h5``, e.g. one
``granel run tall-silo --size paper --until 0.2`` wrote) gives the positions; each engine gets them as its
own packing, at rest, without contact history (``bench_engines.packing_for``), and drains it through the
6 d slit for ``--flow-time`` tau with ``granel run --packing`` (snapshots with contacts every 0.2 tau).
Three drains:

* ``lammps``: LAMMPS on ``--np`` ranks (default 2), the reference;
* ``lammps_null``: LAMMPS on one rank. The same packing and input: only the round-off differs (another
  domain decomposition sums the forces in another order), which the flow's chaos grows into another
  realization of the same flow. How far it lands from ``lammps`` is the yardstick, the null;
* ``native``: the native engine on all cores.

Compared, over the snapshots from ``--from`` tau (default 0.6) to the end:

* the discharge rate (particles leaving per tau): the least-squares slope of the particle count against
  time, with its standard error;
* mu: the 10, 25, 50, 75 and 90 % quantiles of the cells' mu (2.5 x 8 x 2.5 d cells with phi > 0.5, each
  snapshot's cells pooled);
* phi: the profile phi(z), the mean over the snapshots and over the cells of each z row between the side
  walls' outer cells (rows below the packing's top only), and its RMS over rows.

Printed: each quantity for each drain, native - lammps beside lammps_null - lammps.

    python benchmarks/compare_engines_full_size.py --frame RUN.h5 [--flow-time 2] [--np 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import granel
from granel.measurement import CellGrid, measure_run
from granel.model.scenario import preset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engines import packing_for  # noqa: E402

QUANTILES = (0.10, 0.25, 0.50, 0.75, 0.90)
CELL = (2.5, 8.0, 2.5)
FLOWING = 0.05  #: d/tau: a cell's time-mean speed above this is flowing
SLIT = 6.0  #: d


def drain(packing: Path, out: Path, flow_time: float, engine_args: list[str], size: str = "paper") -> tuple[float, str]:
    """``granel run tall-silo --size SIZE --packing`` for ``flow_time`` tau; returns (its wall seconds, the
    flow's rate as ``granel run`` prints it)."""
    cmd = [sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", size, "--packing", str(packing),
           "--until", str(flow_time), "--out", str(out), "--overwrite", "--quiet", *engine_args]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    rate = re.search(r"([0-9.e+]+) particle-steps/s in the flow", done.stdout + done.stderr)
    return time.perf_counter() - t0, rate.group(1) if rate else "?"


def discharge(run, start: float) -> tuple[float, float]:
    """(rate, standard error): minus the least-squares slope, from ``start`` on, of the number of particles
    above the base (z > 0: a particle has left once through the slit; the run deletes it only far below)."""
    t = np.asarray(run.times, float)
    above = np.array([np.count_nonzero(run[k].x[:, 2] > 0.0) for k in range(len(run))], float)
    keep = t >= start - 1e-9
    t, n = t[keep], above[keep]
    a = np.vstack([t, np.ones_like(t)]).T
    coef, residual, *_ = np.linalg.lstsq(a, n, rcond=None)
    dof = max(len(t) - 2, 1)
    sigma2 = float(residual[0]) / dof if len(residual) else 0.0
    se = np.sqrt(sigma2 / np.sum((t - t.mean()) ** 2))
    return -float(coef[0]), float(se)


def fields(path: Path, start: float, grid: CellGrid | None):
    """Per snapshot from ``start`` on (frames, x, z): phi, mu, the vertical velocity v_z and the speed of
    every cell; the grid and the cells' x centres."""
    with granel.load(path) as run:
        frames = [k for k, t in enumerate(run.times) if t >= start - 1e-9]
        grid = grid or CellGrid.for_box(run[frames[0]].box, CELL)
        out = {"phi": [], "mu": [], "vz": [], "speed": []}
        for ds in measure_run(run, grid, frames=frames):
            v0 = ds.v0.values[:, 0]  # (x, z, i): one cell across the periodic depth
            out["phi"].append(ds.phi.values[:, 0])
            out["mu"].append(ds.mu.values[:, 0])
            out["vz"].append(v0[..., 2])
            out["speed"].append(np.linalg.norm(v0, axis=-1))
            xc = ds.x.values
    return {k: np.stack(v) for k, v in out.items()}, grid, xc


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", required=True, help="a settled paper tall-silo run; its first frame is drained")
    ap.add_argument("--flow-time", type=float, default=2.0)
    ap.add_argument("--from", dest="start", type=float, default=0.6, help="tau from which the flow is compared")
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--out", default="compare-full-size")
    ap.add_argument("--reuse", action="store_true", help="analyse the drains already in --out")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with granel.load(args.frame) as run:
        frame = run[0]
    s = preset("tall-silo", "paper").replace(geometry__n_particles=len(frame))
    print(f"{len(frame)} particles from {args.frame} frame 0, drained {args.flow_time:g} tau; load average before: "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    runs = {"lammps": ("lammps", {}, ["--engine", "lammps", "--np", str(args.np)]),
            "lammps_null": ("lammps", {}, ["--engine", "lammps", "--np", "1"]),
            "native": ("native", {"threads": args.threads}, ["--engine", "native", "--threads", str(args.threads)])}
    for key, (engine, options, engine_args) in runs.items():
        path = out / f"{key}.h5"
        if args.reuse and path.exists():
            continue
        packing = out / f"{engine}.packing"
        if not packing.exists():
            packing_for(engine, options, frame, s, packing)
        seconds, rate = drain(packing, path, args.flow_time, engine_args)
        print(f"{key} ({' '.join(engine_args)}): {seconds:.0f} s, the flow at {rate} particle-steps/s", flush=True)
    stats, grid = {}, None
    for key in runs:
        with granel.load(out / f"{key}.h5") as run:
            rate = discharge(run, args.start)
        stats[key], grid, xc = fields(out / f"{key}.h5", args.start, grid)
        stats[key]["rate"] = rate
    ref = stats["lammps"]
    # the flowing cells: moving faster than FLOWING in every drain's time mean (the rest of the tall silo
    # barely moves in 2 tau: there the three agree trivially)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = {k: {q: np.nanmean(v[q], axis=0) for q in ("phi", "mu", "vz", "speed")} for k, v in stats.items()}
    flowing = np.logical_and.reduce([(m["speed"] > FLOWING) & (m["phi"] > 0.5) for m in mean.values()])
    centre = np.abs(xc) < 0.5 * SLIT  # the columns above the slit
    print(f"\nfrom t = {args.start:g} tau: {ref['phi'].shape[0]} snapshots; {int(flowing.sum())} cells flowing "
          f"(time-mean speed > {FLOWING:g} d/tau in all three drains)")
    print(f"{'quantity':<30} {'lammps':>10} {'lammps_null':>12} {'native':>10} {'null - lammps':>14} "
          f"{'native - lammps':>16}")

    def row(name, a, b, c, fmt=".4f"):
        print(f"{name:<30} {a:>10{fmt}} {b:>12{fmt}} {c:>10{fmt}} {b - a:>14{fmt}} {c - a:>16{fmt}}")

    rates = [stats[k]["rate"] for k in runs]
    row("discharge (particles/tau)", *[r[0] for r in rates], fmt=".1f")
    print(f"{'':<30} standard errors of the slopes: " + ", ".join(f"{r[1]:.1f}" for r in rates))
    mu = {k: v["mu"][:, flowing] for k, v in stats.items()}
    for q in QUANTILES:
        row(f"mu, {q:.0%} quantile (flowing)", *[np.nanquantile(mu[k], q) for k in runs])
    row("phi, mean (flowing)", *[np.nanmean(stats[k]["phi"][:, flowing]) for k in runs])
    for name, q in (("phi", "phi"), ("v_z (d/tau)", "vz")):
        prof = {k: np.nanmean(np.where(centre[:, None], mean[k][q], np.nan), axis=0) for k in runs}
        rows = np.isfinite(prof["lammps"]) & np.logical_and.reduce([mean[k]["phi"][centre].mean(axis=0) > 0.5
                                                                     for k in runs])
        d = {k: prof[k][rows] - prof["lammps"][rows] for k in runs}
        print(f"{name + '(z) above the slit, RMS':<30} {'':>10} {'':>12} {'':>10} "
              f"{np.sqrt(np.mean(d['lammps_null'] ** 2)):>14.4f} {np.sqrt(np.mean(d['native'] ** 2)):>16.4f}"
              f"   ({int(rows.sum())} rows; the LAMMPS profile's mean {np.mean(prof['lammps'][rows]):.4f})")
    for q in ("phi", "mu", "vz"):
        d_null = mean["lammps_null"][q][flowing] - mean["lammps"][q][flowing]
        d_native = mean["native"][q][flowing] - mean["lammps"][q][flowing]
        print(f"{q + ' per flowing cell, RMS':<30} {'':>10} {'':>12} {'':>10} {np.sqrt(np.nanmean(d_null ** 2)):>14.4f} "
              f"{np.sqrt(np.nanmean(d_native ** 2)):>16.4f}")


if __name__ == "__main__":
    main()
