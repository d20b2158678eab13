"""Frames measured per second by ``granel measure`` in 1 and 2 worker processes, on a 100,000-particle run.

Writes a run of ``--frames`` synthetic 100,000-particle silo frames (benchmarks/synthetic.py, each with
its own seed), then measures it on the study's 2.5d x 8d x 2.5d grid with 1 worker (in process, on
every core) and with 2 (spawned processes, the cores shared out among them; their start-up and
compilation included), checks that the two results are bitwise equal, and prints frames/s and the
speed-up.

    python benchmarks/bench_parallel.py [--particles 100000] [--frames 96] [--workers 2]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from synthetic import synthetic_silo_frame  # noqa: E402

import granel  # noqa: E402
from granel.measurement.threads import available_cores  # noqa: E402
from granel.measurement import measure_run  # noqa: E402
from granel.files.runfile import RunWriter  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="granel-bench-parallel-"))
    path = folder / "run.h5"
    with RunWriter(path) as writer:
        for k in range(args.frames):
            writer.append(synthetic_silo_frame(n=args.particles, seed=k, time=0.2 * k))
    with granel.load(path) as run:
        list(measure_run(run, frames=[0]))  # compile in this process first
        t0 = time.perf_counter()
        serial = list(measure_run(run))
        t_serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        parallel = list(measure_run(run, workers=args.workers))
        t_parallel = time.perf_counter() - t0
    same = all(np.array_equal(a[v].values, b[v].values, equal_nan=a[v].dtype.kind == "f")
               for a, b in zip(serial, parallel) for v in a.data_vars)
    cores = available_cores()
    print(f"{args.frames} frames of {args.particles} particles: 1 worker ({cores} threads) "
          f"{args.frames / t_serial:.2f} frames/s, {args.workers} workers ({max(1, cores // args.workers)} thread(s) "
          f"each) {args.frames / t_parallel:.2f} frames/s (start-up included); speed-up "
          f"{t_serial / t_parallel:.2f}; results bitwise equal: {same}")


if __name__ == "__main__":
    main()
