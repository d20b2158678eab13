"""Cost of tracking every tracer of a paper-size tall silo per snapshot (target: < 0.1 s on 2 cores).

A synthetic 55,000-particle tall silo (50d x 8d x ~110d, the study's) drains
in a converging affine-like flow; its fields are measured beforehand
(not timed); the frames are held in memory, so the timing excludes reading
the run file. Tracers: the default 5d lattice (about 220 in the packing),
each with the particles of its 5d x 8d x 5d box labelled.

    python benchmarks/bench_tracers.py [--snapshots 10]
"""

import argparse
import time

import numpy as np

import granel
from granel.lagrangian.tracers import Tracers


class ListRun(list):
    @property
    def times(self):
        return np.array([f.time for f in self])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--snapshots", type=int, default=10)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = 55_000
    box = granel.Box([-25, 0, 0], [25, 8, 120], (False, True, False))
    x0 = rng.uniform([-24.5, 0, 0.5], [24.5, 8, 110], (n, 3))
    frames = []
    for k in range(args.snapshots):
        t = 0.2 * k
        x = x0.copy()
        x[:, 2] -= t * 0.5 * np.exp(-(x0[:, 0] / 8) ** 2)  # faster above the slit
        x[:, 0] *= 1 - 0.01 * t
        x[:, 1] += 0.05 * t * np.sin(x0[:, 2])  # some motion across the periodic boundary
        v = np.zeros((n, 3))
        v[:, 2] = -0.5 * np.exp(-(x0[:, 0] / 8) ** 2)
        frames.append(granel.Frame(t, np.arange(n), box.wrap(x), v, np.zeros((n, 3)), np.full(n, 0.5), np.ones(n), box))
    run = ListRun(frames)
    grid = granel.CellGrid.for_box(box)
    (fields,) = granel.Measurement(grid).run(frames)
    Tracers().compute(run, fields.isel(time=slice(0, 2)), progress=False)  # warm-up
    t0 = time.perf_counter()
    tr = Tracers().compute(run, fields, progress=False)
    wall = time.perf_counter() - t0
    h = tr.history
    print(f"{h.sizes['tracer']} tracers, {n} particles, {args.snapshots} snapshots: "
          f"{wall / args.snapshots * 1e3:.1f} ms per snapshot (target < 100 ms), "
          f"{int(h.n_labelled.isel(time=0).sum())} labelled particles")


if __name__ == "__main__":
    main()
