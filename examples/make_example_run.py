"""Make granel's bundled example run: a small "pushing" flow simulated with LAMMPS.

A reduced version of the study's third flow (docs/physics.md, "The three flows"),
run by granel's own LAMMPS engine (granel/simulation/engines/lammps.py): the
``wide-push`` preset with its container narrowed to 10d (walls at x = -5d
and +5d; periodic depth 8d; base at z = 0) and 1,940 spheres. Filling: a
loose random gas settled frictionless, friction 0.5 restored. At t = 0 every
particle with its centre below z = 7.5d is frozen and the frozen ones with
x > 0 move upward at 0.2 d/tau; snapshots every 0.2 tau up to t = 2 tau.

    python examples/make_example_run.py [--out granel/data/example-push.h5]

Takes a few minutes on one core. Needs the LAMMPS extra (pip install -e .[lammps]).
"""

import argparse
import os
from pathlib import Path

from granel.simulation.engines import make_engine
from granel.model.scenario import preset
from granel.simulation.driver import simulate

EXAMPLE = preset("wide-push", "demo").replace(
    name="example-push",
    seed=3,
    geometry__width=10.0,
    geometry__n_particles=1940,
    geometry__fill_top=53.0,
    protocol__flow_time=2.0,
)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "granel" / "data" / "example-push.h5")
    args = ap.parse_args()
    summary = simulate(EXAMPLE, make_engine("lammps"), args.out, overwrite=True, progress=True)
    for extra in (".packing", ".restart", ".state.json"):  # only the run file is bundled
        Path(str(args.out) + extra).unlink(missing_ok=True)
    print(f"{summary.fill}; wrote {args.out} ({os.path.getsize(args.out) / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
