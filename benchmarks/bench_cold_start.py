"""The native engine's first run after an install: how long numba's compilation takes.

A small draining silo (``--particles`` particles, default 300, 8 d wide: filled, settled, drained
``--until`` tau) is run with ``granel run ... --engine native`` three times, each in a fresh process:

1. **cold**: numba's cache in an empty folder (``NUMBA_CACHE_DIR``), as on a fresh install or a new
   machine: every kernel the run needs is compiled;
2. **warm**: the same folder again, now holding what run 1 compiled;
3. the project's own cache (``__pycache__``), for comparison.

Printed: the wall time of each and cold minus warm, the compilation. The simulation itself is the same
in each (same scenario and seed).

Then the time to a first run's first 0.5 tau (2,000 particles inserted in a demo tall silo, from the
process's start: imports, insertion, compilation), on a cold cache with the compile helper
(``granel/simulation/engines/native/warmup.py``: the force passes compile in a second process), on a
cold cache without it (``GRANEL_NO_WARMUP=1``), and warm.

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


FIRST_STEPS = """
import time
t0 = time.perf_counter()
import numpy as np
from granel.model.scenario import preset
from granel.simulation.engines.insertion import random_positions
from granel.simulation.engines.native import NativeEngine
s = preset("tall-silo", "demo")
e = NativeEngine(threads=THREADS)
e.build(s.container(), s.contact_law(), dt=1e-4, bottom=-10.0, top=60.0)
x = random_positions(np.zeros((0, 3)), np.array([-5.5, 0.0, 1.0]), np.array([5.5, 8.0, 40.0]), 2000, 1.05, 50, 1, 8.0)
e.insert(x, np.zeros_like(x), np.zeros_like(x), diameter=1.0, density=6.0 / np.pi)
e.advance(5000)
print(time.perf_counter() - t0)
"""


def first_steps(threads: int, cache: str, helper: bool) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    if not helper:
        env["GRANEL_NO_WARMUP"] = "1"
    result = subprocess.run([sys.executable, "-c", FIRST_STEPS.replace("THREADS", str(threads))], env=env,
                            capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stderr[-2000:])
    return float(result.stdout.strip().splitlines()[-1])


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
        with_helper = first_steps(args.threads, str(work / "cache-a"), True)
        alone = first_steps(args.threads, str(work / "cache-b"), False)
        warm_first = first_steps(args.threads, str(work / "cache-a"), True)
        print(f"first 0.5 tau of a 2,000-particle silo, from the process's start: cold cache with the compile helper "
              f"{with_helper:.1f} s, cold without it {alone:.1f} s, warm {warm_first:.1f} s")


if __name__ == "__main__":
    main()
