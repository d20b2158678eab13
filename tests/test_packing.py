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


# ---------------------------------------------------------------------- cells cut by inclined walls


def _hopper_box_and_container():
    from granel.model.frame import Box
    from granel.model.geometry import WedgeHopper

    walls = WedgeHopper(10.0, 8.0, 6.0, 30.0)
    return Box((-5.0, 0.0, 0.0), (5.0, 8.0, 12.0), (False, True, False)), walls.container(), walls


def _midpoint_volumes(grid, box, container, n=400):
    """The same volumes by a midpoint rule: n x n points per cell in xz, each inside the box and
    outside every inclined wall counting (cell area / n^2) x the cell's y extent. Its error in a cell is
    at most the length of the boundary inside it times the point spacing (a point's square straddles it)."""
    ex, ez = grid.edges(0), grid.edges(2)
    out, bound = np.zeros((len(ex) - 1, len(ez) - 1)), np.zeros((len(ex) - 1, len(ez) - 1))
    for i in range(len(ex) - 1):
        for k in range(len(ez) - 1):
            hx, hz = (ex[i + 1] - ex[i]) / n, (ez[k + 1] - ez[k]) / n
            x, z = np.meshgrid(ex[i] + hx * (np.arange(n) + 0.5), ez[k] + hz * (np.arange(n) + 0.5), indexing="ij")
            free = (x > box.lo[0]) & (x < box.hi[0]) & (z > box.lo[2]) & (z < box.hi[2])
            points = np.stack([x.ravel(), np.zeros(x.size), z.ravel()], axis=1)
            free &= ~container.in_walls(points).reshape(x.shape)
            out[i, k] = free.sum() * hx * hz
            bound[i, k] = 4.0 * (ex[i + 1] - ex[i] + ez[k + 1] - ez[k]) * max(hx, hz)
    return out[:, None, :] * grid.cell[1], bound[:, None, :] * grid.cell[1]


@pytest.mark.parametrize("cell, origin", [((2.5, 8.0, 2.5), None), ((1.3, 8.0, 0.9), (0.31, 0.0, 0.17))])
def test_cell_volumes_inside_the_inclined_walls_match_a_quadrature(cell, origin):
    """Cells cut by the wedge hopper's inclined walls (the study's cells, and cells misaligned with every
    corner): the clipped-polygon volume equals a 400 x 400 midpoint rule within its error bound, and the
    cells' total is the box less the walls' area inside it (exactly)."""
    from granel.measurement import CellGrid
    from granel.measurement.packing import cell_volumes

    box, container, _ = _hopper_box_and_container()
    grid = CellGrid.for_box(box, cell, align=origin) if origin else CellGrid.for_box(box, cell)
    exact = cell_volumes(grid, box, container)
    quad, bound = _midpoint_volumes(grid, box, container)
    cut = (exact < grid.volume_in_box(box) - 1e-12) & (exact > 1e-12)
    assert cut.sum() >= 4, "some cells are cut by the inclined walls"
    assert np.all(np.abs(exact - quad) <= bound)
    assert np.max(np.abs(exact - quad)[cut]) / grid.cell_volume < 2e-3
    # the wedge holds (10 + 6) / 2 x 5.196 of area; the box's 10 x 12 less the two triangles
    t = 2.0 / math.tan(math.radians(30.0))
    np.testing.assert_allclose(exact.sum(), (10.0 * 12.0 - 2.0 * t) * 8.0, rtol=1e-12)


def test_measured_phi_of_cells_cut_by_the_inclined_walls_counts_only_the_free_space():
    """A Measurement given the hopper's container divides each cell's sphere volume by its volume outside
    the inclined walls (:func:`granel.measurement.packing.cell_volumes`), not by the whole cell."""
    from granel.measurement import CellGrid, Measurement
    from granel.measurement.packing import cell_volumes

    box, container, walls = _hopper_box_and_container()
    rng = np.random.default_rng(2)
    x = np.column_stack([rng.uniform(-4.5, 4.5, 400), rng.uniform(0, 8, 400), rng.uniform(0.5, 11.5, 400)])
    x = x[walls.clearance(x) > 0.5][:150]
    n = len(x)
    frame = granel.Frame(0.0, np.arange(n), x, np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, 0.5), np.ones(n), box)
    grid = CellGrid.for_box(box, (2.5, 8.0, 2.5))
    with_walls = Measurement(grid, container=container).compute(frame)[0]
    plain = Measurement(grid).compute(frame)[0]
    ratio = grid.volume_in_box(box) / cell_volumes(grid, box, container)
    phi_w, phi_p = with_walls["phi"].values, plain["phi"].values
    ok = np.isfinite(phi_p) & (phi_p > 0)
    np.testing.assert_allclose(phi_w[ok], (phi_p * ratio)[ok], rtol=1e-12)
    assert np.any(ok & (ratio > 1.1)), "cells cut by the walls hold particles"


def test_bulk_packing_fraction_leaves_out_the_cells_of_inclined_walls():
    """A simple cubic lattice (phi = pi/6) filling a wedge hopper: its bulk phi is pi/6 once the cells the
    inclined walls cut or hold are left out (0.39 with them, the walls' solids counted as empty)."""
    from granel.measurement import bulk_packing_fraction
    from granel.model.frame import Box, Frame
    from granel.model.geometry import WedgeHopper

    container = WedgeHopper(40.0, 8.0, 6.0, 30.0).container()
    lattice = np.mgrid[-19.5:20:1.0, 0.5:8:1.0, 0.5:40:1.0].reshape(3, -1).T
    x = lattice[~container.in_walls(lattice, margin=-0.5)]
    n = len(x)
    frame = Frame(0.0, np.arange(n), x, np.zeros_like(x), np.zeros_like(x), np.full(n, 0.5), np.ones(n),
                  Box((-20.0, 0.0, 0.0), (20.0, 8.0, 41.0), (False, True, False)))
    assert bulk_packing_fraction(frame, container=container)[0] == pytest.approx(np.pi / 6, rel=1e-9)
    assert bulk_packing_fraction(frame)[0] < 0.45
