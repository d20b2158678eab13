"""The same study from both engines: one paper-size packing drained by LAMMPS and by the native engine, each
drain analysed by ``granel study``, the headline numbers side by side with their intervals.

Issue 36, item 1. The first frame of a settled paper tall-silo run (``--frame RUN.h5``, e.g. the tall drain
of ``granel reproduce --size paper``) gives the positions; each engine gets them as its own packing, at rest,
without contact history (``bench_engines.packing_for``), drains it through the 6 d slit for ``--flow-time``
tau (default 10) with ``granel run --packing`` (snapshots with contacts every 0.2 tau), and ``granel study
--steady T0:T1`` (default 2 tau to the end: the first 2 tau are the start of the discharge) analyses it.

Compared, each with its 95 % interval (block bootstrap over the steady frames):

* the discharge rate (particles per tau): the mean over the steady snapshots of the particles that left
  (passed below the base) since the one before, per tau, its interval a block bootstrap of those
  increments (a regression slope of the cumulative count would understate it: its residuals are
  correlated);
* mu inside the packing: the 5 %, 50 % and 95 % quantiles;
* the T0-D0 coaxiality angle, instantaneous, in the favoured 3D compressive reading and in the x-z plane;
* the phi-|I0| line: intercept and slope.

Two numbers agree where their difference is within sqrt(h_a^2 + h_b^2), h the half-widths of their
intervals (the 95 % interval of the difference of two independent estimates); where either has no interval
the row says so. Printed as a markdown table; ``--json`` writes it.

    python benchmarks/compare_engines_study.py --frame RUN.h5 [--flow-time 10] [--steady 2:10] [--np 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import granel
from granel.model.scenario import preset

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engines import packing_for  # noqa: E402
from compare_engines_full_size import drain  # noqa: E402

#: (row label, path in numbers.json of the one flow ``run``, or a callable of the numbers)
ROWS = (
    ("mu, 5 % quantile", ("flows", "run", "mu_inside", "q05")),
    ("mu, median", ("flows", "run", "mu_inside", "median")),
    ("mu, 95 % quantile", ("flows", "run", "mu_inside", "q95")),
    ("coaxiality, instantaneous, 3D compressive (deg)",
     ("flows", "run", "coaxiality", "readings", "instantaneous_3d_compressive", "estimate")),
    ("coaxiality, instantaneous, x-z plane (deg)", ("flows", "run", "coaxiality", "readings", "instantaneous_xz", "estimate")),
    ("coaxiality, 20-snapshot window, 3D compressive (deg)",
     ("flows", "run", "coaxiality", "readings", "window20_tensors_overlapping_3d_compressive", "estimate")),
    ("phi-|I0| intercept", ("pooled", "phi_I0", "frobenius", "intercept")),
    ("phi-|I0| slope", ("pooled", "phi_I0", "frobenius", "slope")),
)


def discharge_rate(run, t0: float, t1: float) -> dict:
    """The mean outflow (particles per tau) over the snapshots from ``t0`` to ``t1``: each snapshot's drop in
    the particles above the base (z > 0) since the one before, over the time between them, with a block
    bootstrap interval of those increments ({value, low, high})."""
    from granel.statistics.intervals import block_bootstrap_mean

    t = np.asarray(run.times, float)
    keep = np.flatnonzero((t >= t0 - 1e-9) & (t <= t1 + 1e-9))
    above = np.array([np.count_nonzero(run[int(k)].x[:, 2] > 0.0) for k in keep], float)
    rate = -np.diff(above) / np.diff(t[keep])
    e = block_bootstrap_mean(rate, n_boot=2000, seed=0)
    return {"value": e.value, "low": e.low if np.isfinite(e.low) else None,
            "high": e.high if np.isfinite(e.high) else None}


def _at(numbers: dict, path: tuple) -> dict | None:
    for key in path:
        if not isinstance(numbers, dict) or key not in numbers:
            return None
        numbers = numbers[key]
    return numbers


def agreement(a: dict | None, b: dict | None) -> str:
    """Whether two estimates ({value, low, high}) agree within their intervals (see the module's text)."""
    if a is None or b is None or a.get("value") is None or b.get("value") is None:
        return "not computed"
    halves = []
    for e in (a, b):
        if e.get("low") is None or e.get("high") is None:
            return "no interval"
        halves.append(0.5 * (e["high"] - e["low"]))
    allowed = math.hypot(*halves)
    diff = b["value"] - a["value"]
    return f"{'yes' if abs(diff) <= allowed else 'NO'} ({diff:+.3g}, within +-{allowed:.3g})"


def _text(e: dict | None) -> str:
    if e is None or e.get("value") is None:
        return "-"
    if e.get("low") is None:
        return f"{e['value']:.4g} (no interval)"
    return f"{e['value']:.4g} [{e['low']:.4g}, {e['high']:.4g}]"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", required=True, help="a settled paper tall-silo run; its first frame is drained")
    ap.add_argument("--size", default="paper", help="the tall silo preset's size the frame was made at")
    ap.add_argument("--flow-time", type=float, default=10.0)
    ap.add_argument("--steady", default=None, help="T0:T1 for granel study (default 2 tau to the end)")
    ap.add_argument("--np", type=int, default=2, help="LAMMPS ranks and native threads")
    ap.add_argument("--out", default="compare-engines-study")
    ap.add_argument("--reuse", action="store_true", help="analyse the drains already in --out")
    ap.add_argument("--json", type=Path, help="write the table here")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    steady = args.steady or f"2:{args.flow_time:g}"
    with granel.load(args.frame) as run:
        frame = run[0]
    s = preset("tall-silo", args.size).replace(geometry__n_particles=len(frame))
    print(f"{len(frame)} particles from {args.frame} frame 0, drained {args.flow_time:g} tau, steady {steady}; "
          f"load average before: {os.getloadavg()[0]:.2f}", flush=True)
    engines = {"lammps": ({}, ["--engine", "lammps", "--np", str(args.np)]),
               "native": ({"threads": args.np}, ["--engine", "native", "--threads", str(args.np)])}
    numbers, rates, seconds = {}, {}, {}
    for engine, (options, engine_args) in engines.items():
        path = out / f"{engine}.h5"
        if not (args.reuse and path.exists()):
            packing = out / f"{engine}.packing"
            if not packing.exists():
                packing_for(engine, options, frame, s, packing)
            wall, rate = drain(packing, path, args.flow_time, engine_args, args.size)
            seconds[engine] = wall
            print(f"{engine}: drained in {wall:.0f} s, the flow at {rate} particle-steps/s", flush=True)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "granel.cli", "study", str(path), "--out", str(out / f"study-{engine}"),
                        "--steady", steady, "--np", str(args.np), "--quiet"], check=True)
        print(f"{engine}: granel study in {time.perf_counter() - t0:.0f} s", flush=True)
        numbers[engine] = json.loads((out / f"study-{engine}" / "numbers.json").read_text())
        with granel.load(path) as run:
            rates[engine] = discharge_rate(run, *(float(t) for t in steady.split(":")))
    table = [("discharge (particles/tau)", rates["lammps"], rates["native"])]
    table += [(label, _at(numbers["lammps"], path), _at(numbers["native"], path)) for label, path in ROWS]
    print("\n| quantity | LAMMPS | native | agree? |\n| --- | --- | --- | --- |")
    for label, a, b in table:
        print(f"| {label} | {_text(a)} | {_text(b)} | {agreement(a, b)} |")
    if args.json:
        args.json.write_text(json.dumps({"rows": [{"quantity": q, "lammps": a, "native": b, "agree": agreement(a, b)}
                                                  for q, a, b in table], "drain_seconds": seconds}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
