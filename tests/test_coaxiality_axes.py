"""The four readings of the coaxiality angle (granel.measurement.principal.derive): tensors built with
known axes, where the tensile and the compressive pairs differ (Lode parameter near 0: the least
compressive stress axis nearly degenerate with the intermediate one) and where the 3D compressive
angle and its projection on x-z differ (an axis tilted out of the plane)."""

from __future__ import annotations

import numpy as np
import pytest

from granel.measurement.coaxiality import CoaxialityPlane
from granel.measurement.principal import derive, principal_direction, projected_angle_deg
from granel.statistics.intervals import lode_parameter


def _rot_y(angle_deg):
    """Rotation about y by ``angle_deg``: x goes toward -z for positive angles (x-z plane rotation)."""
    a = np.radians(angle_deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _tensor(axes, values):
    """sum_k values[k] a_k a_k^T with the axes the columns of ``axes``."""
    return axes @ np.diag(values) @ axes.T


def _lode_zero_pair(theta, alpha, eps=0.02):
    """A stress (tension positive) whose most compressive axis lies in x-z at ``theta`` deg, its most
    tensile along y, only ``eps`` above the intermediate (in x-z): Lode parameter near 0; and a
    deformation rate compressing most along ``theta + alpha``, extending along the in-plane normal."""
    R = _rot_y(theta)
    stress_axes = np.stack([R @ [1, 0, 0], [0, 1, 0], R @ [0, 0, 1]], axis=1)
    T = _tensor(stress_axes, [-3.0, -1.0 + eps, -1.0])  # compressive, tensile (y), intermediate
    Q = _rot_y(theta + alpha)
    rate_axes = np.stack([Q @ [1, 0, 0], [0, 1, 0], Q @ [0, 0, 1]], axis=1)
    L = _tensor(rate_axes, [-0.1, 0.0, 0.1])  # compressive, intermediate (y), extensional
    return T, L


@pytest.mark.parametrize("theta, alpha", [(0.0, 12.0), (30.0, 25.0), (-60.0, 7.5), (80.0, 40.0)])
def test_tensile_and_compressive_pairs_differ_at_lode_zero(theta, alpha):
    T, L = _lode_zero_pair(theta, alpha)
    out = derive(T, L, diameter=1.0, rho_s=6 / np.pi)
    # compression positive: sigma = eig(-T) = 3, 1, 1 - eps; b = (sigma2 - sigma3)/(sigma1 - sigma3) near 0
    assert lode_parameter(-T[None])[0] == pytest.approx(0.01, abs=0.005)
    assert out[CoaxialityPlane.COMPRESSIVE.field] == pytest.approx(alpha, abs=1e-6)
    assert out[CoaxialityPlane.PROJECTED.field] == pytest.approx(alpha, abs=1e-6)
    assert out[CoaxialityPlane.XZ.field] == pytest.approx(alpha, abs=1e-6)
    # the most tensile stress axis is y, the most extensional rate axis in the plane: 90 degrees
    assert out[CoaxialityPlane.THREE_D.field] == pytest.approx(90.0, abs=1e-6)
    assert np.allclose(np.abs(out["T0_dir"]), [0, 1, 0])
    assert np.allclose(np.abs(out["T0_dir_compressive"]), np.abs(_rot_y(theta) @ [1, 0, 0]))


@pytest.mark.parametrize("tilt, alpha", [(20.0, 10.0), (45.0, 30.0), (60.0, 0.0)])
def test_projection_differs_from_the_3d_angle_out_of_the_plane(tilt, alpha):
    """T0's most compressive axis tilted out of x-z by ``tilt`` toward y; D0's in x-z at ``alpha``: the
    3D angle is arccos(cos(tilt) cos(alpha)), the projected one alpha."""
    b = np.radians(tilt)
    c = np.array([np.cos(b), np.sin(b), 0.0])
    n1 = np.array([-np.sin(b), np.cos(b), 0.0])
    stress_axes = np.stack([c, n1, [0, 0, 1]], axis=1)
    T = _tensor(stress_axes, [-3.0, -1.5, -1.0])
    Q = _rot_y(-alpha)  # x rotated toward +z by alpha
    rate_axes = np.stack([Q @ [1, 0, 0], [0, 1, 0], Q @ [0, 0, 1]], axis=1)
    L = _tensor(rate_axes, [-0.2, 0.05, 0.15])
    out = derive(T, L, diameter=1.0, rho_s=1.0)
    expected_3d = np.degrees(np.arccos(np.cos(b) * np.cos(np.radians(alpha))))
    assert out[CoaxialityPlane.COMPRESSIVE.field] == pytest.approx(expected_3d, abs=1e-6)
    assert out[CoaxialityPlane.PROJECTED.field] == pytest.approx(alpha, abs=1e-6)


def test_principal_direction_smallest_and_projection_edge_cases():
    A = np.diag([2.0, -1.0, 0.5])
    assert np.allclose(principal_direction(A, "smallest"), [0, 1, 0])
    assert np.allclose(principal_direction(A), [1, 0, 0])
    with pytest.raises(ValueError, match="largest"):
        principal_direction(A, "middle")
    # an axis along y has no projection on x-z: NaN, not an arbitrary angle
    assert np.isnan(projected_angle_deg([0, 1, 0], [1, 0, 0]))
    # axes are unsigned: a flipped axis gives the same angle, folded into [0, 90]
    assert projected_angle_deg([1, 0, 0], [-np.cos(0.3), 0.2, -np.sin(0.3)]) == pytest.approx(np.degrees(0.3))
    assert projected_angle_deg([1, 0, 0], [0.1, 0, 1]) == pytest.approx(90 - np.degrees(np.arctan(0.1)))


def test_each_reading_names_its_field_and_the_broken_reading_is_caught():
    """Every reading has a field derive() fills, distinct; swapping the compressive pair for the tensile
    one (the earlier default) breaks the Lode-zero case by 90 - alpha degrees."""
    T, L = _lode_zero_pair(10.0, 12.0)
    out = derive(T, L, diameter=1.0, rho_s=1.0)
    fields = {p.field for p in CoaxialityPlane}
    assert len(fields) == 4 and fields <= set(out)
    assert abs(out[CoaxialityPlane.THREE_D.field] - out[CoaxialityPlane.COMPRESSIVE.field]) == pytest.approx(78.0, abs=1e-6)


def test_readings_pooled_over_flows():
    """Two flows with intervals pool to the value-weighted mean, the half-widths in quadrature with the
    same weights; a flow without an interval is left out and named."""
    from granel.study.readings import READINGS, pooled_readings

    def rec(value, low, high, n):
        return {"estimate": {"value": value, "low": low, "high": high, "level": 0.95, "block_length": 3,
                             "n_independent": 10.0}, "n_values": n}

    name = "instantaneous_3d_compressive"
    flows = {"a": {"readings": {name: rec(10.0, 8.0, 12.0, 100)}},
             "b": {"readings": {name: rec(20.0, 17.0, 23.0, 300)}},
             "c": {"readings": {name: rec(50.0, None, None, 5)}}}
    out = pooled_readings(flows)
    e = out["readings"][name]["estimate"]
    assert e["value"] == pytest.approx(0.25 * 10 + 0.75 * 20)
    assert e["value"] - e["low"] == pytest.approx(np.hypot(0.25 * 2, 0.75 * 3))
    assert out["readings"][name]["left_out"] == ["c"] and out["readings"][name]["flows"] == 2
    assert set(out["readings"]) == set(READINGS) and out["readings"]["instantaneous_xz"] is None
