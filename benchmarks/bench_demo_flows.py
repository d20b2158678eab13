"""Wall time of the study's three flows at one preset size, as granel runs them: tall silo, wide silo, then
the pushing flow from the wide silo's packing. Target (issue 3): demo within about 10 minutes on 2 cores,
quick within about 30.

    python benchmarks/bench_demo_flows.py [--size demo] [--np 2] [--workdir bench-flows]
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

import granel


def granel_run(*args):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "granel.cli", "run", *args, "--quiet", "--overwrite"], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="demo", choices=("demo", "quick", "paper"))
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path("bench-flows"))
    args = ap.parse_args()
    args.workdir.mkdir(exist_ok=True)
    total = 0.0
    plan = [
        ("tall-silo", []),
        ("wide-silo", []),
        ("wide-push", ["--packing", str(args.workdir / "wide-silo.h5.packing")]),
    ]
    for name, extra in plan:
        out = args.workdir / f"{name}.h5"
        wall = granel_run(name, "--size", args.size, "--np", str(args.np), "--out", str(out), *extra)
        total += wall
        with granel.load(out) as run:
            fill = run.metadata["fill"]
            print(f"{name}/{args.size}: {wall:.0f} s on {args.np} ranks; {len(run)} frames to t = {run.times[-1]:.1f} tau; "
                  f"{fill['n_particles']} particles, bulk phi {fill['bulk_phi']:.3f}, settled in {fill['settle_time']:.1f} tau; "
                  f"{len(run[-1])} particles at the end", flush=True)
    print(f"all three flows: {total / 60:.1f} minutes")


if __name__ == "__main__":
    main()
