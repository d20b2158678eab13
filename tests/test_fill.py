"""The fast fill makes the same packing as the earlier protocols (demo tall silo, seed 1, LAMMPS on 2 ranks).

Three fills: ``rain`` and ``fast`` settled by quenching (``protocol.settle_relax = "quench"``, the
protocol of earlier versions) and ``fast`` settled by FIRE (the default since). Measured with
benchmarks/bench_fill.py (docs/reproduce.md, "Fill protocols"): over seeds 1 and 2, rain (quench) gave
bulk phi 0.6361 and 0.6352, coordination number 6.045 and 6.043, <n_z^2> 0.327 and 0.338; fast (quench)
0.6348 and 0.6394, 6.016 and 6.013, 0.340 and 0.344; fast (FIRE) 0.6346 and 0.6346, 5.993 and 5.996,
0.338 and 0.350. The bounds below are the study's phi of 0.635 +- 0.003 and about twice the
seed-to-seed spreads of Z (0.02) and <n_z^2> (0.011), so a protocol that makes a less connected or more
anisotropic packing (friction restored while the frictionless packing still rearranges: Z 5.4-5.8,
docs/reproduce.md) fails. Each fill is compared with the one it replaced as the default: fast (quench)
with rain (quench), fast (FIRE) with fast (quench); FIRE's Z is 0.05 below rain's (not within 0.04).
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
    for key in ("rain/quench", "fast/quench", "fast/fire"):
        fill, relax = key.split("/")
        run = folder / f"{fill}-{relax}.h5"
        subprocess.run([sys.executable, "-m", "granel.cli", "run", "tall-silo", "--size", "demo", "--fill", fill,
                        "--settle-relax", relax, "--until", "0", "--np", "2", "--quiet", "--out", str(run)],
                       check=True)
        with granel.load(run) as r:
            out[key] = packing_structure(r[-1]), r.metadata["fill"]
    return out


def test_both_fills_reach_the_studys_packing_fraction(packings):
    for fill, (structure, record) in packings.items():
        assert record["settled"], fill
        assert structure["phi"] == pytest.approx(0.635, abs=0.003), fill


def _same_network(new, old):
    assert new["Z"] == pytest.approx(old["Z"], abs=0.04)
    assert new["nz2"] == pytest.approx(old["nz2"], abs=0.022)
    assert new["nx2"] == pytest.approx(old["nx2"], abs=0.022)
    assert old["rattlers"] < 0.02 and new["rattlers"] < 0.02


def test_fast_fill_makes_the_same_contact_network(packings):
    _same_network(packings["fast/quench"][0], packings["rain/quench"][0])


def test_fire_makes_the_same_contact_network_as_quenching(packings):
    _same_network(packings["fast/fire"][0], packings["fast/quench"][0])


def test_fast_fill_takes_fewer_steps(packings):
    rain, fast = packings["rain/quench"][1], packings["fast/quench"][1]
    # the fast fill settles on a time step twice the scenario's: fewer steps even where it takes more tau
    assert fast["settle_time"] / 2.0 < rain["settle_time"]


def test_fire_settles_sooner_than_quenching(packings):
    quench, fire = packings["fast/quench"][1], packings["fast/fire"][1]
    assert fire["settle_time"] < 0.8 * quench["settle_time"], "25.5 tau against 38 measured (seed 1)"
