"""Particle identity: an id names one particle for the whole run, through deletion, insertion, resume and MPI.

The defect this guards against: LAMMPS's ``delete_atoms`` renumbers every
atom (``compress yes``) even when it deletes nothing, so consecutive
snapshots of a drainage matched by id paired unrelated particles (median
displacement 1-6 d per 0.2 tau on the demo tall silo). Here a particle's
displacement between snapshots must match the trapezoid of its velocities,
and the particles that vanish must be exactly those that had fallen 2d
below the base. Measured on the LAMMPS engine (1,000 particles, 0.2 tau
between snapshots): median displacement 0.01-0.1 d, 99th percentile of
|dx - (v_a + v_b) dt / 2| 0.007-0.05 d, largest 0.18 d; with the ids
renumbered the median displacement is 1-6 d.
"""

from __future__ import annotations

import numpy as np
import pytest

import granel
from granel.model.flows import BELOW_BASE
from granel.simulation.driver import simulate
from granel.simulation.engines import make_engine

from .conftest import consecutive, match_by_id, simulate_until_crash, tiny_drain

pytestmark = pytest.mark.engine


def identity_report(path):
    """Per interval: (time, median |dx|, max |dx - (v_a + v_b)/2 dt|, the ids gone, the ids that should be gone)."""
    rows = []
    with granel.load(path) as run:
        for a, b in consecutive(run):
            ra, rb = match_by_id(a, b)
            dt = b.time - a.time
            dx = b.box.minimum_image(b.x[rb] - a.x[ra])
            trapezoid = 0.5 * (a.v[ra] + b.v[rb]) * dt
            err = np.linalg.norm(dx - trapezoid, axis=1)
            gone = np.setdiff1d(a.ids, b.ids)
            new = np.setdiff1d(b.ids, a.ids)
            left = np.sort(a.ids[a.x[:, 2] < -BELOW_BASE])
            rows.append({"t": b.time, "median_dx": float(np.median(np.linalg.norm(dx, axis=1))),
                         "p99_err": float(np.percentile(err, 99)), "max_err": float(err.max()),
                         "gone": gone, "left": left, "new": new})
    return rows


def assert_identity(path):
    rows = identity_report(path)
    assert rows, "the run has fewer than two frames"
    for r in rows:
        assert r["new"].size == 0, f"t = {r['t']:.2f}: particles appeared during the flow: {r['new'][:5]}"
        assert np.array_equal(r["gone"], r["left"]), (
            f"t = {r['t']:.2f}: the particles that vanished ({r['gone'][:5]}...) are not those that had left "
            f"through the slit ({r['left'][:5]}...)")
        assert r["median_dx"] < 0.25, f"t = {r['t']:.2f}: median displacement {r['median_dx']:.3f} d per snapshot"
        assert r["p99_err"] < 0.1, f"t = {r['t']:.2f}: displacements disagree with velocities ({r['p99_err']:.3f} d)"
        assert r["max_err"] < 0.5, f"t = {r['t']:.2f}: a particle jumped {r['max_err']:.3f} d off its velocity"
    return rows


def test_ids_follow_particles_in_a_drainage(drain):
    rows = assert_identity(drain["out"])
    with granel.load(drain["out"]) as run:
        counts = [len(f) for f in run]
    assert counts[-1] < counts[0], "particles must leave through the slit for the check to mean anything"
    assert sum(r["gone"].size for r in rows) > 10


def test_deleted_are_those_that_crossed_the_base(drain):
    """The driver's count of deletions equals the particles each snapshot showed 2d below the base."""
    with granel.load(drain["out"]) as run:
        below = sum(int(np.sum(f.x[:, 2] < -BELOW_BASE)) for f in run)
        first, last = run[0], run[-1]
    assert drain["summary"].deleted == below
    assert len(first) - len(last) == below - int(np.sum(last.x[:, 2] < -BELOW_BASE))
    assert np.all(np.abs(first.x[:, 0]) < 5.0)


def test_fill_gives_unique_positive_ids(drain):
    with granel.load(drain["out"]) as run:
        ids = np.sort(run[0].ids)
    assert ids.size == 1000 and np.unique(ids).size == 1000 and ids[0] >= 1


def test_first_flow_frame_is_the_packing(engine_name, drain, tmp_path):
    """A flow started from a run's packing begins exactly where that run's flow began."""
    out = tmp_path / "again.h5"
    simulate(tiny_drain(), make_engine(engine_name), out, packing=drain["packing"], until=0.2)
    with granel.load(out) as again, granel.load(drain["out"]) as ref:
        a, b = again[0], ref[0]
    assert a.time == b.time == 0.0
    ra, rb = match_by_id(a, b)
    assert len(ra) == len(a) == len(b)
    assert np.array_equal(a.x[ra], b.x[rb])
    assert np.array_equal(a.v[ra], b.v[rb])


def test_ids_follow_particles_across_a_resume(engine_name, drain, tmp_path, monkeypatch):
    out = tmp_path / "crash.h5"
    scenario = tiny_drain()
    # frames 0 .. 1.4 written; dies while writing t = 1.6
    simulate_until_crash(monkeypatch, 8, scenario, engine_name, out, packing=drain["packing"])
    with granel.load(out) as run:
        assert np.allclose(run.times, np.arange(8) * 0.2)
    simulate(scenario, make_engine(engine_name), out, resume=True)
    with granel.load(out) as run:
        assert np.allclose(run.times, np.arange(16) * 0.2), "no gap and no duplicate"
    rows = assert_identity(out)
    assert sum(r["gone"].size for r in rows[7:]) > 0, "deletions after the resume"


def test_ids_follow_particles_on_two_mpi_ranks(drain_mpi):
    assert_identity(drain_mpi["out"])
    with granel.load(drain_mpi["out"]) as run:
        assert run.metadata["mpi_ranks"] == 2
        assert len(run[-1]) < len(run[0])
    assert "on 2 MPI ranks" in drain_mpi["stdout"], "only rank 0 reports"
    assert drain_mpi["stdout"].count("wrote ") == 1


def test_tracers_on_a_drainage_start_at_zero_strain_and_grow_smoothly(drain, tmp_path):
    """The Lagrangian elements of a real drainage: small fit residuals at first, |E| from 0, no jumps.

    With the ids renumbered (the defect) the residual was 6 d and |E| 2-5 from the first snapshot on.
    """
    from granel.cli import main

    fields, tracers = tmp_path / "f.nc", tmp_path / "t.nc"
    assert main(["measure", str(drain["out"]), "--out", str(fields), "-q"]) == 0
    assert main(["tracers", str(drain["out"]), "--fields", str(fields), "--out", str(tracers), "-q"]) == 0
    import xarray as xr

    with xr.open_dataset(tracers) as ds:
        alive = ds.alive.values.astype(bool)
        residual, strain = ds.fit_residual.values, ds.E_norm.values
    assert alive[:, 1].sum() >= 2
    assert np.all(strain[:, 0] < 1e-9), "zero strain at the start"
    assert np.nanmax(np.where(alive[:, 1], residual[:, 1], np.nan)) < 0.05, "residual a small fraction of d"
    jumps = np.abs(np.diff(np.where(alive, strain, np.nan), axis=1))
    assert np.nanmax(jumps) < 0.1, "|E| grows smoothly (per 0.2 tau)"
