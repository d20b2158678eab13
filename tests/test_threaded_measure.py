"""Measurement on several threads: bitwise the sums of one thread; the fast paths of the exact packing
fraction against the corner formula; the 3 x 3 eigen solver against LAPACK; safe after a fork."""

from __future__ import annotations

import math
import os
from dataclasses import fields
from importlib.resources import files

import numpy as np
import pytest

import granel
from granel.errors import GranelError
from granel.measurement.eigen import sym_eigh3
from granel.measurement.elements import cell_sums
from granel.measurement.packing import deposit_volumes, sphere_cuboid_volume
from granel.measurement.threads import resolve_threads, split_by_weight, split_evenly

from benchmarks.synthetic import synthetic_silo_frame

EXAMPLE = files("granel") / "data/example-push.h5"


def _sums_equal(a, b):
    for f in fields(a):
        if f.name == "centres":
            continue
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.shape == y.shape and np.array_equal(x, y), f.name


@pytest.mark.parametrize("threads", [2, 3, 8])
def test_cell_sums_bitwise_for_any_thread_count(threads):
    frame = synthetic_silo_frame(20_000, seed=3)
    grid = granel.CellGrid.for_box(frame.box)
    _sums_equal(cell_sums(frame, grid, threads=1), cell_sums(frame, grid, threads=threads))


def test_measure_of_a_real_run_bitwise_for_any_thread_count():
    """A LAMMPS push flow (the bundled example): every field, 1 thread against 2 and 5."""
    with granel.load(EXAMPLE) as run:
        frame = run[len(run) - 1]
    grid = granel.CellGrid.for_box(frame.box)
    one = granel.measure(frame, grid, threads=1)
    for threads in (2, 5):
        many = granel.measure(frame, grid, threads=threads)
        for name in one.data_vars:
            assert np.array_equal(one[name].values, many[name].values, equal_nan=one[name].dtype.kind == "f"), name


def test_threads_checked():
    with pytest.raises(GranelError, match="threads must be a whole number"):
        resolve_threads(0)
    with pytest.raises(GranelError, match="threads must be a whole number"):
        resolve_threads(1.5)
    assert resolve_threads(None) >= 1


def test_splits_cover_the_range():
    for n, parts in ((0, 2), (1, 4), (7, 3), (100, 8)):
        r = split_evenly(n, parts)
        assert r[0][0] == 0 and r[-1][1] == n and all(a[1] == b[0] for a, b in zip(r, r[1:]))
    w = np.array([0, 0, 5, 1, 1, 1, 0, 9, 0, 0])
    r = split_by_weight(w, 3)
    assert r[0][0] == 0 and r[-1][1] == len(w) and all(a[1] == b[0] for a, b in zip(r, r[1:]))
    assert split_by_weight(np.zeros(4), 2) == split_evenly(4, 2)


def test_empty_and_single_particle_frames():
    box = granel.Box([0, 0, 0], [10, 8, 10], (False, True, False))
    grid = granel.CellGrid.for_box(box)
    empty = granel.Frame(0.0, np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0),
                         np.zeros(0), box)
    sums = cell_sums(empty, grid, threads=2)
    assert sums.particle_volume.sum() == 0.0 and sums.count.sum() == 0.0
    one = granel.Frame(0.0, [1], [[5.0, 7.9, 5.0]], np.zeros((1, 3)), np.zeros((1, 3)), [0.5], [1.0], box)
    sums = cell_sums(one, grid, threads=4)
    assert sums.particle_volume.sum() == pytest.approx(math.pi / 6, rel=1e-14)


def test_pieces_against_the_corner_formula_cell_by_cell():
    """deposit_volumes takes shortcuts (whole ball, slabs, quadrants, differences of lower-left
    volumes); sphere_cuboid_volume evaluates the corner formula for each cell on its own."""
    rng = np.random.default_rng(11)
    box = granel.Box([0, 0, 0], [7.5, 4.0, 7.5], (False, True, False))
    grid = granel.CellGrid([-2.5, 0, -2.5], [10.0, 4.0, 10.0], (2.5, 4.0 / 3.0, 2.5))
    shape = np.asarray(grid.shape, np.int64)
    worst = 0.0
    for _ in range(300):
        x = rng.uniform(box.lo, box.hi, (1, 3))
        r = rng.uniform(0.3, 2.2, 1)  # up to spheres that meet 3 cells along an axis
        got = deposit_volumes(x, r, grid.lo, grid.cell, shape, box.lo, box.lengths, box.periodic)
        expected = np.zeros(grid.shape)
        for ix in range(grid.shape[0]):
            for iy in range(grid.shape[1]):
                for iz in range(grid.shape[2]):
                    lo = grid.lo + np.array([ix, iy, iz]) * grid.cell
                    hi = lo + grid.cell
                    # the periodic y axis: the sphere and its images either side
                    expected[ix, iy, iz] = sum(
                        sphere_cuboid_volume(x[0] + np.array([0.0, s * box.lengths[1], 0.0]), r[0], lo, hi)
                        for s in (-1, 0, 1))
        worst = max(worst, np.max(np.abs(got - expected)) / (4.0 / 3.0 * math.pi * r[0] ** 3))
    assert worst < 1e-13


def test_eigen_solver_against_lapack():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(5000, 3, 3))
    A = A + np.swapaxes(A, -1, -2)
    A[:10] = np.eye(3) * 2.5  # triple eigenvalue
    A[10:20] = np.diag([1.0, 1.0, -3.0])  # a double one
    A[20:30] *= 1e-9  # tiny
    A[30:40] = np.diag([3.0, -1.0, 2.0])  # already diagonal, unsorted
    A[40:50] = 0.0
    w, V = sym_eigh3(A)
    w_ref = np.linalg.eigvalsh(A)
    scale = np.maximum(np.abs(w_ref).max(axis=-1, keepdims=True), 1e-300)
    assert np.all(np.abs(w - w_ref) <= 1e-14 * scale)
    assert np.all(np.diff(w, axis=-1) >= 0)
    residual = np.einsum("nij,njk->nik", A, V) - V * w[:, None, :]
    assert np.all(np.abs(residual) <= 1e-14 * scale[..., None])
    assert np.allclose(np.einsum("nji,njk->nik", V, V), np.eye(3), atol=1e-14)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_measures_after_the_parent_did():
    """Threads are started per call, not pooled: a child forked after a threaded measurement (a
    test harness, multiprocessing's fork) measures too, and gets the parent's result."""
    frame = synthetic_silo_frame(5_000, seed=1)
    grid = granel.CellGrid.for_box(frame.box)
    parent = cell_sums(frame, grid, threads=2)
    pid = os.fork()
    if pid == 0:  # the child: exit status 0 only if it measured the same sums
        ok = 1
        try:
            child = cell_sums(frame, grid, threads=2)
            ok = 0 if np.array_equal(child.particle_volume, parent.particle_volume) and np.array_equal(
                child.stress, parent.stress) else 1
        finally:
            os._exit(ok)
    deadline = 60
    import time

    t0 = time.time()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.time() - t0 > deadline:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            pytest.fail("the forked child hung measuring")
        time.sleep(0.05)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0


def test_spheres_whose_cells_rounding_adds_one():
    """A sphere of diameter 3 cells whose ends' cells round outwards meets 5 cells per axis, one more
    than its diameter says (0.3 / 0.1 = 2.9999999999999996): every piece is computed, none written past
    the scratch arrays; and spheres as wide as many cells."""
    grid_lo, cell, shape = np.zeros(3), np.full(3, 0.1), np.array([10, 10, 10], np.int64)
    box = (np.zeros(3), np.ones(3), np.zeros(3, bool))
    for centre, r in (((0.35, 0.35, 0.35), 0.15), ((0.5, 0.5, 0.5), 0.45), ((0.31, 0.52, 0.47), 0.3)):
        got = deposit_volumes(np.array([centre]), np.array([r]), grid_lo, cell, shape, *box)
        lo = np.asarray(centre) - r
        inside = all(0 <= a and a + 2 * r <= 1 for a in lo)
        if inside:
            assert got.sum() == pytest.approx(4 / 3 * math.pi * r**3, rel=1e-13)
        assert got.min() >= 0
    rng = np.random.default_rng(2)
    for h in (0.1, 0.3, 0.7):  # lattice-aligned spheres of whole numbers of cells
        for _ in range(100):
            n = int(rng.integers(1, 6))
            r = n * h / 2
            c = rng.integers(0, 10, 3) * h + r
            got = deposit_volumes(c[None], np.array([r]), np.full(3, -20 * h), np.full(3, h),
                                  np.array([40, 40, 40], np.int64), np.zeros(3), np.full(3, 1e9), np.zeros(3, bool))
            assert got.sum() == pytest.approx(4 / 3 * math.pi * r**3, rel=1e-13)


def test_eigen_solver_at_extreme_scales():
    """Scaled by a power of two first: entries near 1e200 or 1e-170 neither overflow nor underflow."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    for d in ((1e200, 3e199, -1e200), (1e-170, 2e-170, 3e-170), (5e-300, -2e-300, 1e-300)):
        A = Q @ np.diag(d) @ Q.T
        w, _ = sym_eigh3(A[None])
        assert np.allclose(w[0], np.sort(d), rtol=1e-12, atol=0), (d, w)
