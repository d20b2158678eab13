"""Least-squares velocity gradient per element."""

import numpy as np
import pytest

import granel
from tests.helpers import make_frame


def affine_frame(rng, L, v0, n=4000):
    box = granel.Box([-10, 0, 0], [10, 8, 20], (False, True, False))
    x = rng.uniform(box.lo, box.hi, (n, 3))
    v = (x - 3.0) @ L.T + v0
    return make_frame(x, v, box), box


def test_affine_field_recovered_to_round_off():
    rng = np.random.default_rng(3)
    L = rng.normal(size=(3, 3))
    f, box = affine_frame(rng, L, np.array([0.1, -0.2, 0.3]))
    for kwargs in ({}, {"block": (2, 1, 2)}, {"block": (2, 1, 2), "block_stride": (1, 1, 1)}):
        ds = granel.measure(f, granel.CellGrid.for_box(box), **kwargs)
        assert bool(ds.kinematics_valid.all())
        assert np.max(np.abs(ds.L.values - L)) < 1e-12
        D = 0.5 * (L + L.T)
        D0 = D - np.trace(D) / 3 * np.eye(3)
        assert np.allclose(ds.D0.values, D0, atol=1e-12)
        assert np.allclose(ds.D0_norm.values, np.linalg.norm(D0), rtol=1e-12)
        assert np.allclose(ds.gamma_dot.values, np.sqrt(2) * np.linalg.norm(D0), rtol=1e-12)


def test_mean_velocity_is_cell_average():
    rng = np.random.default_rng(4)
    f, box = affine_frame(rng, np.zeros((3, 3)), np.zeros(3), n=500)
    f = make_frame(f.x, rng.normal(size=(500, 3)), box)
    grid = granel.CellGrid.for_box(box)
    ds = granel.measure(f, grid)
    k = np.floor((f.x[:, [0, 2]] - box.lo[[0, 2]]) / 2.5).astype(int)
    sel = (k[:, 0] == 3) & (k[:, 1] == 5)
    assert np.allclose(ds.v0.values[3, 0, 5], f.v[sel].mean(axis=0), rtol=1e-13)
    assert int(ds.n_particles.values[3, 0, 5]) == sel.sum()


def test_rigid_rotation_has_no_deformation_rate():
    rng = np.random.default_rng(5)
    w = np.array([0.3, -1.1, 0.7])
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    f, box = affine_frame(rng, W, np.array([1.0, 0, 0]))
    ds = granel.measure(f, granel.CellGrid.for_box(box))
    assert np.max(np.abs(ds.D.values)) < 1e-12
    assert np.max(np.abs(ds.L.values - W)) < 1e-12


def test_degenerate_cells_are_nan_never_garbage():
    box = granel.Box([0, 0, 0], [7.5, 8, 2.5], (False, True, False))
    rng = np.random.default_rng(6)
    few = rng.uniform([0.2, 0, 0.2], [2.3, 8, 2.3], (3, 3))  # 3 particles: too few
    plane = np.column_stack([rng.uniform(2.7, 4.8, 20), rng.uniform(0, 8, 20), np.full(20, 1.25)])  # coplanar
    good = rng.uniform([5.1, 0, 0.1], [7.4, 8, 2.4], (20, 3))
    x = np.vstack([few, plane, good])
    v = rng.normal(size=(len(x), 3))
    ds = granel.measure(make_frame(x, v, box), granel.CellGrid.for_box(box))
    valid = ds.kinematics_valid.values[:, 0, 0]
    assert valid.tolist() == [0, 0, 1]
    assert ds.n_particles.values[:, 0, 0].tolist() == [3, 20, 20]
    for name in ("L", "D", "D0", "D0_norm", "gamma_dot", "D0_dir"):
        vals = ds[name].values[:2]
        assert np.all(np.isnan(vals)), name
        assert np.all(np.isfinite(ds[name].values[2])), name


def test_empty_grid_and_empty_frame():
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    f = make_frame(np.zeros((0, 3)), box=box)
    ds = granel.measure(f, granel.CellGrid.for_box(box))
    assert np.all(ds.phi.values == 0)
    assert np.all(np.isnan(ds.mu.values)) and np.all(np.isnan(ds.L.values))


def test_min_particles_must_allow_a_fit():
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    with pytest.raises(ValueError, match="min_particles"):
        granel.measure(make_frame(np.ones((1, 3)), box=box), granel.CellGrid.for_box(box), min_particles=3)


def test_grid_offset_from_the_periodic_box_sees_every_particle():
    rng = np.random.default_rng(12)
    box = granel.Box([-5, -4, 0], [5, 4, 10], (False, True, False))
    x = rng.uniform(box.lo, box.hi, (200, 3))
    x[0, 1] = -4.0 - 1e-17  # a centre whose wrapped image rounds to the top of the period
    f = make_frame(x, rng.normal(size=(200, 3)), box)
    ds = granel.measure(f, granel.CellGrid([-5, 0, 0], [5, 8, 10], (2.5, 8, 2.5)))
    assert int(ds.n_particles.sum()) == 200
    aligned = granel.measure(f, granel.CellGrid.for_box(box))
    assert np.array_equal(ds.n_particles.values, aligned.n_particles.values)
    assert np.allclose(ds.phi.values, aligned.phi.values, rtol=1e-12)
    assert np.allclose(ds.v0.values, aligned.v0.values, rtol=1e-12)
    with pytest.raises(ValueError, match="longer than the period"):
        granel.measure(f, granel.CellGrid([-5, 0, 0], [5, 16, 10], (2.5, 8, 2.5)))
