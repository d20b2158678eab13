"""Element strain: affine fit, polar decomposition, Hencky strain and periodic unwrapping."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from granel.lagrangian.strain import (
    fit_deformation,
    hencky_strain,
    polar_decomposition,
    strain_norm,
    unwrap_positions,
    unwrap_step,
)

TOL = 1e-12


def rot(axis, angle):
    return Rotation.from_rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle).as_matrix()


def shear(gamma, i=0, j=2):
    F = np.eye(3)
    F[i, j] = gamma
    return F


def spd_stretch(rng, lo=0.6, hi=1.6):
    Q = Rotation.random(random_state=rng).as_matrix()
    return Q @ np.diag(rng.uniform(lo, hi, 3)) @ Q.T


def cloud(rng, E, P, size=(5.0, 8.0, 5.0)):
    return rng.uniform(-0.5, 0.5, (E, P, 3)) * np.asarray(size)


def apply(F, c, X0):
    return np.einsum("eij,epj->epi", F, X0) + c[:, None, :]


def known_maps():
    """(F, R, U) with R, U known in closed form (None: compute U = sqrtm(F^T F))."""
    S = np.diag([1.3, 0.8, 1.1])
    Q = rot([1, 2, 3], 0.7)
    Rz = rot([0, 0, 1], 0.9)
    Rg = rot([-1, 0.5, 2], 2.5)
    Uq = Q @ S @ Q.T
    maps = [
        (np.eye(3), np.eye(3), np.eye(3)),
        (S, np.eye(3), S),  # stretch
        (Uq, np.eye(3), Uq),  # stretch along rotated axes
        (Rz, Rz, np.eye(3)),  # rotation
        (Rg, Rg, np.eye(3)),
        (Rg @ Uq, Rg, Uq),  # composition rotation * stretch
        (shear(0.4), None, None),  # simple shear
        (shear(1.5, 0, 1), None, None),
        (Rz @ shear(0.7) @ S, None, None),  # composition
    ]
    out = []
    for F, R, U in maps:
        if U is None:
            U = np.real(scipy.linalg.sqrtm(F.T @ F))
            R = F @ np.linalg.inv(U)
        out.append((F, R, U))
    return out


def test_known_affine_maps_recover_F_R_U_logU():
    rng = np.random.default_rng(1)
    maps = known_maps()
    Fs = np.array([m[0] for m in maps])
    Rs = np.array([m[1] for m in maps])
    Us = np.array([m[2] for m in maps])
    E = len(maps)
    X0 = cloud(rng, E, 30)
    c = rng.normal(0, 3, (E, 3))
    Ffit, cfit, res, n = fit_deformation(X0, apply(Fs, c, X0), np.ones((E, 30), bool))
    assert np.all(n == 30)
    np.testing.assert_allclose(Ffit, Fs, rtol=0, atol=TOL)
    np.testing.assert_allclose(cfit, c, rtol=0, atol=1e-11)
    assert np.all(res < 1e-12)

    R, U = polar_decomposition(Ffit)
    np.testing.assert_allclose(R, Rs, rtol=0, atol=TOL)
    np.testing.assert_allclose(U, Us, rtol=0, atol=TOL)

    H = hencky_strain(U)
    for e in range(E):
        np.testing.assert_allclose(H[e], np.real(scipy.linalg.logm(Us[e])), rtol=0, atol=TOL)
    # rotations and identity: zero strain
    for e in (0, 3, 4):
        assert np.all(np.abs(H[e]) < TOL)
        assert strain_norm(H[e]) < TOL
    # pure stretch: eigenvalues are log stretches
    np.testing.assert_allclose(np.diag(H[1]), np.log([1.3, 0.8, 1.1]), atol=TOL)
    assert strain_norm(H[1]) == pytest.approx(np.linalg.norm(np.log([1.3, 0.8, 1.1])), abs=TOL)


def test_pure_rotations_give_zero_strain():
    rng = np.random.default_rng(2)
    Rr = Rotation.random(50, random_state=rng).as_matrix()
    R, U = polar_decomposition(Rr)
    np.testing.assert_allclose(R, Rr, atol=TOL)
    np.testing.assert_allclose(U, np.broadcast_to(np.eye(3), U.shape), atol=TOL)
    assert np.all(strain_norm(hencky_strain(U)) < TOL)


def test_coaxial_stretches_add():
    rng = np.random.default_rng(3)
    Q = Rotation.random(20, random_state=rng).as_matrix()
    a = rng.uniform(0.5, 2.0, (20, 3))
    b = rng.uniform(0.5, 2.0, (20, 3))
    U1 = Q @ (a[:, :, None] * np.swapaxes(Q, 1, 2))
    U2 = Q @ (b[:, :, None] * np.swapaxes(Q, 1, 2))
    F = U1 @ U2  # coaxial, no rotation: successive stretches
    R, U = polar_decomposition(F)
    np.testing.assert_allclose(R, np.broadcast_to(np.eye(3), R.shape), atol=TOL)
    np.testing.assert_allclose(hencky_strain(U), hencky_strain(U1) + hencky_strain(U2), atol=TOL)


def test_random_F_polar_properties():
    rng = np.random.default_rng(4)
    F = np.eye(3) + rng.normal(0, 0.5, (500, 3, 3))
    F = F[np.linalg.det(F) > 0.05]
    R, U = polar_decomposition(F)
    I = np.broadcast_to(np.eye(3), F.shape)
    np.testing.assert_allclose(U, np.swapaxes(U, 1, 2), atol=0)
    assert np.all(np.linalg.eigvalsh(U) > 0)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, I, atol=TOL)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=TOL)
    np.testing.assert_allclose(R @ U, F, atol=TOL)
    H = hencky_strain(U)
    for e in range(0, len(F), 25):
        np.testing.assert_allclose(H[e], np.real(scipy.linalg.logm(U[e])), atol=1e-11)


def test_invalid_F_give_nan():
    F = np.stack([np.diag([1.0, 1.0, -1.0]), np.diag([1.0, 0.0, 1.0]), np.full((3, 3), np.nan), np.eye(3)])
    R, U = polar_decomposition(F)
    assert np.all(np.isnan(R[:3])) and np.all(np.isnan(U[:3]))
    np.testing.assert_allclose(R[3], np.eye(3))
    np.testing.assert_allclose(U[3], np.eye(3))
    H = hencky_strain(U)
    assert np.all(np.isnan(H[:3])) and np.all(H[3] == 0)
    assert np.all(np.isnan(strain_norm(H[:3])))
    assert np.all(np.isnan(hencky_strain(np.diag([1.0, 0.0, 2.0]))))


def test_missing_particles_and_degenerate_elements():
    rng = np.random.default_rng(5)
    E, P = 6, 12
    X0 = cloud(rng, E, P)
    F = np.array([shear(0.3) @ spd_stretch(rng) for _ in range(E)])
    c = rng.normal(size=(E, 3))
    X = apply(F, c, X0)
    mask = np.ones((E, P), bool)
    mask[0, 5:] = False  # 5 present: fitted exactly
    X[0, 5:] = np.nan  # garbage in absent slots is ignored
    X0[0, 7:] = 1e6
    mask[1, 3:] = False  # 3 present: too few
    mask[2, :] = False  # empty
    X0[3, :, 2] = 0.7  # coplanar reference
    X = np.where(np.arange(E)[:, None, None] == 3, apply(F, c, X0), X)
    X0[4] = np.linspace(0, 1, P)[:, None] * [1.0, 2.0, 3.0]  # collinear
    X[4] = apply(F, c, X0)[4]
    Ffit, cfit, res, n = fit_deformation(X0, X, mask)
    np.testing.assert_array_equal(n, [5, 3, 0, P, P, P])
    np.testing.assert_allclose(Ffit[[0, 5]], F[[0, 5]], atol=TOL)
    np.testing.assert_allclose(cfit[[0, 5]], c[[0, 5]], atol=1e-11)
    assert np.all(res[[0, 5]] < 1e-12)
    for e in (1, 2, 3, 4):
        assert np.all(np.isnan(Ffit[e])) and np.isnan(res[e]) and np.all(np.isnan(cfit[e]))
    R, U = polar_decomposition(Ffit)
    assert np.all(np.isnan(R[1:5])) and np.all(np.isfinite(R[[0, 5]]))


def test_residual_is_rms_misfit():
    rng = np.random.default_rng(6)
    X0 = cloud(rng, 1, 200)
    noise = rng.normal(0, 0.01, X0.shape)
    X = apply(shear(0.2)[None], np.zeros((1, 3)), X0) + noise
    F, c, res, n = fit_deformation(X0, X, np.ones((1, 200), bool))
    direct = np.sqrt(np.mean(np.sum((X - apply(F, c, X0)) ** 2, axis=-1)))
    assert res[0] == pytest.approx(direct, rel=1e-12)
    np.testing.assert_allclose(F[0], shear(0.2), atol=5e-3)


def test_unwrap_across_periodic_y_under_shear_recovers_F():
    rng = np.random.default_rng(7)
    L = np.array([20.0, 8.0, 20.0])
    periodic = np.array([False, True, False])
    E, P = 4, 40
    # elements 5d x 8d x 5d (full period in y), contiguous reference clouds
    centres = np.array([[3.0, 4.0, 5.0], [9.0, 1.0, 5.0], [15.0, 6.5, 12.0], [6.0, 7.9, 15.0]])
    X0 = cloud(rng, E, P) + centres[:, None, :]
    # y-displacement up to ~3 < L_y/2 from shear dy = 0.5 (x - x_c) plus translation
    Fs = np.array([shear(0.5, 1, 0) @ np.diag([1.1, 1.0, 0.9]) for _ in range(E)])
    c = -np.einsum("eij,ej->ei", Fs, centres) + centres + [[0.2, 1.0, -0.1]]
    X_true = apply(Fs, c, X0)
    # flatten into a frame: wrap y into [0, 8), shuffle rows, drop a few particles
    ids0 = (np.arange(E * P) * 7 + 3).reshape(E, P)  # non-contiguous ids
    xs = X_true.reshape(-1, 3).copy()
    xs[:, 1] = np.mod(xs[:, 1], L[1])
    ids = ids0.ravel()
    crossed = np.abs(xs[:, 1] - X_true.reshape(-1, 3)[:, 1]) > 1
    assert crossed.sum() > 10  # the test really exercises the boundary
    keep = rng.permutation(E * P)[: E * P - 9]
    xs, ids = xs[keep], ids[keep]

    Xu, present = unwrap_positions(xs, ids, X0.reshape(-1, 3), ids0.ravel(), L, periodic)
    assert Xu.shape == (E * P, 3) and present.sum() == E * P - 9
    assert np.all(np.isnan(Xu[~present]))
    np.testing.assert_allclose(Xu[present], X_true.reshape(-1, 3)[present], atol=1e-12)
    F, cfit, res, n = fit_deformation(X0, Xu.reshape(E, P, 3), present.reshape(E, P))
    np.testing.assert_allclose(F, Fs, atol=TOL)
    np.testing.assert_allclose(cfit, c, atol=1e-11)
    assert np.all(n == present.reshape(E, P).sum(1))

    # without unwrapping the fit is wrong
    Xw = np.where(present[:, None], Xu, 0.0)
    Xw[:, 1] = np.mod(Xw[:, 1], L[1])
    Fbad, *_ = fit_deformation(X0, Xw.reshape(E, P, 3), present.reshape(E, P))
    assert np.max(np.abs(Fbad - Fs)) > 0.1


def test_unwrap_missing_ids_and_errors():
    x = np.array([[0.1, 7.9, 0.0], [1.0, 0.2, 0.0]])
    ids = np.array([10, 4])
    ref = np.array([[1.0, 7.5, 0.0], [5.0, 5.0, 5.0], [0.0, 0.5, 0.0]])
    Xu, present = unwrap_positions(x, ids, ref, np.array([4, 99, 10]), 8.0, [False, True, False])
    np.testing.assert_array_equal(present, [True, False, True])
    np.testing.assert_allclose(Xu[0], [1.0, 8.2, 0.0])
    np.testing.assert_allclose(Xu[2], [0.1, -0.1, 0.0])
    assert np.all(np.isnan(Xu[1]))
    Xu, present = unwrap_positions(np.zeros((0, 3)), np.zeros(0, int), ref, [1, 2, 3], 8.0, True)
    assert not present.any() and np.all(np.isnan(Xu))
    with pytest.raises(ValueError):
        unwrap_positions(x, np.array([1, 1]), ref, [1, 2, 3], 8.0, True)


def test_unwrap_step_chaining_beyond_half_period():
    # steady simple shear dy = gamma x: particle at x = 10 travels many periods in y
    L, periodic = [50.0, 8.0, 50.0], [False, True, False]
    rng = np.random.default_rng(8)
    X0 = cloud(rng, 1, 25)[0] + [10.0, 4.0, 0.0]
    prev = X0.copy()
    for k in range(1, 41):
        Fk = shear(0.1 * k, 1, 0)
        true = X0 @ Fk.T
        wrapped = true.copy()
        wrapped[:, 1] = np.mod(wrapped[:, 1], 8.0)
        prev = unwrap_step(prev, wrapped, L, periodic)
    np.testing.assert_allclose(prev, true, atol=1e-11)
    assert np.ptp(true[:, 1] - X0[:, 1]) > 8  # far beyond one period
    F, *_ = fit_deformation(X0[None], prev[None], np.ones((1, 25), bool))
    np.testing.assert_allclose(F[0], shear(4.0, 1, 0), atol=1e-11)
    # chaining through unwrap_positions with the previous frame as reference is equivalent
    ids = np.arange(25)
    again, present = unwrap_positions(wrapped[::-1], ids[::-1], prev, ids, L, periodic)
    assert present.all()
    np.testing.assert_allclose(again, prev, atol=1e-11)
