"""Steady-flow detection on constructed discharge curves with a known steady interval (on a real
drainage: tests/engines/test_conformance_runs.py)."""

from __future__ import annotations

import numpy as np
import pytest

from granel.statistics.steady import steady_window


def _curve(times, t_on=2.0, t_off=8.0, rate=50.0, rng=None, noise=0.0):
    """Discharge that accelerates until t_on, is steady at ``rate`` until t_off, then slows to zero."""
    q = np.where(times < t_on, rate * times / t_on, np.where(times < t_off, rate, rate * np.exp(-(times - t_off))))
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(times))])
    if rng is not None:
        cumulative = np.round(cumulative + rng.normal(scale=noise, size=times.size))
    return cumulative


def test_finds_the_constructed_steady_interval():
    times = np.arange(0, 12.0001, 0.2)
    found = steady_window(times, _curve(times), tolerance=0.05, window=5)
    assert found is not None
    assert found.mean_rate == pytest.approx(50.0, rel=0.01)
    # the windowed rate near the end of the ramp is already within the tolerance
    assert 1.4 <= found.t_start <= 2.6 and 7.6 <= found.t_stop <= 8.6, found


def test_noisy_counts_still_give_the_interval():
    rng = np.random.default_rng(2)
    times = np.arange(0, 12.0001, 0.2)
    found = steady_window(times, _curve(times, rng=rng, noise=1.0), tolerance=0.1, window=5)
    assert found is not None and found.mean_rate == pytest.approx(50.0, rel=0.05)
    assert found.t_start < 3.5 and found.t_stop > 7.0


def test_no_steady_flow_is_none():
    times = np.arange(0, 10.0001, 0.2)
    accelerating = np.exp(times)  # the rate doubles every 0.7 tau
    assert steady_window(times, accelerating, tolerance=0.05, window=5) is None
    assert steady_window(times, np.zeros_like(times), tolerance=0.05) is None


def test_rate_series_mode():
    times = np.arange(0, 10.0001, 0.2)
    speed = np.where(times < 3, times / 3, 1.0)
    found = steady_window(times, speed, tolerance=0.02, window=3, cumulative=False)
    assert found is not None and found.t_start >= 2.6 and found.mean_rate == pytest.approx(1.0, rel=0.02)


def test_steady_window_of_a_drain_starts_once_particles_leave():
    from types import SimpleNamespace

    from granel.study.analysis import steady_of
    from granel.study.plans import PLANS

    times = np.round(np.arange(0, 12.01, 0.2), 10)
    gone = np.where(times < 2.0, 0.0, 60.0 * (times - 1.9))  # the slit opens at 0; the first leave at 2 tau
    run = SimpleNamespace(times=times, particle_counts=(6000 - np.floor(gone)).astype(int))
    plan = PLANS["quick"]
    window, series = steady_of(run, "drain", plan)
    assert window.t_start == pytest.approx(2.0) and window.t_stop == pytest.approx(11.8)
    assert window.mean_rate == pytest.approx(60.0, rel=0.03)
    assert series["quantity"] == "particles discharged"
