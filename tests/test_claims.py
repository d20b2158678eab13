"""The study's claims without a number, tested (granel.study.claims): each on synthetic data whose answer
is known, and each broken reading caught."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from granel.study.claims import (deforming_by_window, partial_rank_correlation, recompaction, strain_and_rate)


def _histories(phi, mu, e=None, i0=None, dt=0.1):
    n, m = phi.shape
    t = dt * np.arange(m)
    data = {"phi": (("tracer", "time"), phi), "mu": (("tracer", "time"), mu)}
    if e is not None:
        data["E_norm"] = (("tracer", "time"), e)
        data["I0"] = (("tracer", "time"), i0)
    return xr.Dataset(data, coords={"tracer": np.arange(n), "time": t})


def test_partial_rank_correlation_separates_a_confounder():
    """phi set by the rate alone; the strain grows with time and correlates with the rate: the raw
    correlation of phi with |E| is strong, its partial correlation given |I0| near 0."""
    rng = np.random.default_rng(0)
    i0 = rng.uniform(0, 0.3, 4000)
    e = 2.0 * i0 + rng.normal(0, 0.1, i0.size)
    phi = 0.635 - 0.12 * i0 + rng.normal(0, 0.002, i0.size)
    assert np.corrcoef(phi, e)[0, 1] < -0.5
    assert abs(partial_rank_correlation(phi, e, i0)) < 0.05
    assert partial_rank_correlation(phi, i0, e) < -0.8
    assert np.isnan(partial_rank_correlation(phi[:3], e[:3], i0[:3]))


def test_strain_and_rate_on_tracers():
    """Tracers whose phi follows |I0| and not |E|: the verdict's numbers say so, with intervals."""
    rng = np.random.default_rng(1)
    n, m = 30, 40
    i0 = rng.uniform(0, 0.3, (n, m))
    e = np.cumsum(rng.uniform(0, 0.05, (n, m)), axis=1)
    phi = 0.635 - 0.12 * i0 + rng.normal(0, 0.002, (n, m))
    out = strain_and_rate({"a": _histories(phi, np.full((n, m), 0.4), e, i0)}, arrest_time=np.inf, n_boot=100)
    dev = out["developed"]
    assert dev["phi_I0_given_E"]["high"] < -0.8
    assert dev["phi_E_given_I0"]["low"] < 0 < dev["phi_E_given_I0"]["high"] or abs(dev["phi_E_given_I0"]["value"]) < 0.1
    assert out["n_tracers"] == n
    assert dev["rate_over_strain"]["low"] > 0.5  # the rate sets phi: the gap's interval far above 0
    # the claim reversed (phi set by the strain, the rate noise) gives a gap below 0
    phi_strain = 0.635 - 0.05 * e + rng.normal(0, 0.002, (n, m))
    rev = strain_and_rate({"a": _histories(phi_strain, np.full((n, m), 0.4), e, i0)}, np.inf, n_boot=100)
    assert rev["developed"]["rate_over_strain"]["high"] < 0


def test_recompaction_low_mu_recompacts_more():
    """Failing tracers fall 0.03 then come back: by 0.01 where mu after the minimum is 0.2, not at all
    where it is 0.5. The low-mu group's rise is 0.01, the high-mu group's 0, the difference's interval
    above 0; swapping the groups' mu (the claim reversed) turns the difference negative."""
    m = 100
    t = 0.1 * np.arange(m)
    fall = np.clip((t - 2.0) * 0.02, 0, 0.03)
    back = np.clip((t - 5.0) * 0.01, 0, 0.01)
    phi_back = 0.63 - fall + back
    phi_flat = 0.63 - fall
    phi = np.vstack([np.tile(phi_back, (6, 1)), np.tile(phi_flat, (6, 1))])
    mu = np.vstack([np.full((6, m), 0.2), np.full((6, m), 0.5)])
    out = recompaction({"a": _histories(phi, mu)}, arrest_time=np.inf, n_boot=200)
    assert out["n_failing"] == 12
    assert out["low_mu"]["value"] == pytest.approx(0.01, abs=1e-9) and out["high_mu"]["value"] == pytest.approx(0.0)
    assert out["difference"]["low"] > 0
    assert out["fraction_recompacting"]["value"] == pytest.approx(0.5)
    reversed_ = recompaction({"a": _histories(phi, mu[::-1])}, arrest_time=np.inf, n_boot=200)
    assert reversed_["difference"]["high"] < 0


def test_deforming_boxes_against_the_window():
    """On the bundled run's 5d boxes: instantaneous, the fraction is the count of finite |D0| above the
    threshold; over a window, the same count on the window's averages (tensors first), one every
    quarter window; a window longer than the run has none."""
    from importlib import resources

    import granel
    from granel.measurement.grid import CellGrid
    from granel.study.windows import windowed

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        run = granel.load(path)
        _, boxes = granel.Measurement(CellGrid.for_box(run[0].box), blocks=(None, (2, 1, 2))).run(run)
        run.close()
    rows = deforming_by_window(boxes, 0.05, (1, 4, 10_000))
    d0 = boxes.D0_norm.values
    assert rows[0]["n_values"] == int(np.isfinite(d0).sum())
    assert rows[0]["fraction"] == pytest.approx(np.mean(d0[np.isfinite(d0)] > 0.05))
    w4 = windowed(boxes, 4, stride=1).D0_norm.values
    assert rows[1]["fraction"] == pytest.approx(np.mean(w4[np.isfinite(w4)] > 0.05))
    assert rows[1]["n_values"] == int(np.isfinite(w4).sum())
    assert rows[2]["fraction"] is None and rows[2]["n_values"] == 0
