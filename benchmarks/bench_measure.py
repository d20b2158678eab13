"""Cost of measuring one 100,000-particle frame on the 2.5d x 8d x 2.5d grid.

Prints the compile time (first call, numba cache cleared or not), the time
per frame for all fields after compilation on 1 thread and on every core
(side by side, with the ratio, and a check that both give the same bits), the
time of each stage, and the peak memory of one measurement. Targets: < 0.2 s
per frame on 2 cores, < 1 GB (issue 2); < 50 ms per frame on 2 cores
(issue 11).

    python benchmarks/bench_measure.py [--particles N] [--repeat R]
"""

import argparse
import os
import resource
import sys
import tempfile
import time
import tracemalloc

import numpy as np

if "--cold" in sys.argv:  # compile from scratch: point numba at an empty cache before granel is imported
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="granel-numba-")

import granel  # noqa: E402
from granel.measurement.elements import block_sums, cell_sums, intensive_fields  # noqa: E402
from granel.measurement.principal import derive  # noqa: E402
from granel.measurement.threads import available_cores  # noqa: E402
from synthetic import synthetic_silo_frame  # noqa: E402
from timing import best_of  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cold", action="store_true", help="empty numba cache: the first call shows the full compile time")
    args = ap.parse_args()

    t0 = time.perf_counter()
    frame = synthetic_silo_frame(args.particles)
    print(f"synthetic frame: {len(frame)} particles, {len(frame.contacts)} contacts "
          f"({int(frame.contacts.is_wall.sum())} with walls), built in {time.perf_counter() - t0:.1f} s")
    grid = granel.CellGrid.for_box(frame.box)
    print(f"grid: {grid.shape} cells of {grid.cell.tolist()} d")

    t0 = time.perf_counter()
    granel.measure(frame, grid)
    print(f"first call ({'compilation, empty numba cache' if args.cold else 'numba cache load, or compilation if cold'}): {time.perf_counter() - t0:.2f} s")

    cores = available_cores()
    one = granel.measure(frame, grid, threads=1)
    every = granel.measure(frame, grid, threads=cores)
    same = all(np.array_equal(one[v].values, every[v].values, equal_nan=one[v].dtype.kind == "f") for v in one.data_vars)
    print(f"1 thread and {cores} threads give bitwise the same fields: {same}")
    best1, median1 = best_of(lambda: granel.measure(frame, grid, threads=1), args.repeat)
    best, median = best_of(lambda: granel.measure(frame, grid, threads=cores), args.repeat)
    print(f"measure, all fields, 2.5 x 8 x 2.5 cells, 1 thread:   best {best1 * 1e3:.1f} ms, median {median1 * 1e3:.1f} ms per frame")
    print(f"measure, all fields, 2.5 x 8 x 2.5 cells, {cores} threads:  best {best * 1e3:.1f} ms, median {median * 1e3:.1f} ms per frame "
          f"(speed-up {best1 / best:.2f}; targets < 200 ms, < 50 ms on 2 cores)")
    best_b, median_b = best_of(lambda: granel.measure(frame, grid, block=(2, 1, 2), block_stride=(1, 1, 1)), args.repeat)
    print(f"measure, overlapping 5 x 8 x 5 boxes, {cores} threads: best {best_b * 1e3:.1f} ms, median {median_b * 1e3:.1f} ms per frame")

    # stages
    sums = cell_sums(frame, grid)
    primary = intensive_fields(sums)
    stages = {
        "cell sums, 1 thread": lambda: cell_sums(frame, grid, threads=1),
        f"cell sums, {cores} threads": lambda: cell_sums(frame, grid, threads=cores),
        "intensive fields (fit L)": lambda: intensive_fields(sums),
        "derived (eigen, mu, angles)": lambda: derive(primary["T"], primary["L"], 1.0, 6 / np.pi),
        "block sums 2x1x2 stride 1": lambda: block_sums(sums, (2, 1, 2), (1, 1, 1)),
    }
    for name, fn in stages.items():
        b, _ = best_of(fn, args.repeat)
        print(f"  {name:36s} {b * 1e3:7.1f} ms")

    tracemalloc.start()
    granel.measure(frame, grid)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    frame_bytes = sum(a.nbytes for a in (frame.x, frame.v, frame.omega, frame.radius, frame.mass, frame.ids,
                                         frame.contacts.i, frame.contacts.j, frame.contacts.point, frame.contacts.force))
    print(f"numpy memory allocated by one measurement (tracemalloc peak): {peak / 2**20:.1f} MiB "
          f"(the frame itself: {frame_bytes / 2**20:.1f} MiB)")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    print(f"peak resident memory of this whole process (frame, synthetic set-up, numba, all measurements): {rss:.0f} MiB (target for one measurement < 1 GB)")


if __name__ == "__main__":
    main()
