"""The whole reproduction, end to end, with each fill protocol side by side.

Runs ``granel reproduce --size SIZE --np N --fill F`` into a fresh folder for every protocol, one after
the other on the same machine, and prints each run's wall time, each stage's time (from its manifest)
and the ratio of wall times against ``rain`` (the protocol of earlier versions), with the packing each
fill made (bulk phi from the runs' fill records).

    python benchmarks/bench_reproduce.py                       # demo, fast and rain, 2 ranks
    python benchmarks/bench_reproduce.py --size quick --fills fast
    python benchmarks/bench_reproduce.py --fills fast fast/quench   # FIRE (default) against quenching
    git worktree add /tmp/base COMMIT && python benchmarks/bench_reproduce.py --fills fast fast@/tmp/base
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one(size: str, fill: str, np_: int, folder: Path) -> dict:
    """One reproduction; ``fill`` is a fill protocol, or NAME/RELAX (``--settle-relax RELAX`` too), either
    followed by @DIR: the granel whose source is in DIR (a checkout of an earlier commit, on PYTHONPATH:
    today's protocol side by side with the new one)."""
    spec, _, source = fill.partition("@")
    out = folder / f"repro-{size}-{len(list(folder.iterdir()))}"
    name, _, relax = spec.partition("/")
    env = dict(os.environ, PYTHONPATH=source) if source else None
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "granel.cli", "reproduce", "--size", size, "--out", str(out), "--np",
                    str(np_), "--fill", name, *(["--settle-relax", relax] if relax else []), "--quiet"], check=True,
                   stdout=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    numbers = json.loads((out / "numbers.json").read_text())
    return {"fill": fill, "wall_s": wall, "stages": numbers["stage_seconds"],
            "bulk_phi": {k: f.get("bulk_phi") for k, f in numbers["flows"].items()},
            "settle_tau": {k: f.get("settle_time") for k, f in numbers["flows"].items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="demo")
    ap.add_argument("--fills", nargs="+", default=["fast", "rain"])
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for fill in args.fills:
            r = one(args.size, fill, args.np, Path(tmp))
            records.append(r)
            stages = ", ".join(f"{k} {v:.0f} s" for k, v in r["stages"].items())
            print(f"{args.size} --fill {fill}: {r['wall_s']:.0f} s end to end ({stages}); bulk phi "
                  f"{r['bulk_phi']}; settled in {r['settle_tau']} tau", flush=True)
    for ref in ("rain", "fast/quench"):
        base = next((r["wall_s"] for r in records if r["fill"] == ref), None)
        if base:
            for r in records:
                print(f"{r['fill']}: {r['wall_s'] / base:.2f} of {ref}'s wall time")
    if args.json:
        args.json.write_text(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
