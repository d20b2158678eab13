"""The study's tests of postulates (granel.study.postulates) on constructed fields with known answers, and on
fields measured from the bundled LAMMPS run."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import granel
from granel.study.postulates import codirectionality, mean_coaxiality, mu_inside, phi_I0_fit


def _fields(rng, n_t=40, shape=(6, 1, 10), slope=-0.123, noise=0.002, i0_max=0.3):
    dims = ("time", "x", "y", "z")
    full = (n_t,) + shape
    i0 = rng.uniform(0.0, i0_max, size=full)
    phi = 0.635 + slope * i0 + rng.normal(scale=noise, size=full)
    phi[:, :, :, -1] = 0.1  # a top row outside the packing
    d0_norm = rng.uniform(0.0, 1.0, size=full)
    angle = np.where(d0_norm > 0.5, 12.0, 80.0)
    a = np.diag([1.0, -1.0, 0.0]) / np.sqrt(2)
    b = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) / np.sqrt(2)
    theta = np.radians(30.0)
    t0 = np.broadcast_to(np.cos(theta) * a + np.sin(theta) * b, full + (3, 3))
    d0 = np.broadcast_to(a, full + (3, 3))
    return xr.Dataset({
        "phi": (dims, phi), "mu": (dims, rng.uniform(0.2, 0.6, size=full)), "I0": (dims, i0),
        "I0_gamma": (dims, np.sqrt(2) * i0), "D0_norm": (dims, d0_norm), "coaxiality_angle": (dims, angle),
        "T0": (dims + ("i", "j"), t0.copy()), "D0": (dims + ("i", "j"), d0.copy()),
    })


def test_mu_inside_quantiles():
    fields = _fields(np.random.default_rng(0))
    found = mu_inside(fields, n_boot=300)
    for name, exact in (("q05", 0.22), ("median", 0.40), ("q95", 0.58)):
        est = found[name]
        assert est.low - 0.01 <= exact <= est.high + 0.01, (name, est)
        assert est.value == pytest.approx(exact, abs=0.015)


def test_mean_coaxiality_above_the_threshold():
    fields = _fields(np.random.default_rng(1))
    assert mean_coaxiality(fields, threshold=0.5, n_boot=200).value == pytest.approx(12.0)
    assert 12.0 < mean_coaxiality(fields, threshold=0.0, n_boot=200).value < 80.0


def test_codirectionality_of_rotated_tensors():
    found = codirectionality(_fields(np.random.default_rng(2)), threshold=0.0, n_boot=200)
    assert found["mean"].value == pytest.approx(30.0, abs=1e-9)
    assert found["std"].value == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("slope, reading", [(-0.123, "phi = 0.635 - 0.123 |I0|"),
                                            (-1 / 0.123, "|I0| = 0.123 (0.635 - phi)")])
def test_phi_I0_fit_recovers_the_line_and_names_the_reading(slope, reading):
    rng = np.random.default_rng(3)
    i0_max = min(0.3, 0.1 / abs(slope))  # phi stays above 0.5 (inside the packing)
    flows = [_fields(rng, slope=slope, i0_max=i0_max), _fields(rng, slope=slope, i0_max=i0_max)]
    fit = phi_I0_fit(flows, n_boot=300)
    assert fit.slope.low <= slope <= fit.slope.high
    assert fit.slope.value == pytest.approx(slope, rel=0.03)
    assert fit.intercept.value == pytest.approx(0.635, abs=0.002)
    assert fit.reading == reading
    assert fit.n_cells == 2 * 40 * 6 * 9
    gamma = phi_I0_fit(flows, norm="gamma_dot", n_boot=200)
    assert gamma.slope.value == pytest.approx(slope / np.sqrt(2), rel=0.03)


def test_I0_phi_fit_recovers_the_second_reading():
    from granel.study.postulates import I0_phi_fit

    rng = np.random.default_rng(4)
    flows = []
    for _ in range(2):  # |I0| = 0.123 (0.635 - phi) + noise, the second reading exactly as written
        f = _fields(rng)
        phi = rng.uniform(0.55, 0.635, size=f.phi.shape)
        phi[..., -1] = 0.1
        i0 = 0.123 * (0.635 - phi) + rng.normal(scale=2e-4, size=phi.shape)
        flows.append(f.assign(phi=(f.phi.dims, phi), I0=(f.phi.dims, i0)))
    found = I0_phi_fit(flows, n_boot=200)
    assert found["k"].value == pytest.approx(0.123, rel=0.02) and found["k"].low <= 0.123 <= found["k"].high
    assert found["phi_0"].value == pytest.approx(0.635, abs=0.002)
    other = phi_I0_fit(flows, n_boot=100)  # the first reading's regression of the same data: a different slope
    assert other.reading == "|I0| = 0.123 (0.635 - phi)"


def test_findings_on_a_real_run():
    """The bundled pushing flow (LAMMPS): every number is finite, on 5d boxes."""
    from importlib import resources

    from granel.measurement import CellGrid

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            grid = CellGrid.for_box(run[0].box)
            (fields,) = granel.Measurement(grid, blocks=((2, 1, 2),)).run(run)
    mu = mu_inside(fields, n_boot=200)
    assert 0.0 < mu["q05"].value < mu["median"].value < mu["q95"].value < 2.0
    assert np.isfinite(mean_coaxiality(fields, threshold=0.01, n_boot=200).value)
    assert np.isfinite(codirectionality(fields, threshold=0.01, n_boot=200)["mean"].value)
    fit = phi_I0_fit([fields], n_boot=200)
    assert np.isfinite(fit.slope.value) and fit.n_cells > 0
