"""Contact stress, pressure, mu and principal directions against hand-built cases."""

import math

import numpy as np
import pytest

import granel
from granel.measurement.principal import derive, mohr_coulomb_mu
from tests.helpers import make_frame, random_rotation


def one_cell_grid(half=10.0):
    return granel.CellGrid([-half, -half, -half], [half, half, half], (2 * half,) * 3)


def test_two_particles_pressed_together():
    f_mag, r, delta = 3.0, 0.5, 0.01
    x = np.array([[-(r - delta / 2), 0, 0], [r - delta / 2, 0, 0]])
    contacts = granel.Contacts([0], [1], [[0.0, 0, 0]], [[-f_mag, 0, 0]])  # repulsion: force on 0 points away from 1
    grid = one_cell_grid()
    ds = granel.measure(make_frame(x, contacts=contacts), grid)
    T = ds.T.values[0, 0, 0]
    expected = np.zeros((3, 3))
    expected[0, 0] = -(2 * r - delta) * f_mag / grid.cell_volume
    assert np.allclose(T, expected, rtol=1e-14, atol=1e-18)
    assert float(ds.p[0, 0, 0]) == pytest.approx((2 * r - delta) * f_mag / grid.cell_volume / 3)
    assert float(ds.mu[0, 0, 0]) == pytest.approx(1.0)  # uniaxial compression: sigma_3 = 0


def test_wall_contact_and_split_pair_across_cells():
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    grid = granel.CellGrid.for_box(box)  # 2 x 1 x 2 cells
    # particle 0 rests on the base in cell (0, 0); particle 1 sits on it, in cell (0, 1)
    x = np.array([[1.0, 4.0, 2.0], [1.0, 4.0, 2.99]])
    w = 2.0
    contacts = granel.Contacts(
        [0, 1],
        [-1, 0],
        [[1.0, 4.0, 0.0], [1.0, 4.0, 2.495]],
        [[0.0, 0.0, 2 * w], [0.0, 0.0, w]],  # base pushes 0 up by 2w; 0 pushes 1 up by w
    )
    f = make_frame(x, contacts=contacts, box=box, radius=np.array([2.0, 0.5]))
    ds = granel.measure(f, grid)
    V = grid.cell_volume
    T = ds.T.values
    # cell (0,0): particle 0, wall arm -2 e_z with force 2w e_z, pair arm (2.495 - 2) e_z with force -w e_z
    assert T[0, 0, 0, 2, 2] == pytest.approx((-2.0 * 2 * w + 0.495 * -w) / V, rel=1e-13)
    # cell (0,1): particle 1, arm (2.495 - 2.99) e_z with force +w e_z
    assert T[0, 0, 1, 2, 2] == pytest.approx((2.495 - 2.99) * w / V, rel=1e-13)
    mask = np.ones(T.shape, bool)
    mask[0, 0, 0, 2, 2] = mask[0, 0, 1, 2, 2] = False
    assert np.all(T[mask] == 0)


def test_contact_across_the_periodic_boundary_uses_the_nearest_image():
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    x = np.array([[1.0, 0.2, 1.0], [1.0, 7.21, 1.0]])  # 0.99 apart through y = 0 = 8
    point = [[1.0, 7.705, 1.0]]  # the middle of the overlap, stored on the image side
    contacts = granel.Contacts([0], [1], point, [[0, 1.5, 0]])  # pushes 0 towards +y, away from 1
    ds = granel.measure(make_frame(x, contacts=contacts, box=box), granel.CellGrid.for_box(box))
    V = 2.5 * 8 * 2.5
    # arms: 7.705 - 0.2 -> -0.495 (image), 7.705 - 7.21 = 0.495; T_yy = (-0.495*1.5 + 0.495*-1.5)/V
    assert ds.T.values[0, 0, 0, 1, 1] == pytest.approx(-0.99 * 1.5 / V, rel=1e-12)


def test_mu_of_known_tensors():
    p, tau = 2.0, 0.6
    hydro = -p * np.eye(3)
    shear = -p * np.eye(3)
    shear[0, 2] = shear[2, 0] = tau
    triax = -np.diag([3.0, 2.5, 1.0])  # sigma_1 = 3, sigma_3 = 1 whatever sigma_2
    out = derive(np.stack([hydro, shear, triax]), np.zeros((3, 3, 3)), 1.0, 6 / np.pi)
    assert out["mu"][0] == pytest.approx(0.0, abs=1e-15)
    assert out["mu"][1] == pytest.approx(tau / p, rel=1e-13)
    assert out["mu_eq"][1] == pytest.approx(tau / p, rel=1e-13)
    assert out["mu"][2] == pytest.approx((3 - 1) / (3 + 1), rel=1e-13)
    assert out["p"][2] == pytest.approx(6.5 / 3)
    # tension everywhere: no Mohr-Coulomb ratio
    assert np.isnan(mohr_coulomb_mu(np.eye(3)))
    # the antisymmetric part is ignored by mu and reported by T_asym
    skew = np.array([[0, 0, 0.3], [0, 0, 0], [-0.3, 0, 0]])
    out2 = derive(shear + skew, np.zeros((3, 3)), 1.0, 1.0)
    assert out2["mu"] == pytest.approx(tau / p, rel=1e-13)
    assert out2["T_asym"] == pytest.approx(np.linalg.norm(skew) / np.linalg.norm(shear), rel=1e-13)


def test_I0_definition():
    T = -2.0 * np.eye(3)
    L = np.zeros((3, 3))
    L[0, 2] = 0.4  # simple shear
    out = derive(T, L, 1.0, 6 / np.pi)
    D0_norm = 0.4 / math.sqrt(2)
    assert out["D0_norm"] == pytest.approx(D0_norm)
    assert out["I0"] == pytest.approx(D0_norm * math.sqrt(6 / np.pi / 2.0))
    assert out["I0_gamma"] == pytest.approx(0.4 * math.sqrt(6 / np.pi / 2.0))


def test_principal_directions_and_coaxiality_angle():
    def tensor_with_major_axis(theta, a=1.0):
        e = np.array([math.cos(theta), 0, math.sin(theta)])
        f = np.array([-math.sin(theta), 0, math.cos(theta)])
        return a * (np.outer(e, e) - np.outer(f, f))

    for t_angle, d_angle in ((0.1, 0.4), (1.2, -0.3), (0.0, math.pi / 2)):
        T = -3.0 * np.eye(3) + tensor_with_major_axis(t_angle, 0.5)
        L = tensor_with_major_axis(d_angle, 0.2)
        out = derive(T, L, 1.0, 1.0)
        expected = abs(math.degrees(t_angle - d_angle)) % 180
        expected = min(expected, 180 - expected)
        assert out["coaxiality_angle"] == pytest.approx(expected, abs=1e-9)
        assert out["coaxiality_angle_xz"] == pytest.approx(expected, abs=1e-9)
        assert abs(out["T0_dir"] @ np.array([math.cos(t_angle), 0, math.sin(t_angle)])) == pytest.approx(1.0)


def test_frame_indifference_rotates_tensors_and_directions():
    rng = np.random.default_rng(11)
    n = 60
    x = rng.uniform(-3, 3, (n, 3))
    L = rng.normal(size=(3, 3))
    v = x @ L.T
    pairs = rng.choice(n, size=(150, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    point = 0.5 * (x[pairs[:, 0]] + x[pairs[:, 1]])
    force = rng.normal(size=(len(pairs), 3)) + 0.3 * (x[pairs[:, 0]] - x[pairs[:, 1]])
    contacts = granel.Contacts(pairs[:, 0], pairs[:, 1], point, force)
    grid = one_cell_grid()
    ds = granel.measure(make_frame(x, v, contacts=contacts), grid)
    Q = random_rotation(rng)
    rot = granel.Contacts(pairs[:, 0], pairs[:, 1], point @ Q.T, force @ Q.T)
    ds_r = granel.measure(make_frame(x @ Q.T, v @ Q.T, contacts=rot), grid)
    T, Tr = ds.T.values[0, 0, 0], ds_r.T.values[0, 0, 0]
    assert np.allclose(Tr, Q @ T @ Q.T, atol=1e-13 * np.abs(T).max())
    assert np.allclose(ds_r.L.values[0, 0, 0], Q @ L @ Q.T, atol=1e-12)
    for name in ("p", "mu", "mu_eq", "D0_norm", "coaxiality_angle"):
        assert float(ds_r[name][0, 0, 0]) == pytest.approx(float(ds[name][0, 0, 0]), rel=1e-10, abs=1e-10), name
    for name in ("T0_dir", "D0_dir"):
        e, er = ds[name].values[0, 0, 0], ds_r[name].values[0, 0, 0]
        assert abs(er @ (Q @ e)) == pytest.approx(1.0, abs=1e-10), name


def test_kinetic_stress():
    rng = np.random.default_rng(2)
    x = rng.uniform(-3, 3, (50, 3))
    v = rng.normal(size=(50, 3))
    m = rng.uniform(0.5, 2.0, 50)
    f = granel.Frame(0.0, np.arange(50), x, v, np.zeros((50, 3)), np.full(50, 0.5), m, granel.Box([-50] * 3, [50] * 3, [False] * 3))
    grid = one_cell_grid()
    ds = granel.measure(f, grid)
    dv = v - v.mean(axis=0)
    expected = -np.einsum("p,pi,pj->ij", m, dv, dv) / grid.cell_volume
    assert np.allclose(ds.T_kinetic.values[0, 0, 0], expected, rtol=1e-12)
    assert np.all(ds.T.values == 0)  # not added to the contact stress


def test_blocks_average_stress_and_refit_velocity_gradient():
    rng = np.random.default_rng(8)
    box = granel.Box([0, 0, 0], [10, 8, 10], (False, True, False))
    n = 2000
    x = rng.uniform(box.lo, box.hi, (n, 3))
    pairs = rng.choice(n, size=(5000, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    contacts = granel.Contacts(pairs[:, 0], pairs[:, 1], x[pairs[:, 0]] + 0.1, rng.normal(size=(len(pairs), 3)))
    f = make_frame(x, rng.normal(size=(n, 3)), box=box, contacts=contacts)
    grid = granel.CellGrid.for_box(box)
    fine = granel.measure(f, grid)
    coarse = granel.measure(f, grid, block=(2, 1, 2))
    direct = granel.measure(f, granel.CellGrid.for_box(box, cell=(5, 8, 5)))
    mean_T = fine.T.values.reshape(2, 2, 1, 2, 2, 3, 3).mean(axis=(1, 4))
    assert np.allclose(coarse.T.values, mean_T, rtol=1e-12)
    for name in ("phi", "T", "L", "mu", "n_particles"):
        assert np.allclose(coarse[name].values, direct[name].values, rtol=1e-10, equal_nan=True), name
    assert np.allclose(coarse.x.values, direct.x.values) and np.allclose(coarse.z.values, direct.z.values)


def test_time_average_averages_tensors_then_derives():
    rng = np.random.default_rng(9)
    box = granel.Box([0, 0, 0], [5, 8, 5], (False, True, False))
    grid = granel.CellGrid.for_box(box)
    frames = []
    for t in range(3):
        x = rng.uniform(box.lo, box.hi, (200, 3))
        pairs = rng.choice(200, size=(400, 2))
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        c = granel.Contacts(pairs[:, 0], pairs[:, 1], x[pairs[:, 0]], rng.normal(size=(len(pairs), 3)) - 0.5 * (x[pairs[:, 0]] - x[pairs[:, 1]]))
        frames.append(make_frame(x, rng.normal(size=(200, 3)), box=box, contacts=c, time=0.2 * t))
    single = [granel.measure(fr, grid) for fr in frames]
    avg = granel.time_average(single)
    T_mean = np.mean([s.T.values for s in single], axis=0)
    assert np.allclose(avg.T.values, T_mean)
    assert np.allclose(avg.mu.values, mohr_coulomb_mu(T_mean), equal_nan=True)
    assert not np.allclose(avg.mu.values, np.mean([s.mu.values for s in single], axis=0))
    assert avg.attrs["n_frames_averaged"] == 3 and avg.attrs["time"] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="no datasets"):
        granel.time_average([])


def test_coaxiality_summary():
    rng = np.random.default_rng(1)
    box = granel.Box([-10, 0, 0], [10, 8, 20], (False, True, False))
    n = 4000
    x = rng.uniform(box.lo, box.hi, (n, 3))
    L = np.zeros((3, 3))
    L[0, 2] = 1.0  # simple shear: extension axis at 45 degrees in x-z
    # wall contacts compressing each particle: weakly along x, strongly along y and z,
    # so the most tensile axis of T0 is x
    arms = np.array([[-0.5, 0, 0], [0, -0.5, 0], [0, 0, -0.5]])
    pushes = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]])
    contacts = granel.Contacts(
        np.repeat(np.arange(n), 3), np.full(3 * n, -1), np.repeat(x, 3, axis=0) + np.tile(arms, (n, 1)), np.tile(pushes, (n, 1))
    )
    ds = granel.measure(make_frame(x, x @ L.T, box=box, contacts=contacts), granel.CellGrid.for_box(box))
    stats = granel.coaxiality(ds, threshold=0.1)
    assert stats.n_elements == 64
    assert stats.mean == pytest.approx(45.0, abs=1e-9)
    assert stats.histogram.sum() == 64
    assert granel.coaxiality(ds, threshold=0.1, plane="xz").mean == pytest.approx(45.0, abs=1e-9)
    assert granel.coaxiality(ds, threshold=10.0).n_elements == 0
    sweep = granel.coaxiality_vs_threshold(ds, [0.0, 0.5, 0.8])
    assert [s.n_elements for s in sweep] == [64, 64, 0]
    with pytest.raises(ValueError, match="plane"):
        granel.coaxiality(ds, plane="xy")


def test_in_plane_angle_is_nan_without_an_in_plane_axis():
    L = np.zeros((3, 3))
    L[0, 1] = 1.0  # shear in x-y: the x-z block of D0 is isotropic (zero)
    out = derive(-np.eye(3) + np.diag([0.1, 0, -0.1]), L, 1.0, 1.0)
    assert np.isnan(out["coaxiality_angle_xz"])
    assert np.isfinite(out["coaxiality_angle"])
