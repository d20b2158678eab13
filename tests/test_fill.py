"""The fast fill makes the same packing as the rain fill (demo tall silo, seed 1, LAMMPS on 2 ranks).

Measured with benchmarks/bench_fill.py (docs/reproduce.md, "Fill protocols"): over seeds 1 and 2, rain
gave bulk phi 0.6361 and 0.6352, coordination number 6.045 and 6.043, <n_z^2> 0.327 and 0.338; fast
gave 0.6348 and 0.6394, 6.016 and 6.013, 0.340 and 0.344. The bounds below are the study's phi of
0.635 +- 0.003 and about twice the seed-to-seed spreads of Z (0.02) and <n_z^2> (0.011), so a protocol
that makes a less connected or more anisotropic packing (friction restored while the frictionless
packing still rearranges: Z 5.4-5.8, docs/reproduce.md) fails.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

import granel
from granel.measurement import packing_structure
from tests.helpers import skip_without_lammps

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def packings(tmp_path_factory):
    skip_without_lammps()
    out = {}
    folder = tmp_path_factory.mktemp("fills")
    for fill in ("rain", "fast"):
        run = folder / f"{fill}.h5"
        subprocess.run([sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", "demo", "--fill", fill,
                        "--until", "0", "--np", "2", "--quiet", "--out", str(run)], check=True)
        with granel.load(run) as r:
            out[fill] = packing_structure(r[-1]), r.metadata["fill"]
    return out


def test_both_fills_reach_the_studys_packing_fraction(packings):
    for fill, (structure, record) in packings.items():
        assert record["settled"], fill
        assert structure["phi"] == pytest.approx(0.635, abs=0.003), fill


def test_fast_fill_makes_the_same_contact_network(packings):
    rain, fast = packings["rain"][0], packings["fast"][0]
    assert fast["Z"] == pytest.approx(rain["Z"], abs=0.04)
    assert fast["nz2"] == pytest.approx(rain["nz2"], abs=0.022)
    assert fast["nx2"] == pytest.approx(rain["nx2"], abs=0.022)
    assert rain["rattlers"] < 0.02 and fast["rattlers"] < 0.02


def test_fast_fill_takes_fewer_steps(packings):
    rain, fast = packings["rain"][1], packings["fast"][1]
    # the fast fill settles on a time step twice the scenario's: fewer steps even where it takes more tau
    assert fast["settle_time"] / 2.0 < rain["settle_time"]
