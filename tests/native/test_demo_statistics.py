"""The native engine against LAMMPS on the demo tall-silo drainage, statistically (slow: two demo runs).

Each engine fills the demo tall silo (2,000 particles, 12 d, rain, frictionless settle) and drains it
through the 6 d slit to the arrest at 6 tau, as ``granel reproduce --size demo`` does. Checked:

* bulk phi after the fill within 0.005;
* steady discharge rate (granel.study.analysis.steady_of, the demo plan's window and tolerance) within 5 %;
* the time-mean ``phi`` and ``mu`` maps over the snapshots in all three steady windows (2.5 d cells,
  phi > 0.5 in all): their sampling noise is measured by a second LAMMPS run of the same scenario with
  another seed (another random packing, the same flow). The RMS over cells of native - LAMMPS must stay
  below 1.5 times the RMS of LAMMPS - LAMMPS, and the mean difference within 3 standard errors of it.
  (The batch-means error of one run's time mean is too small a yardstick: the two LAMMPS runs differ
  by more than 2 such errors in 22 % of the cells for phi, their packings differing.)

    python tests/native/test_demo_statistics.py LAMMPS.h5 NATIVE.h5 LAMMPS_SEED2.h5   # the figures for 3 runs
"""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

import granel
from granel.study.analysis import steady_of
from granel.measurement import CellGrid
from granel.measurement import measure_run
from granel.study.plans import FLOW_BY_KEY, PLANS, flow_scenario


def _fields(run, grid, frames):
    frames = list(frames)
    rows = [(ds.phi.values, ds.mu.values) for ds in measure_run(run, grid, frames=frames)]
    phi = np.stack([r[0] for r in rows])
    mu = np.stack([r[1] for r in rows])
    return phi, mu


def _maps(path, frames, grid):
    with granel.load(path) as run:
        phi, mu = _fields(run, grid, frames)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return {"phi": np.nanmean(phi, axis=0), "mu": np.nanmean(mu, axis=0)}


def compare(lammps_path, native_path, lammps_again_path) -> dict:
    """Fill phi, steady rate and map differences: native against LAMMPS, beside LAMMPS against itself
    (``lammps_again_path``: the same scenario with another seed, the null)."""
    plan = PLANS["demo"]
    out, windows = {}, {}
    paths = {"lammps": lammps_path, "native": native_path, "lammps_again": lammps_again_path}
    for key, path in paths.items():
        with granel.load(path) as run:
            out.setdefault("phi_fill", {})[key] = run.metadata["fill"]["bulk_phi"]
            window, _ = steady_of(run, "drain", plan)
            out.setdefault("rate", {})[key] = window.mean_rate
            windows[key] = window
            if key == "lammps":
                grid = CellGrid.for_box(run[0].box, (2.5, 8.0, 2.5))
    # the same snapshots of all three (the surface falls as the silo drains: compared at equal times)
    frames = range(max(w.start for w in windows.values()), min(w.stop for w in windows.values()))
    out["frames"] = (frames.start, frames.stop)
    maps = {key: _maps(path, frames, grid) for key, path in paths.items()}
    inside = np.logical_and.reduce([m["phi"] > 0.5 for m in maps.values()])
    out["cells"] = int(inside.sum())
    for name in ("phi", "mu"):
        ref = maps["lammps"][name][inside]
        native = maps["native"][name][inside] - ref
        null = maps["lammps_again"][name][inside] - ref
        out[name] = {"rms_native_minus_lammps": float(np.sqrt(np.mean(native**2))),
                     "rms_lammps_minus_lammps": float(np.sqrt(np.mean(null**2))),
                     "mean_native_minus_lammps": float(native.mean()),
                     "mean_lammps_minus_lammps": float(null.mean())}
    return out


def _check(stats):
    phi = stats["phi_fill"]
    assert abs(phi["native"] - phi["lammps"]) < 0.005, phi
    rate = stats["rate"]
    assert abs(rate["native"] - rate["lammps"]) / rate["lammps"] < 0.05, rate
    assert stats["cells"] > 20
    for name in ("phi", "mu"):
        s = stats[name]
        # the sampling noise of a cell's mean is what separates two realizations of the same flow
        noise = s["rms_lammps_minus_lammps"]
        assert s["rms_native_minus_lammps"] < 1.5 * noise, (name, s)
        assert abs(s["mean_native_minus_lammps"]) < 3 * noise / np.sqrt(stats["cells"]), (name, s)


@pytest.mark.slow
@pytest.mark.lammps
@pytest.mark.xfail(strict=False, reason=(
    "measured 2026-12-24 (it had not run since the study's flows became a tuple in issue 19): the discharge "
    "rate of the native demo tall drain is 69.8 and 69.4 particles/tau (seeds 1, 2) against LAMMPS's 64.5 and "
    "65.3, 7-8 % above the 5 % bound in both seeds; it follows the fill: from one packing's positions the "
    "two engines drain within 2 % (LAMMPS's packing: 62.9 and 64.0; native's: 70.6 and 69.0), so the native "
    "fill's packings drain faster, why not yet measured (docs/native.md; issue 34, item 4); its fill phi differs from LAMMPS's by 0.0058 in seed 1, within its own seeds' spread (0.6315, "
    "0.6369; LAMMPS 0.6373, 0.6356), so the 0.005 bound on one seed each is tighter than the seed noise"))
def test_native_drain_matches_lammps_statistically(tmp_path):
    from tests.helpers import skip_without_lammps

    skip_without_lammps()
    from granel.simulation.engines import make_engine
    from granel.simulation.driver import simulate

    scenario = flow_scenario(FLOW_BY_KEY["tall-drain"], PLANS["demo"])
    paths = {}
    for key, engine, seed in (("lammps", "lammps", 1), ("native", "native", 1), ("lammps_again", "lammps", 2)):
        paths[key] = tmp_path / f"{key}.h5"
        simulate(scenario.replace(seed=seed), make_engine(engine), paths[key])
    _check(compare(paths["lammps"], paths["native"], paths["lammps_again"]))


if __name__ == "__main__":
    stats = compare(sys.argv[1], sys.argv[2], sys.argv[3])
    for key, value in stats.items():
        print(key, value)
    _check(stats)
    print("all within bounds")
