"""Run a scenario with LAMMPS on several MPI ranks: ``granel run ... --np N``.

The parent process writes the scenario to a TOML file and starts
``mpiexec -n N python -m granel.engines.lammps_mpi SCENARIO.toml ...``; every
rank runs the same :class:`~granel.engines.lammps.LammpsEngine`, LAMMPS
splits the domain, snapshots pass through dump files that LAMMPS gathers on
rank 0, and rank 0 alone writes the run file, the checkpoints' state and the
progress bars. ``mpiexec`` is the one of the ``mpich`` wheel, beside the
Python interpreter.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["mpiexec_path", "run_under_mpi", "main"]


def mpiexec_path() -> str:
    """The mpiexec of the environment (the mpich wheel installs it beside python)."""
    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    found = shutil.which("mpiexec")
    if found is None:
        raise FileNotFoundError("no mpiexec found; install the LAMMPS extra (pip install -e .[lammps]) which brings mpich")
    return found


def run_under_mpi(scenario, args) -> None:
    """Run ``scenario`` under ``mpiexec -n args.np`` with the CLI's options; raises on failure."""
    with tempfile.TemporaryDirectory(prefix="granel-mpi-") as tmp:
        toml = scenario.save(Path(tmp) / "scenario.toml")
        cmd = [mpiexec_path(), "-n", str(args.np), sys.executable, "-m", "granel.engines.lammps_mpi", str(toml),
               "--out", str(args.out), "--threads", str(args.threads)]
        if args.until is not None:
            cmd += ["--until", repr(args.until)]
        if getattr(args, "packing", None) is not None:
            cmd += ["--packing", str(args.packing)]
        for flag in ("resume", "overwrite", "quiet"):
            if getattr(args, flag):
                cmd.append(f"--{flag}")
        result = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": str(args.threads)})
    if result.returncode != 0:
        raise RuntimeError(f"the MPI run ({' '.join(cmd[:3])} ...) failed with exit status {result.returncode}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="granel's MPI worker: every rank runs this (see granel run --np)")
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--until", type=float)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--packing", type=Path)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--overwrite", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    from ..scenario import Scenario
    from .lammps import LammpsEngine

    engine = LammpsEngine(Scenario.load(args.scenario), threads=args.threads, progress=not args.quiet)
    engine.run(args.out, until=args.until, resume=args.resume, overwrite=args.overwrite, packing=args.packing)
    if engine.is_root:
        rate = engine.particle_steps_per_second
        flow = f"; {rate:.3g} particle-steps/s in the flow" if rate else ""
        print(f"{engine.fill_report}{flow} on {engine.nprocs} ranks", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
