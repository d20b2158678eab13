"""How the native engine's cost per particle-step grows with the number of particles (issue 34).

For each size N a dense packing is made in seconds, as in ``bench_paper_throughput.py``: a jittered
simple-cubic lattice of touching spheres in a silo of periodic depth 8 d with a closed flat base, at least
25 layers high (the paper tall silo's 50 d width from 10,000 particles, narrower below: 10 d for 2,000),
which collapses under gravity as soon as it runs. After a
warm-up of ``--warm`` tau (compiles, and the first collapse), it times, on the same state:

* ``advance``: whole steps (``Engine.advance``, 0.1 tau blocks: the two force passes, the integration and
  the list rebuilds the skin asks for), in ns per particle-step and per listed pair-step;
* ``evaluate``: one force evaluation (pass 1 over the pairs, pass 2 the gather with the walls) alone;
* ``rebuild``: one rebuild of the neighbour lists (cell sort, re-sort of every per-particle array, count,
  fill with the histories carried over, reverse lists), per call and as its share of the steps;
* the state's bytes per particle (every array of the engine's state) and in all, beside this machine's
  last-level cache.

    python benchmarks/bench_native_scaling.py [--sizes 2000,20000,55000,100000] [--threads 2]

Run it with nothing else on the machine (a process beside it moves every figure).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

WIDTH, DEPTH = 50.0, 8.0  #: the paper tall silo's cross-section (d)
MIN_LAYERS = 25  #: a smaller packing is made narrower, so that every size is a deep packing


def last_level_cache() -> str:
    """The largest CPU cache this machine reports (sysfs), e.g. '32768K', or 'unknown'."""
    best, text = 0, "unknown"
    for index in Path("/sys/devices/system/cpu/cpu0/cache").glob("index*"):
        try:
            size = (index / "size").read_text().strip()
        except OSError:
            continue
        value = int(size.rstrip("KMG")) * {"K": 1, "M": 1024, "G": 1024 ** 2}.get(size[-1], 1)
        if value > best:
            best, text = value, size
    return text


def lattice_engine(n: int, threads: int):
    """A native engine holding ``n`` touching spheres on a jittered simple-cubic lattice, 50 x 8 a layer."""
    from granel.model.geometry import SlitSilo
    from granel.model.scenario import preset
    from granel.simulation.engines import make_engine

    s = preset("tall-silo", "paper")
    width = float(max(10, min(int(WIDTH), n // (int(DEPTH) * MIN_LAYERS))))
    layers = int(np.ceil(n / (width * DEPTH)))
    engine = make_engine("native", threads=threads)
    engine.build(SlitSilo(width, DEPTH, 0.0), s.contact_law(), dt=s.material.dt, gravity=1.0, bottom=-10.0,
                 top=layers + 5.0)
    grid = np.mgrid[0:int(width), 0:int(DEPTH), 0:layers].reshape(3, -1).T[:n].astype(float)
    x = grid + 0.5 + np.array([-width / 2, 0.0, 0.0])
    rng = np.random.default_rng(12345)
    x[:, [0, 2]] += rng.uniform(-0.02, 0.02, (n, 2))
    zeros = np.zeros_like(x)
    engine.insert(x, zeros, zeros, diameter=s.material.diameter, density=s.material.density)
    return engine, s.material.dt, width


def state_bytes(engine) -> int:
    return sum(v.nbytes for v in vars(engine.s).values() if isinstance(v, np.ndarray))


def measure(n: int, threads: int, warm: float, timed: float, repeat: int) -> dict:
    engine, dt, width = lattice_engine(n, threads)
    chunk = min(0.1, timed)
    block, blocks = int(round(chunk / dt)), max(1, int(round(timed / chunk)))
    engine.advance(int(round(warm / dt)))
    s, k = engine.s, engine._k
    r0, t0 = engine.rebuilds, time.perf_counter()
    for _ in range(blocks):
        engine.advance(block)
    seconds = time.perf_counter() - t0
    steps = blocks * block
    rebuilds = engine.rebuilds - r0
    pairs = len(s.pair_j)
    touching = int(np.count_nonzero(s.ptouch))
    evaluate = []
    for _ in range(repeat):
        t = time.perf_counter()
        k.evaluate(s, update=False)
        evaluate.append(time.perf_counter() - t)
    rebuild = []
    for _ in range(max(3, repeat // 10)):
        t = time.perf_counter()
        k.rebuild(s)
        rebuild.append(time.perf_counter() - t)
    k.evaluate(s, update=False)  # the forces of the rebuilt lists, as the engine keeps them
    out = {"n": s.n, "width": width, "steps": steps, "seconds": seconds, "rebuilds": rebuilds, "pairs": pairs, "touching": touching,
           "step_ns": 1e9 * seconds / (steps * s.n), "pair_ns": 1e9 * seconds / (steps * max(pairs, 1)),
           "evaluate_us": 1e6 * float(np.median(evaluate)), "rebuild_ms": 1e3 * float(np.median(rebuild)),
           "bytes": state_bytes(engine)}
    out["rebuild_share"] = rebuilds * out["rebuild_ms"] / 1e3 / seconds
    out["evaluate_share"] = steps * out["evaluate_us"] / 1e6 / seconds
    engine.close()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2000,20000,55000,100000", help="particle counts, comma-separated")
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--warm", type=float, default=0.3, help="tau of warm-up (compile, first collapse)")
    ap.add_argument("--timed", type=float, default=0.3, help="tau timed")
    ap.add_argument("--repeat", type=int, default=50, help="evaluations timed alone")
    args = ap.parse_args()
    sizes = [int(v) for v in args.sizes.split(",")]
    load = os.getloadavg()[0]
    print(f"native engine, {args.threads} threads; load average before: {load:.2f} (run it alone); last-level "
          f"cache {last_level_cache()}")
    print(f"{'N':>7} {'width':>5} {'pairs/N':>8} {'touch/N':>8} {'ns/particle-step':>17} {'ns/pair-step':>13} {'evaluate us':>12} "
          f"{'evaluate %':>10} {'rebuilds':>8} {'rebuild ms':>10} {'rebuild %':>9} {'B/particle':>10} {'state MB':>8}")
    base = None
    for n in sizes:
        r = measure(n, args.threads, args.warm, args.timed, args.repeat)
        base = base or r["step_ns"]
        print(f"{r['n']:>7} {r['width']:>5.0f} {r['pairs'] / r['n']:>8.2f} {r['touching'] / r['n']:>8.2f} {r['step_ns']:>17.1f} "
              f"{r['pair_ns']:>13.2f} {r['evaluate_us']:>12.0f} {100 * r['evaluate_share']:>9.0f}% {r['rebuilds']:>8} "
              f"{r['rebuild_ms']:>10.2f} {100 * r['rebuild_share']:>8.1f}% {r['bytes'] / r['n']:>10.0f} "
              f"{r['bytes'] / 2 ** 20:>8.1f}   ({r['step_ns'] / base:.2f}x the first size's cost; "
              f"{1e3 / r['step_ns']:.2f}e6 particle-steps/s)", flush=True)


if __name__ == "__main__":
    main()
