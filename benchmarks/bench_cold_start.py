"""The native engine's first run after an install: how long numba's compilation takes.

A small draining silo (``--particles`` particles, default 300, 8 d wide: filled, settled, drained
``--until`` tau) is run with ``granel run ... --engine native`` three times, each in a fresh process:

1. **cold**: numba's cache in an empty folder (``NUMBA_CACHE_DIR``), as on a fresh install or a new
   machine: every kernel the run needs is compiled;
2. **warm**: the same folder again, now holding what run 1 compiled;
3. the project's own cache (``__pycache__``), for comparison.

Printed: the wall time of each and cold minus warm, the compilation. The simulation itself is the same
in each (same scenario and seed).

    python benchmarks/bench_cold_start.py [--particles 300] [--until 0.2] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from granel.model.scenario import preset


def timed_run(toml: Path, out: Path, threads: int, until: float, cache: str | None) -> float:
    env = dict(os.environ)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    cmd = [sys.executable, "-m", "granel.cli", "run", str(toml), "--engine", "native", "--threads", str(threads),
           "--until", str(until), "--out", str(out), "--overwrite", "--quiet"]
    t0 = time.perf_counter()
    result = subprocess.run(cmd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if result.returncode != 0:
        raise SystemExit(f"granel run failed: {result.stderr[-2000:]}")
    return seconds


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--until", type=float, default=0.2)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        scenario = preset("tall-silo", "demo").replace(geometry__n_particles=args.particles, geometry__width=8.0,
                                                       geometry__fill_top=40.0)
        toml = scenario.save(work / "small.toml")
        cache = str(work / "numba-cache")
        os.mkdir(cache)
        cold = timed_run(toml, work / "a.h5", args.threads, args.until, cache)
        warm = timed_run(toml, work / "a.h5", args.threads, args.until, cache)
        own = timed_run(toml, work / "a.h5", args.threads, args.until, None)
        print(f"granel run, native engine, {args.particles} particles, {args.threads} threads, fill and {args.until:g} "
              f"tau of flow: cold cache {cold:.1f} s, warm {warm:.1f} s (project cache {own:.1f} s); "
              f"compilation {cold - warm:.1f} s")


if __name__ == "__main__":
    main()
