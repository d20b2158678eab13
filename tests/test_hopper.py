"""The wedge hopper end to end: ``granel run`` of the preset at a tiny size, then ``granel study`` on it.

Checks what the hopper's physics says, not only that the commands finish: particles drain, and only
through the slit; none passes through the inclined walls (every centre stays at least its radius, less
0.01d of overlap, inside the container); the run keeps its container (the inclined walls) and the study
reads it: the packing fraction of the cells cut by the inclined walls is that of a packing (0.45 to
0.7), not the half of it that counting the walls' solid as space would give. About 60-90 s (LAMMPS, or
the native engine where LAMMPS is missing).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import granel
from granel.cli import main
from granel.files.fields import load_fields
from granel.model.scenario import preset

pytestmark = pytest.mark.slow


def _engine() -> str:
    try:
        import lammps  # noqa: F401
    except ImportError:
        return "native"
    return "lammps"


def test_wedge_hopper_runs_drains_and_is_studied(tmp_path):
    scenario = preset("wedge-hopper", "demo").replace(
        geometry__width=10.0, geometry__n_particles=700, geometry__fill_top=40.0, protocol__max_settle_time=15.0,
        protocol__flow_time=5.0)
    toml = scenario.save(tmp_path / "hopper.toml")
    run_file = tmp_path / "hopper.h5"
    with _quiet():
        assert main(["run", str(toml), "--engine", _engine(), "--out", str(run_file), "--quiet"]) == 0
    walls = scenario.container()
    with granel.load(run_file) as run:
        counts = np.asarray(run.particle_counts)
        assert counts[0] == 700 and counts[-1] < 650, counts  # it drains
        assert run.metadata["container"]["walls"], "the run keeps its inclined walls"
        for frame in run:
            assert np.min(walls.clearance(frame.x) - frame.radius) > -0.01, frame.time
            below = frame.x[:, 2] < -frame.radius
            assert np.all(np.abs(frame.x[below, 0]) < 3.0 + frame.radius[below]), frame.time
    out = tmp_path / "study"
    assert main(["study", str(run_file), "--out", str(out), "--quiet"]) == 0
    assert "prism hopper_left" in (out / "report.md").read_text()
    assert json.loads((out / "numbers.json").read_text())
    cells = load_fields(out / "measure" / "cells.nc")
    phi = cells["phi"].isel(time=0)
    x, z = np.meshgrid(cells.x.values, cells.z.values, indexing="ij")
    # cells whose centre lies outside the walls' solids but that the inclined walls cut, in the packing
    cut = (walls.in_solid(x - 1.25, z - 1.25) | walls.in_solid(x + 1.25, z - 1.25)) & ~walls.in_solid(x, z) \
        & (z > 1.25) & (z < 5.0)
    values = phi.mean("y").values[cut]
    assert len(values) >= 2
    assert np.all((values > 0.45) & (values < 0.7)), values


class _quiet:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.filterwarnings("ignore", message="the packing did not settle")

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
