"""The native engine is bitwise deterministic: across runs, thread counts, split advances and a resume."""

from __future__ import annotations

from importlib.resources import files

import numpy as np

import granel
from granel.model.contact_law import HookeanHistory
from granel.model.geometry import SlitSilo
from granel.simulation.engines.native import NativeEngine


def _engine(threads=1):
    with granel.load(files("granel") / "data/example-push.h5") as run:
        frame = run[0]
    rng = np.random.default_rng(5)
    engine = NativeEngine(threads=threads)
    engine.build(SlitSilo(width=10.0, depth=8.0, slit_width=6.0), HookeanHistory(), dt=1e-4, bottom=-10.0, top=60.0)
    engine.insert(frame.x, 2.0 * rng.standard_normal(frame.x.shape), rng.standard_normal(frame.x.shape),
                  diameter=1.0, density=6.0 / np.pi)
    engine.remove_part("slit")
    return engine


def _state(engine):
    s = engine.s
    order = np.argsort(s.ids)
    return np.concatenate([s.x[order], s.v[order], s.omega[order], s.f[order], s.torque[order]], axis=1)


def test_two_runs_and_thread_counts_are_bitwise_equal():
    states = []
    for threads in (1, 1, 2):
        engine = _engine(threads)
        engine.advance(600)
        assert engine.rebuilds >= 2, "the lists were rebuilt (history carried) during the run"
        states.append(_state(engine))
        engine.close()
    assert np.array_equal(states[0], states[1])
    assert np.array_equal(states[0], states[2])


def test_split_advance_and_resume_are_bitwise_equal(tmp_path):
    whole = _engine()
    whole.advance(600)
    split = _engine()
    split.advance(250)
    split.delete_below(-100.0)  # deletes nothing: changes nothing
    saved = split.save(tmp_path / "state.npz")
    split.close()
    resumed = NativeEngine(threads=1)
    resumed.restore(tmp_path / "state.npz", SlitSilo(width=10.0, depth=8.0, slit_width=6.0), HookeanHistory(),
                    dt=1e-4, state=saved)
    resumed.refresh()  # nothing changed since the last evaluation: a no-op
    resumed.advance(100)
    resumed.advance(250)
    assert resumed.step == whole.step == 600
    assert np.array_equal(_state(resumed), _state(whole))
    a, b = resumed.snapshot(0.06), whole.snapshot(0.06)
    ka = np.lexsort((a.ids[a.contacts.j], a.ids[a.contacts.i]))
    kb = np.lexsort((b.ids[b.contacts.j], b.ids[b.contacts.i]))
    assert np.array_equal(a.contacts.force[ka], b.contacts.force[kb])


def test_pass_one_chunks_of_equal_work_cover_every_row_and_change_nothing():
    """cpu.work_bounds splits pass 1's rows by their pairs' work; any split gives the same forces, bit for bit."""
    from granel.simulation.engines.native import cpu

    engine = _engine()
    engine.advance(300)  # histories and touching pairs
    s = engine.s
    touching_first_half = s.ptouch[:s.pair_start[s.n // 2]].sum() / s.ptouch.sum()
    results = []
    for chunks in (1, 2, 3, 7):
        bounds = cpu.work_bounds(s.pair_start, s.owner, s.ptouch, chunks)
        assert bounds[0] == 0 and bounds[-1] == s.n and len(bounds) == chunks + 1
        assert np.all(np.diff(bounds) >= 0)
        cost = 1 + np.diff(s.pair_start) + cpu.TOUCHING_WEIGHT * np.bincount(s.owner[s.ptouch], minlength=s.n)
        per_chunk = [cost[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:])]
        assert max(per_chunk) - min(per_chunk) <= 2 * cost.max(), "equal work, to one row's cost"
        if chunks == 2 and abs(touching_first_half - 0.5) > 0.05:
            assert abs(bounds[1] - s.n // 2) > 0, "an uneven packing is not split at its middle row"
        hist, ptouch, f, torque = s.hist.copy(), s.ptouch.copy(), np.zeros_like(s.f), np.zeros_like(s.torque)
        pforce, ptorque = np.zeros_like(s.pforce), np.zeros_like(s.ptorque)
        cpu.pair_forces(s.x, s.v, s.omega, s.radius, s.mass, s.kind, s.pair_start, s.pair_j, hist, pforce, ptorque,
                        ptouch, s.rev_slot, s.params, np.bool_(True), f, torque, bounds)
        results.append(np.concatenate([hist.ravel(), pforce.ravel(), ptorque.ravel(), f.ravel(), torque.ravel()]))
    assert all(np.array_equal(results[0], r) for r in results[1:])
    assert cpu.work_bounds(np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0, np.bool_), 2).tolist() == [0, 0, 0]
