"""The field registry: every field has one row, and every consumer of fields follows it."""

from __future__ import annotations

import numpy as np
import pytest

import granel
from granel.measurement import registry
from granel.measurement.registry import FIELD, FIELDS, Field
from tests.helpers import make_frame


@pytest.fixture(scope="module")
def frames():
    """Three frames of a sheared box of particles, the second with one cell too sparse for a gradient."""
    rng = np.random.default_rng(7)
    box = granel.Box([0, 0, 0], [10, 8, 10], (False, True, False))
    out = []
    for k in range(3):
        x = rng.uniform(box.lo, box.hi, (1500, 3))
        if k == 1:  # leave cell (0, 0, 0) with two particles: no velocity gradient there in this frame
            inside = (x[:, 0] < 2.5) & (x[:, 2] < 2.5)
            x = np.concatenate([x[~inside], x[inside][:2]])
        v = np.zeros_like(x)
        v[:, 0] = 0.1 * x[:, 2] + rng.normal(0, 0.01, len(x))
        out.append(make_frame(x, v, box, time=0.2 * k))
    return out


def test_a_measured_dataset_holds_every_field_as_its_row_says(frames):
    ds = granel.measure(frames[0], granel.CellGrid.for_box(frames[0].box))
    assert list(ds.data_vars) == [f.name for f in FIELDS]
    for f in FIELDS:
        assert ds[f.name].dims == ("x", "y", "z") + f.dims, f.name
        assert ds[f.name].attrs == {"units": f.units, "long_name": f.long_name}, f.name


def test_a_window_combines_each_measured_field_by_its_rule(frames):
    grid = granel.CellGrid.for_box(frames[0].box)
    each = [granel.measure(f, grid) for f in frames]
    avg = granel.time_average(each)
    assert [n for n in avg.data_vars if n != "n_kinematic_frames"] == [f.name for f in FIELDS]
    stacked = {f.name: np.stack([d[f.name].values for d in each]) for f in FIELDS if f.measured}
    assert not bool(each[1].kinematics_valid[0, 0, 0]), "the sparse cell has no gradient in frame 1"
    for f in FIELDS:
        if not f.measured:
            continue
        a = stacked[f.name]
        if f.window == "mean":
            want = a.mean(axis=0)
        elif f.window == "mean where measured":
            want = np.nanmean(a, axis=0)
        elif f.window == "rms where measured":
            want = np.sqrt(np.nanmean(a * a, axis=0))
        else:
            want = (a > 0).any(axis=0)
        np.testing.assert_allclose(avg[f.name].values, want, rtol=1e-12, err_msg=f.name)
    # derived fields are derived from the averages, never averaged: |D0| of the mean L
    D0 = avg.L.values + np.swapaxes(avg.L.values, -1, -2)
    D0 = 0.5 * D0 - np.trace(0.5 * D0, axis1=-2, axis2=-1)[..., None, None] / 3 * np.eye(3)
    np.testing.assert_allclose(avg.D0_norm.values, np.linalg.norm(D0, axis=(-2, -1)), rtol=1e-12)
    assert not np.allclose(avg.D0_norm.values, np.mean([d.D0_norm.values for d in each], axis=0), rtol=1e-6)


def test_every_consumer_reads_the_registry():
    from granel.measurement import per_particle as particles
    from granel.lagrangian import tracers
    from granel.plotting import MAPS

    assert tracers.SAMPLED == tuple(f.name for f in FIELDS if f.tracer)
    assert particles.CELL_FIELDS == tuple(f.name for f in FIELDS if f.dump_column)
    assert particles.CELL_COLUMNS == tuple(f.dump_column for f in FIELDS if f.dump_column)
    assert set(MAPS) == {f.name for f in FIELDS if f.colour_map}
    assert granel.measurement.VARIABLES == {f.name: (f.units, f.long_name) for f in FIELDS}
    assert granel.measurement.PRIMARY == tuple(f.name for f in FIELDS if f.measured)
    for name in (*tracers.SAMPLED, *particles.CELL_FIELDS, *MAPS):
        assert name in FIELD, f"a consumer names {name!r}, which has no registry row"


def test_a_bad_row_is_refused():
    with pytest.raises(ValueError, match="window"):
        Field("x", "1", "x", measured=True, window="median")
    with pytest.raises(ValueError, match="measured field"):
        Field("x", "1", "x", measured=True)  # a measured field needs its window rule
    with pytest.raises(ValueError, match="scalar"):
        Field("x", "1", "x", ("i",), tracer=True)
    assert set(registry.WINDOW_RULES) >= {f.window for f in FIELDS}


def test_cells_and_blocks_from_one_pass_are_bitwise_those_of_separate_calls(frames):
    """Measurement computes the cell sums once and makes every element size from them."""
    grid = granel.CellGrid.for_box(frames[0].box)
    cells, boxes = granel.Measurement(grid, blocks=(None, (2, 1, 2))).compute(frames[0])
    for got, kwargs in ((cells, {}), (boxes, {"block": (2, 1, 2)})):
        want = granel.measure(frames[0], grid, **kwargs)
        assert got.identical(want)
    series = granel.Measurement(grid, blocks=(None, (2, 1, 2))).run(frames)
    assert [ds.sizes["time"] for ds in series] == [3, 3]
    assert series[1].isel(time=2).drop_vars("time").equals(granel.measure(frames[2], grid, block=(2, 1, 2)))
    np.testing.assert_array_equal(series[0].time.values, [0.0, 0.2, 0.4])


def _block_disagreements(frame) -> list[str]:
    """The fields of ``frame`` on blocks of 2 x 1 x 2 study cells that differ from the same fields
    measured directly on 5d x 8d x 5d cells (every field the measurement gives, from the registry)."""
    grid = granel.CellGrid.for_box(frame.box)
    blocks = granel.measure(frame, grid, block=(2, 1, 2))
    direct = granel.measure(frame, granel.CellGrid.for_box(frame.box, cell=(5.0, 8.0, 5.0)))
    nx, nz = blocks.sizes["x"], blocks.sizes["z"]
    direct = direct.isel(x=slice(0, nx), z=slice(0, nz))  # the blocks leave out a last odd cell
    names = [f.name for f in FIELDS if f.name in blocks.data_vars]
    assert len(names) == len(FIELDS) - sum(f.name not in blocks.data_vars for f in FIELDS)
    # an element at rest has a deformation rate of rounding noise (1e-18 /tau): its principal directions
    # (and the angles from them) are noise, compared only where D0 is above 1e-6 of its largest
    d0 = np.linalg.norm(direct["D0"].values, axis=(-2, -1))
    moving = d0 > 1e-6 * np.nanmax(d0)
    bad = []
    for name in names:
        a, b = blocks[name].values, direct[name].values
        if a.dtype == bool or b.dtype == bool:
            same = np.array_equal(a, b)
        else:
            if "dir" in name or "angle" in name:
                a, b = a[moving], b[moving]
            scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 1.0
            same = np.allclose(a, b, rtol=1e-9, atol=1e-9 * max(scale, 1e-300), equal_nan=True)
        if not same:
            bad.append(name)
    return bad


def test_every_field_on_blocks_equals_the_field_measured_on_larger_cells():
    """Each sum declares how a block combines it (granel.measurement.elements.combine); on a LAMMPS
    frame (the bundled example, its last snapshot) every field of the registry measured on 2 x 1 x 2
    blocks equals the same field measured directly on 5d cells, so a sum whose rule is forgotten or
    wrong fails here."""
    from importlib import resources

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            frame = run[len(run) - 1]
    assert len(frame.contacts) > 100
    assert _block_disagreements(frame) == []


def test_a_forgotten_combine_rule_is_caught(monkeypatch):
    """The check above fails where a sum's rule is wrong (the positions' first moment declared additive:
    every block's centroid, so its velocity gradient, is off), and a sum without a declared rule is
    refused when the rules are read (block_sums then has nothing to leave at 0)."""
    from importlib import resources
    from dataclasses import make_dataclass

    from granel.measurement import elements

    wrong = tuple((name, {"combine": "additive"} if name == "s_x" else rule) for name, rule in elements.SUMS)
    monkeypatch.setattr(elements, "SUMS", wrong)
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            frame = run[len(run) - 1]
    bad = _block_disagreements(frame)
    assert "L" in bad and "D0" in bad
    bare = make_dataclass("Sums", [("centres", tuple), ("size", object), ("count", object)])
    monkeypatch.setattr(elements, "ElementSums", bare)
    with pytest.raises(TypeError, match="count declares no combine rule"):
        elements._declared_sums()
