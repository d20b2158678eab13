"""Exact packing fraction: sphere-cuboid volumes against closed forms and conservation."""

import math

import numpy as np
import pytest

import granel
from granel.measurement.packing import deposit_volumes, sphere_cuboid_volume


def sphere_volume(r):
    return 4.0 / 3.0 * math.pi * r**3


def cap_volume(r, h):
    """Volume of the part of a sphere of radius r beyond a plane at distance h (|h| <= r) from its centre."""
    return math.pi * (r - h) ** 2 * (2 * r + h) / 3.0


def deposit(x, r, grid, box):
    return deposit_volumes(
        np.atleast_2d(x).astype(float),
        np.atleast_1d(r).astype(float),
        grid.lo,
        grid.cell,
        np.asarray(grid.shape, np.int64),
        box.lo,
        box.lengths,
        box.periodic,
    )


@pytest.mark.parametrize("periodic", [(False, True, False), (True, True, True)])
def test_pieces_of_every_sphere_sum_to_its_volume(periodic):
    rng = np.random.default_rng(7)
    box = granel.Box([0, 0, 0], [10, 8, 10], periodic)
    # non-periodic axes: a grid that extends beyond the spheres, so no piece is lost
    lo = np.where(periodic, box.lo, -2.5)
    hi = np.where(periodic, box.hi, 12.5)
    grid = granel.CellGrid(lo, hi, (2.5, 8 / 3, 2.5))
    x = rng.uniform(box.lo, box.hi, (500, 3))
    r = rng.uniform(0.2, 1.4, 500)  # up to larger than half a cell: faces, edges, corners cut
    # and centres placed exactly on faces, edges and corners of cells and on the periodic boundary
    special = np.array([[2.5, 4.0, 5.0], [2.5, 8 / 3, 5.0], [2.5, 8 / 3, 7.5], [0.0, 0.0, 0.0], [10.0, 8.0, 10.0], [0.1, 7.9, 2.4]])
    x = np.vstack([x, special])
    r = np.concatenate([r, np.full(len(special), 0.5)])
    worst = 0.0
    for p in range(len(x)):
        pieces = deposit(x[p], r[p], grid, box)
        assert pieces.min() >= -1e-15
        worst = max(worst, abs(pieces.sum() / sphere_volume(r[p]) - 1.0))
    assert worst < 1e-12


def test_single_plane_cut_gives_cap_volumes():
    for h in (-0.49, -0.3, 0.0, 0.1, 0.25, 0.4999):
        r = 0.5
        above = sphere_cuboid_volume(np.zeros(3), r, np.array([h, -5, -5]), np.array([5.0, 5, 5]))
        assert above == pytest.approx(cap_volume(r, h), rel=1e-13, abs=1e-16)


def test_corner_and_edge_pieces():
    r = 0.7
    c = np.zeros(3)
    # centred on a cell corner: each octant holds 1/8
    assert sphere_cuboid_volume(c, r, np.zeros(3), np.full(3, 5.0)) == pytest.approx(sphere_volume(r) / 8, rel=1e-14)
    # centred on an edge: a quarter
    assert sphere_cuboid_volume(c, r, np.array([0, 0, -5.0]), np.full(3, 5.0)) == pytest.approx(sphere_volume(r) / 4, rel=1e-14)
    # an edge region beyond two planes through the centre's octant: x > h, y > 0 is half of the cap beyond x = h
    h = 0.3
    got = sphere_cuboid_volume(c, r, np.array([h, 0, -5.0]), np.full(3, 5.0))
    assert got == pytest.approx(cap_volume(r, h) / 2, rel=1e-13)
    # beyond x > h, y > 0, z > 0: a quarter of that cap
    got = sphere_cuboid_volume(c, r, np.array([h, 0, 0.0]), np.full(3, 5.0))
    assert got == pytest.approx(cap_volume(r, h) / 4, rel=1e-13)
    # a thin slab between two planes: cap(h1) - cap(h2)
    got = sphere_cuboid_volume(c, r, np.array([-0.2, -5, -5.0]), np.array([0.45, 5, 5.0]))
    assert got == pytest.approx(cap_volume(r, -0.2) - cap_volume(r, 0.45), rel=1e-13)


def test_corner_region_against_numerical_quadrature():
    from scipy import integrate

    r = 1.0
    a, b, c = 0.3, 0.2, 0.1
    def height(y, x):
        return max(0.0, math.sqrt(max(0.0, 1 - x * x - y * y)) - c)

    expected, err = integrate.dblquad(height, a, 1, b, 1, epsabs=1e-12, epsrel=1e-12)
    got = sphere_cuboid_volume(np.zeros(3), r, np.array([a, b, c]), np.full(3, 2.0))
    assert got == pytest.approx(expected, rel=1e-8)


def fcc(n_cells, a):
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in n_cells], indexing="ij"), -1).reshape(-1, 3)
    return ((idx[:, None, :] + basis[None]) * a).reshape(-1, 3)


def frame_of(x, box, radius=0.5):
    n = len(x)
    return granel.Frame(0.0, np.arange(n), x, np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, radius), np.ones(n), box)


def test_fcc_lattice_gives_close_packing():
    a = math.sqrt(2.0)  # touching spheres of diameter 1
    n = (4, 4, 4)
    x = fcc(n, a) + 0.123  # an arbitrary offset: spheres straddle every periodic face
    box = granel.Box([0, 0, 0], np.array(n) * a, (True, True, True))
    grid = granel.CellGrid.for_box(box, cell=(2 * a, 2 * a, 2 * a))  # commensurate cells
    ds = granel.measure(frame_of(x, box), grid)
    assert np.allclose(ds.phi.values, math.pi / (3 * math.sqrt(2)), rtol=1e-12, atol=0)
    assert float(ds.phi.mean()) == pytest.approx(0.7405, abs=5e-5)


def test_fcc_bulk_on_the_study_cells():
    a = math.sqrt(2.0)
    n = (16, 6, 16)
    box = granel.Box([0, 0, 0], np.array(n) * a, (False, True, False))
    x = fcc(n, a) + np.array([0.35, 0.0, 0.35])
    grid = granel.CellGrid.for_box(box)
    ds = granel.measure(frame_of(x, box), grid)
    interior = ds.phi.isel(x=slice(2, -2), z=slice(2, -2))
    # the cells are not commensurate with the lattice: each holds 0.7405 to within a few per cent
    assert float(interior.mean()) == pytest.approx(math.pi / (3 * math.sqrt(2)), rel=5e-3)


def test_walls_respected_and_cells_beyond_box():
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    # a grid whose last cells reach beyond the box: phi counts the volume inside the box only
    grid = granel.CellGrid.for_box(box, cell=(2.0, 8.0, 2.0))
    assert grid.shape == (3, 1, 3)
    vol = grid.volume_in_box(box)
    assert vol[2, 0, 2] == pytest.approx(1.0 * 8 * 1.0)
    x = np.array([[4.5, 4.0, 4.5]])
    ds = granel.measure(frame_of(x, box), grid)
    total = float((ds.phi * xr_volume(vol)).sum())
    assert total == pytest.approx(sphere_volume(0.5), rel=1e-12)


def xr_volume(vol):
    import xarray as xr

    return xr.DataArray(vol, dims=("x", "y", "z"))
