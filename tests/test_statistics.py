"""The reproduction's statistics on synthetic data with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from granel.statistics.intervals import (
    block_bootstrap,
    fit_line,
    fit_mu_of_I,
    integrated_autocorrelation_time,
    lode_parameter,
    mu_of_I,
    tensor_angle,
)


def ar1(n, a, rng):
    """x_t = a x_{t-1} + e_t, stationary start, unit innovations."""
    x = np.empty(n)
    x[0] = rng.normal() / np.sqrt(1 - a * a)
    e = rng.normal(size=n)
    for t in range(1, n):
        x[t] = a * x[t - 1] + e[t]
    return x


@pytest.mark.parametrize("a", [0.0, 0.5, 0.9])
def test_autocorrelation_time_of_ar1(a):
    rng = np.random.default_rng(1)
    taus = [integrated_autocorrelation_time(ar1(20000, a, rng)) for _ in range(5)]
    exact = (1 + a) / (2 * (1 - a))
    assert np.mean(taus) == pytest.approx(exact, rel=0.15)


def test_block_bootstrap_covers_the_mean_of_a_correlated_series():
    """Coverage of the 95% interval of the mean of AR(1) series (a = 0.9, tau_int = 9.5) is about 95%;
    an interval that ignores the correlation (blocks of 1) covers far less."""
    rng = np.random.default_rng(7)
    n_series, n = 200, 1000
    covered = naive = 0
    independent = []
    for k in range(n_series):
        x = ar1(n, 0.9, rng)
        est = block_bootstrap(x, n_boot=400, seed=k)
        covered += est.low <= 0.0 <= est.high
        bad = block_bootstrap(x, n_boot=400, seed=k, block_length=1)
        naive += bad.low <= 0.0 <= bad.high
        independent.append(est.n_independent)
    assert np.median(independent) == pytest.approx(n / (2 * 9.5), rel=0.3)
    coverage = covered / n_series
    assert 0.87 <= coverage <= 0.99, coverage  # measured 0.905 (about 50 independent samples per series)
    assert naive / n_series < 0.6  # the correlation matters: independent resampling is far too narrow


def test_block_bootstrap_keeps_cells_of_a_frame_together():
    rng = np.random.default_rng(3)
    frames = rng.normal(size=(300, 20)) + rng.normal(size=(300, 1))  # a common shift per frame
    est = block_bootstrap(frames, lambda rows: float(np.mean(rows)), n_boot=500)
    assert est.low < est.value < est.high
    assert est.high - est.low > 2 * 1.96 * np.std(frames.mean(axis=1)) / np.sqrt(300) * 0.8


@pytest.mark.parametrize("eigenvalues, b", [((3, 2, 1), 0.5), ((3, 1, 1), 0.0), ((3, 3, 1), 1.0),
                                            ((-1, -2, -5), 0.75), ((2, 2, 2), np.nan)])
def test_lode_parameter_of_constructed_tensors(eigenvalues, b):
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # any orientation
    sigma = q @ np.diag(eigenvalues) @ q.T
    got = lode_parameter(sigma[None])[0]
    if np.isnan(b):
        assert np.isnan(got)
    else:
        assert got == pytest.approx(b, abs=1e-12)


def test_tensor_angle_of_constructed_tensors():
    a = np.diag([1.0, -1.0, 0.0])
    b = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # deviatoric, orthogonal to a
    angles = tensor_angle(np.stack([a, a, a, a]), np.stack([a, -a, b, np.zeros((3, 3))]))
    assert angles[:3] == pytest.approx([0.0, 180.0, 90.0], abs=1e-9)
    assert np.isnan(angles[3])
    c = np.cos(np.radians(30)) * a / np.linalg.norm(a) + np.sin(np.radians(30)) * b / np.linalg.norm(b)
    assert tensor_angle(a, c) == pytest.approx(30.0, abs=1e-9)


def test_fit_line_recovers_the_phi_I0_collapse():
    rng = np.random.default_rng(5)
    i0 = rng.uniform(0, 0.3, size=2000)
    phi = 0.635 - 0.123 * i0 + rng.normal(scale=0.002, size=i0.size)
    slope, intercept = fit_line(i0, phi)
    assert slope == pytest.approx(-0.123, abs=0.003)
    assert intercept == pytest.approx(0.635, abs=0.001)


def test_fit_mu_of_I_recovers_known_parameters():
    rng = np.random.default_rng(11)
    inertial = 10 ** rng.uniform(-3, 0, size=3000)
    mu = mu_of_I(inertial, 0.3, 0.7, 0.2) + rng.normal(scale=0.01, size=inertial.size)
    mu_s, mu_2, i_0 = fit_mu_of_I(inertial, mu)
    assert (mu_s, mu_2, i_0) == pytest.approx((0.3, 0.7, 0.2), rel=0.05)


def test_no_interval_where_one_block_is_the_whole_series():
    from granel.statistics.intervals import block_bootstrap

    trend = np.linspace(0.0, 1.0, 12)
    e = block_bootstrap(trend, n_boot=200, block_length=12)  # one block holds every frame
    assert e.value == pytest.approx(0.5) and e.block_length == 12
    assert np.isnan(e.low) and np.isnan(e.high)
    two = block_bootstrap(trend, n_boot=200, block_length=6)  # two blocks: an interval, and a wide one
    assert two.low < 0.5 < two.high and two.high - two.low > 0.5
