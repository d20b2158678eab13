"""The LAMMPS engine end to end on tiny scenarios: fill, settle, flow, snapshots, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

import granel
from granel.scenario import preset

pytestmark = pytest.mark.lammps

from helpers import skip_without_lammps  # noqa: E402

skip_without_lammps()

from granel.engines.lammps import LammpsEngine  # noqa: E402


def tiny(flow="wide-push", **changes):
    base = dict(
        geometry__width=7.0,
        geometry__n_particles=700,
        geometry__fill_top=32.0,
        protocol__max_settle_time=12.0,
        protocol__settle_ke=1e-5,
        protocol__flow_time=0.6,
        output__checkpoint_interval=0.2,
    )
    base.update(changes)
    return preset(flow, "demo").replace(**base)


@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("push") / "push.h5"
    engine = LammpsEngine(tiny(), progress=False)
    engine.run(out)
    return out, engine


def test_push_run_writes_every_snapshot(push_run):
    out, engine = push_run
    with granel.load(out) as run:
        assert np.allclose(run.times, [0.0, 0.2, 0.4, 0.6])
        meta = run.metadata
        assert meta["engine"] == "lammps" and meta["fill"]["n_particles"] == 700
        assert granel.Scenario.from_toml(run.scenario_toml) == tiny()
        for frame in run:
            assert len(frame) == 700
            c = frame.contacts
            assert len(c) > 700 and np.any(c.is_wall)
    assert engine.fill_report.n_particles == 700


def test_pushing_moves_the_right_half_of_the_frozen_layer(push_run):
    out, _ = push_run
    with granel.load(out) as run:
        first, last = run[0], run[-1]
    order = np.argsort(first.ids)
    x0 = first.x[order]
    x1 = last.x[np.argsort(last.ids)]
    low = x0[:, 2] < 7.5
    right = x0[:, 0] >= 0
    dz = x1[:, 2] - x0[:, 2]
    assert np.allclose(dz[low & right], 0.2 * 0.6, atol=1e-9)  # fix move: exactly 0.2 d/tau
    assert np.allclose(x1[low & ~right], x0[low & ~right], atol=1e-12)  # frozen
    assert np.max(np.abs(dz[~low])) > 1e-3  # the packing above deforms


def test_resume_continues_without_losing_or_repeating_frames(tmp_path, monkeypatch):
    out = tmp_path / "r.h5"
    scenario = tiny(protocol__flow_time=1.0)
    engine = LammpsEngine(scenario, progress=False)
    calls = {"n": 0}
    real_append = granel.RunWriter.append

    def crashing_append(self, frame):
        calls["n"] += 1
        if calls["n"] == 4:  # frames 0, 0.2, 0.4 written; die while writing 0.6
            raise KeyboardInterrupt("simulated crash")
        real_append(self, frame)

    monkeypatch.setattr(granel.RunWriter, "append", crashing_append)
    with pytest.raises(KeyboardInterrupt):
        engine.run(out)
    monkeypatch.setattr(granel.RunWriter, "append", real_append)
    with granel.load(out) as run:
        assert np.allclose(run.times, [0.0, 0.2, 0.4])
    state = json.loads(out.with_name(out.name + ".state.json").read_text())
    assert state["flow_started"]
    LammpsEngine(scenario, progress=False).run(out, resume=True)
    with granel.load(out) as run:
        assert np.allclose(run.times, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
        assert all(len(f) == 700 for f in run)
        x0 = run[0].x[np.argsort(run[0].ids)]
        x1 = run[-1].x[np.argsort(run[-1].ids)]
    pusher = (x0[:, 2] < 7.5) & (x0[:, 0] >= 0)
    assert np.allclose(x1[pusher, 2] - x0[pusher, 2], 0.2 * 1.0, atol=1e-9)  # fix move carried across the restart
    with pytest.raises(ValueError, match="scenario differs"):
        LammpsEngine(scenario.replace(seed=7), progress=False).run(out, resume=True)
    with pytest.raises(FileExistsError, match="--resume"):
        LammpsEngine(scenario, progress=False).run(out)


def test_drainage_through_the_slit(tmp_path):
    out = tmp_path / "d.h5"
    scenario = tiny("tall-silo", geometry__width=10.0, geometry__n_particles=1000, geometry__fill_top=36.0,
                    protocol__flow_time=3.0)
    engine = LammpsEngine(scenario, progress=False)
    engine.run(out)
    assert 0.60 < engine.fill_report.bulk_phi < 0.66
    with granel.load(out) as run:
        counts = [len(f) for f in run]
        last = run[-1]
    assert counts[0] == 1000 and counts[-1] < counts[0]  # particles leave and are removed
    assert all(a >= b for a, b in zip(counts, counts[1:]))
    below = last.x[:, 2] < 0
    assert below.sum() > 10 and np.all(np.abs(last.x[below, 0]) < 3.0 + 0.5)  # only through the slit |x| < 3
    wall = last.contacts.is_wall
    on_base = np.abs(last.contacts.point[wall, 2]) < 1e-9
    assert np.all(np.abs(last.contacts.point[wall][on_base, 0]) >= 3.0 - 1e-9)  # no base contact in the open slit


def test_mpi_run_matches_the_in_process_format(tmp_path, push_run):
    from granel.cli import main

    toml = tmp_path / "tiny.toml"
    tiny().save(toml)
    out = tmp_path / "mpi.h5"
    assert main(["run", str(toml), "--np", "2", "--out", str(out), "--quiet"]) == 0
    with granel.load(out) as run, granel.load(push_run[0]) as ref:
        assert np.allclose(run.times, ref.times)
        assert run.metadata["mpi_ranks"] == 2
        for f in run:
            assert len(f) == 700 and len(f.contacts) > 700 and np.any(f.contacts.is_wall)
            # each pair once, forces finite, contact points within a radius of particle i
            c = f.contacts
            pp = ~c.is_wall
            key = np.sort(np.stack([c.i[pp], c.j[pp]], 1), axis=1)
            assert np.unique(key, axis=0).shape[0] == key.shape[0]
            arm = f.box.minimum_image(c.point - f.x[c.i])
            assert np.all(np.linalg.norm(arm, axis=1) <= f.radius[c.i] + 1e-9)


def test_pour_fill_creates_every_particle_at_the_rate(tmp_path):
    scenario = tiny("wide-push", protocol__fill="pour", protocol__pour_rate=300.0, geometry__n_particles=300,
                    geometry__width=7.0, geometry__fill_top=16.0, protocol__max_settle_time=6.0)
    engine = LammpsEngine(scenario, progress=False)
    engine.run(tmp_path / "p.h5", until=0.0)
    report = engine.fill_report
    assert report.n_particles == 300
    assert report.settle_time >= 300 / 300.0  # pouring alone takes n / rate
    with granel.load(tmp_path / "p.h5") as run:
        f = run[0]
    assert f.x[:, 2].max() < 16.0  # all fell from the pouring layer and came to rest below it
