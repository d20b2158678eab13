"""The dilation claim's readings (granel.study.dilation) on synthetic (phi, mu) paths with a known apex:
mu rises to mu_c at the failure time t_f at constant phi, then phi falls and mu decreases. Noise-free,
each estimator returns what its definition says; with noise of the size measured on tracers, each
estimator's bias is measured and bounded, and a broken reading (wrong reference, a fall looked for
after the fact) fails."""

from __future__ import annotations

import numpy as np
import pytest

from granel.study.dilation import (CHANGEPOINT_WINDOW, apex_index, changepoint_index, critical_mu,
                                   dilation_readings, failure_index, reading_key, running_mean, summary)

DT = 0.1  # tau between snapshots
MU0, PHI0 = 0.30, 0.625
FALL_RATE = 0.02  # phi per tau after the failure
MU_DROP = 0.08  # mu per tau after the failure


def _paths(t_fail, mu_c, n_t=120, noise_mu=0.0, noise_phi=0.0, seed=0):
    """(t, phi, mu) for tracers failing at ``t_fail`` (one per entry) at critical mu ``mu_c``."""
    rng = np.random.default_rng(seed)
    t = DT * np.arange(n_t)
    tf = np.asarray(t_fail, float)[:, None]
    mu = np.where(t < tf, MU0 + (mu_c - MU0) * t / tf, mu_c - MU_DROP * (t - tf))
    phi = np.where(t < tf, PHI0, PHI0 - FALL_RATE * (t - tf))
    mu = mu + noise_mu * rng.standard_normal(mu.shape)
    phi = phi + noise_phi * rng.standard_normal(phi.shape)
    return t, phi, mu


def test_running_mean_is_centred_and_nan_aware():
    a = np.array([[1.0, 2.0, np.nan, 4.0, 5.0]])
    assert running_mean(a, 1).tolist() == a.tolist() or np.array_equal(running_mean(a, 1), a, equal_nan=True)
    assert np.allclose(running_mean(a, 3), [[1.5, 1.5, 3.0, 4.5, 4.5]])
    assert np.allclose(running_mean(np.array([[np.nan, np.nan, 3.0]]), 3)[0, :2], [np.nan, 3.0], equal_nan=True)


def test_failure_index_for_each_reference():
    """phi rises from 0.60 to 0.63 by t = 3, then falls 0.02 per tau: 0.01 below the start (0.59) at
    t = 5, below the running maximum (0.62) at t = 3.5, below 0.635 (0.625) at t = 3.25 (index 33)."""
    t = DT * np.arange(80)
    phi = np.where(t < 3.0, 0.60 + 0.01 * t, 0.63 - FALL_RATE * (t - 3.0))[None, :]
    assert failure_index(phi, 0.01, "start")[0] == 51  # 0.63 - 0.02 (t - 3) < 0.59: t > 5
    assert failure_index(phi, 0.01, "running_max")[0] == 36  # < 0.62: t > 3.5
    assert failure_index(phi, 0.01, "random_close")[0] == 33  # < 0.625: t > 3.25
    # a tracer below the reference from its first snapshot has no history before the fall
    assert failure_index(np.full((1, 5), 0.5), 0.01, "random_close")[0] == -1
    with pytest.raises(ValueError, match="reference"):
        failure_index(phi, 0.01, "peak")


@pytest.mark.parametrize("t_fail", [2.0, 4.0, 7.5])
def test_each_estimator_noise_free(t_fail):
    mu_c = 0.6
    t, phi, mu = _paths([t_fail], mu_c)
    fall = failure_index(phi, 0.01, "start")
    assert t[fall[0]] == pytest.approx(t_fail + 0.01 / FALL_RATE + DT, abs=DT + 1e-9)
    assert critical_mu(t, phi, mu, fall, "max_before")[0] == pytest.approx(mu_c, abs=1e-9)
    assert apex_index(phi[0], mu[0]) == round(t_fail / DT)
    assert critical_mu(t, phi, mu, fall, "apex")[0] == pytest.approx(mu_c, abs=1e-9)
    # the change point is t_f; the mean over the tau before it lies half a tau of the rise below mu_c
    assert t[changepoint_index(t, phi[0], int(fall[0]))] == pytest.approx(t_fail, abs=1e-9)
    slope = (mu_c - MU0) / t_fail
    window = min(CHANGEPOINT_WINDOW, t_fail)
    assert critical_mu(t, phi, mu, fall, "changepoint")[0] == pytest.approx(mu_c - 0.5 * slope * window, abs=1e-9)


def test_estimator_bias_with_tracer_noise():
    """200 tracers failing at 1.5-8 tau, noise of 0.03 on mu and 0.002 on phi per snapshot (0.1 tau).
    Measured (three seeds): the largest raw mu before the fall +0.030 to +0.032 above mu_c, over 3
    snapshots +0.007 to +0.010, over 5 -0.002 to 0.000; the apex alike (+0.028 to +0.031 raw, -0.004
    to -0.002 over 5); the change point's mean -0.028 to -0.031 (its noise-free bias, half a tau of
    the rise, is -0.025 to -0.027). Each bias is bounded here, so a change of an estimator that moves
    it is seen."""
    rng = np.random.default_rng(3)
    t_fail = rng.uniform(1.5, 8.0, 200)
    mu_c = 0.55
    t, phi, mu = _paths(t_fail, mu_c, noise_mu=0.03, noise_phi=0.002, seed=4)
    phi_s = running_mean(phi, 3)
    fall = failure_index(phi_s, 0.01, "start")
    assert (fall >= 0).mean() > 0.95
    bias = {}
    for smoothing in (1, 3, 5):
        mu_s = running_mean(mu, smoothing)
        for est in ("max_before", "changepoint", "apex"):
            bias[(smoothing, est)] = float(np.nanmedian(critical_mu(t, phi_s, mu_s, fall, est)) - mu_c)
    assert 0.02 < bias[(1, "max_before")] < 0.045  # the largest of the noisy samples near the peak
    assert 0.02 < bias[(1, "apex")] < 0.045
    for est in ("max_before", "apex"):  # smoothing over 5 snapshots removes the noise's maximum
        assert abs(bias[(5, est)]) < 0.012 and bias[(3, est)] < bias[(1, est)]
    expected_cp = -0.5 * np.median((mu_c - MU0) / t_fail)  # the noise-free bias, half a tau of the rise
    for smoothing in (1, 3, 5):
        assert bias[(smoothing, "changepoint")] == pytest.approx(expected_cp, abs=0.012)


def test_a_broken_reading_is_caught():
    """Looking for the fall from the running maximum on a path that first compacts finds it earlier than
    from the start; a critical mu taken after the fall (mu rising after it) would exceed mu_c."""
    t = DT * np.arange(100)
    phi = np.where(t < 3.0, 0.60 + 0.01 * t, 0.63 - FALL_RATE * (t - 3.0))[None, :]
    mu = np.where(t < 3.0, 0.3 + 0.1 * t, 0.6 + 0.05 * (t - 3.0))[None, :]  # mu keeps rising after the fall
    late, early = failure_index(phi, 0.01, "start"), failure_index(phi, 0.01, "running_max")
    assert early[0] < late[0]
    assert critical_mu(t, phi, mu, early, "max_before")[0] < critical_mu(t, phi, mu, late, "max_before")[0]
    assert critical_mu(t, phi, mu, early, "max_before")[0] == pytest.approx(0.6 + 0.05 * (t[early[0]] - 3.0))


def test_dilation_readings_subsets_and_converse():
    """Two flows: failing tracers at mu_c 0.55, a few near a wall or failing during the start-up; the
    non-failing ones peak at 0.45. Every reading is there, the subsets drop what they say, and the
    converse sees the non-dilating peaks below the failing median."""
    t_fail = np.array([0.5, 3.0, 4.0, 5.0, 6.0, 7.0])
    t, phi, mu = _paths(t_fail, 0.55, n_t=100)
    calm_t = DT * np.arange(100)
    phi = np.vstack([phi, np.full((3, 100), PHI0)])
    mu = np.vstack([mu, np.tile(0.35 + 0.1 * np.sin(calm_t), (3, 1))])
    near = np.zeros(phi.shape, bool)
    near[1] = True  # the tracer failing at 3 tau stays by a wall
    flows = {"a": {"t": t, "phi": phi, "mu": mu, "startup_end": 1.5, "near": near},
             "b": {"t": t, "phi": phi, "mu": mu, "startup_end": None, "near": np.zeros_like(near)}}
    out = dilation_readings(flows, reference=0.6, n_boot=200)
    assert len(out["readings"]) == 81 and out["default"] == reading_key(3, 0.01, "start", "max_before")
    rec = out["readings"][reading_key(1, 0.01, "start", "max_before")]
    assert rec["all"]["n"] == 12 and rec["no_startup"]["n"] == 11 and rec["away"]["n"] == 11
    assert rec["no_startup_away"]["n"] == 10
    assert rec["all"]["median"] == pytest.approx(0.55) and rec["all"]["inside"] is False
    assert rec["converse"]["n"] == 6 and rec["converse"]["median"] < 0.46
    assert rec["converse"]["above_failing_median"] == 0.0
    assert out["spread"]["all"]["n_readings"] == 81


def test_summary_quantiles():
    s = summary(np.arange(1, 11, dtype=float), n_boot=200, reference=5.0)
    assert s["median"] == 5.5 and s["q90"] == pytest.approx(9.1) and s["low"] <= 5.5 <= s["high"]
    assert summary([])["median"] is None


def test_sampling_too_sparse_for_tracers_withholds_the_verdict():
    """Tracers that move 3 d between snapshots (an imported drain dumped every 5 tau near the slit) are
    not resolved: the sampling says so and the glance gives no tracer verdict."""
    from granel.study.dilation import MAX_TRACER_STEP, sampling_text, tracer_sampling
    from granel.study.verdicts import _dilation

    t = 5.0 * np.arange(6)
    x = np.tile(np.zeros(6), (4, 1))
    z = 40.0 - 3.0 * np.arange(6)[None, :].repeat(4, axis=0)
    bad = tracer_sampling(x, z, t)
    assert bad["step_q95"] == pytest.approx(3.0) and not bad["ok"] and bad["limit"] == MAX_TRACER_STEP
    fine = tracer_sampling(x, 40.0 - 0.2 * np.arange(6)[None, :].repeat(4, axis=0), 0.2 * np.arange(6))
    assert fine["ok"] and sampling_text({"sampling": {"drain": fine}}) is None
    text = sampling_text({"sampling": {"drain": bad}})
    assert "snapshots too far apart for tracers" in text and "5 tau apart" in text

    class _N:  # the parts of Numbers the glance reads
        lagrangian = {"sampling": {"drain": bad}, "dilation_mu": {"value": 0.6, "low": 0.5, "high": 0.7, "n": 10}}

    row = _dilation(_N())
    assert row[1].startswith("cannot tell: snapshots too far apart")
