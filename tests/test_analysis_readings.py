"""The reproduction's readings of the study's open definitions (granel.study.analysis), on constructed fields
with known answers: the coaxiality angle in 3D and in the x-z plane, windows of averaged tensors
against averaged angles, overlapping against disjoint windows, and the wall test."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

import granel
from granel.measurement.datasets import _dataset
from granel.measurement.registry import PRIMARY


def _rot_y(a):
    """Rotation by ``a`` (radians) within the x-z plane (about y)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def _rot_z(a):
    """Rotation by ``a`` (radians) about z: takes x toward y."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _frame(t, stress, gradient, shape=(3, 1, 4), time=0.0):
    """One measured frame of ``shape`` elements, every one with the contact stress ``stress`` and the
    velocity gradient ``gradient``, every derived field from granel's own derivation."""
    n = shape
    arrays = {"phi": np.full(n, 0.6), "n_particles": np.full(n, 40, np.int64),
              "T": np.broadcast_to(stress, n + (3, 3)).copy(), "T_kinetic": np.zeros(n + (3, 3)),
              "v0": np.zeros(n + (3,)), "L": np.broadcast_to(gradient, n + (3, 3)).copy(),
              "kinematics_valid": np.ones(n, bool), "dv": np.full(n, 0.01), "granular_temperature": np.full(n, 1e-4 / 3),
              "dw": np.full(n, 0.1)}
    assert set(arrays) == set(PRIMARY)
    centres = (5.0 * np.arange(n[0]) - 5.0, np.array([4.0]), 5.0 * np.arange(n[2]) + 2.5)
    ds = _dataset(arrays, centres, {"time": time, "element_size": [5.0, 8.0, 5.0], "diameter": 1.0,
                                    "rho_s": 6 / math.pi, "min_particles": 4, "n_frames_averaged": 1})
    return granel.time_average([ds])  # one frame: every field derived from T and L


def _series(stresses, gradients, **kw):
    frames = [_frame(k, s, g, time=0.2 * k, **kw) for k, (s, g) in enumerate(zip(stresses, gradients))]
    return xr.concat(frames, dim="time", coords="minimal", compat="override",
                     combine_attrs="drop_conflicts").assign_coords(time=0.2 * np.arange(len(frames)))


#: D0 = diag(a, 0, -a): extension along x
SHEAR = np.diag([0.1, 0.0, -0.1])


def _stress(delta, gamma):
    """-p 1 plus a deviator whose most tensile axis is x turned by ``gamma`` toward y and then by
    ``delta`` within the x-z plane; the x-z block's major axis then lies at ``delta`` from x."""
    r = _rot_y(delta) @ _rot_z(gamma)
    return -1.0 * np.eye(3) + r @ np.diag([0.3, 0.1, -0.4]) @ r.T


def test_3d_and_in_plane_angles_differ_by_the_known_tilt():
    from granel.study.readings import coaxiality_readings
    from granel.study.postulates import mean_coaxiality

    delta, gamma = math.radians(10.0), math.radians(30.0)
    boxes = _series([_stress(delta, gamma)] * 8, [SHEAR] * 8)
    found = coaxiality_readings(boxes, 0.01, n_boot=50)
    exact_3d = math.degrees(math.acos(math.cos(delta) * math.cos(gamma)))  # 31.47 deg
    assert found["instantaneous_3d"]["estimate"]["value"] == pytest.approx(exact_3d, abs=1e-6)
    assert found["instantaneous_xz"]["estimate"]["value"] == pytest.approx(10.0, abs=1e-6)
    assert found["instantaneous_3d"]["n_values"] == 8 * 12 and found["instantaneous_3d"]["n_samples"] == 8
    assert found["instantaneous_3d"]["estimate"]["value"] == pytest.approx(
        mean_coaxiality(boxes, 0.01, n_boot=50).value)  # the findings' own estimate
    assert found["window20_tensors_overlapping_xz"] is None  # 8 snapshots: no 20-snapshot window, said
    assert found["window20_angles_disjoint_3d"] is None


def _alternating(n, phi_deg=15.0):
    """D0 whose in-plane extension axis alternates between +phi and -phi from x (tan 2 phi = b / a),
    with a stress coaxial with their mean: every snapshot's angle is phi, the tensors' mean angle 0."""
    b = 0.1 * math.tan(math.radians(2 * phi_deg))
    gradients = [SHEAR + (1 if k % 2 else -1) * b * np.array([[0, 0, 1.0], [0, 0, 0], [1.0, 0, 0]]) for k in range(n)]
    return _series([_stress(0.0, 0.0)] * n, gradients)


def test_windows_of_tensors_against_windows_of_angles():
    from granel.study.readings import coaxiality_readings

    boxes = _alternating(60)
    found = coaxiality_readings(boxes, 0.01, n_boot=50)
    value = lambda name: found[name]["estimate"]["value"]  # noqa: E731
    for plane in ("3d", "xz"):
        assert value(f"instantaneous_{plane}") == pytest.approx(15.0, abs=1e-6)
        for windows in ("overlapping", "disjoint"):
            # the mean of the snapshots' angles is the snapshots' angle; the mean tensors are coaxial
            assert value(f"window20_angles_{windows}_{plane}") == pytest.approx(15.0, abs=1e-6)
            assert value(f"window20_tensors_{windows}_{plane}") == pytest.approx(0.0, abs=1e-6)
    assert found["window20_tensors_overlapping_xz"]["n_samples"] == 41  # a window every snapshot
    assert found["window20_tensors_disjoint_xz"]["n_samples"] == 3  # a window every 20 snapshots


def test_overlapping_windows_are_resampled_as_correlated():
    """Blocks of overlapping windows span at least the window (the snapshots two windows share), and
    the independent samples they claim are no more than the disjoint windows that fit."""
    from granel.study.readings import coaxiality_readings

    rng = np.random.default_rng(0)
    n = 120
    gradients = [SHEAR + rng.normal(scale=0.03, size=(3, 3)) for _ in range(n)]
    boxes = _series([_stress(0.0, 0.0)] * n, gradients)
    found = coaxiality_readings(boxes, 0.01, n_boot=100)
    over = found["window20_tensors_overlapping_xz"]["estimate"]
    inst = found["instantaneous_xz"]["estimate"]
    assert over["block_length"] >= 20 + inst["block_length"] - 1
    assert over["n_independent"] <= 3 * 101 / (over["block_length"] - 1) + 1e-9
    assert over["n_independent"] < inst["n_independent"]
    assert over["low"] is not None  # 101 windows hold at least two such blocks
    assert 0 < over["value"] < inst["value"]  # averaging the noisy tensors first brings the axes together


def test_too_few_disjoint_windows_give_no_interval():
    from granel.study.readings import coaxiality_readings

    found = coaxiality_readings(_alternating(30), 0.01, n_boot=50)
    one = found["window20_tensors_disjoint_xz"]
    assert one["n_samples"] == 1 and one["estimate"]["value"] == pytest.approx(0.0, abs=1e-6)
    assert one["estimate"]["low"] is None and one["estimate"]["high"] is None  # "no interval", not a false one


def test_threshold_verdicts_name_the_thresholds_where_each_verdict_holds():
    from granel.study.readings import threshold_verdicts

    def row(t, low, high):
        e = {"value": (low + high) / 2, "low": low, "high": high}
        return {"threshold": t, "readings": {"instantaneous_xz": {"estimate": e}}}

    rows = [row(0.005, 20, 30), row(0.02, 8, 16), row(0.1, 2, 6),
            {"threshold": 0.5, "readings": {"instantaneous_xz": {"estimate": {"value": 3, "low": None, "high": None}}}}]
    v = threshold_verdicts(rows)["instantaneous_xz"]
    assert v["study"] == 12.0
    assert (v["below"], v["inside"], v["above"], v["no_interval"]) == ([0.005], [0.02], [0.1], [0.5])


# ------------------------------------------------------------------ the wall test


def _silo(n_t=6, width=20.0, surface=25.0, low_column=3, low_surface=20.0, near_mu=0.3, far_mu=0.5):
    """2.5d cells of a silo of ``width`` (walls at +-width/2, base at z = 0) filled to ``surface``
    (``low_surface`` in column ``low_column``), with mu = ``near_mu`` in the cells that reach within 5d
    of a wall, the base or the free surface and ``far_mu`` elsewhere; and phi = 0.635 - 0.123 |I0| in
    those far cells, 0.58 in the near ones."""
    x = -width / 2 + 1.25 + 2.5 * np.arange(int(width / 2.5))
    z = 1.25 + 2.5 * np.arange(14)
    top = np.where(np.arange(x.size) == low_column, low_surface, surface)
    filled = (z[None, :] + 1.25) <= top[:, None] + 1e-9
    near = ((np.minimum(x - 1.25 + width / 2, width / 2 - x - 1.25) < 5.0)[:, None] | (z - 1.25 < 5.0)[None, :] |
            (top[:, None] - (z[None, :] + 1.25) < 5.0))
    rng = np.random.default_rng(1)
    shape = (n_t, x.size, 1, z.size)
    i0 = rng.uniform(0.0, 0.4, size=shape)
    phi = np.where(filled[None, :, None, :], np.where(near[None, :, None, :], 0.58, 0.635 - 0.123 * i0), 0.1)
    mu = np.where(near[None, :, None, :], near_mu, far_mu) + rng.normal(scale=1e-3, size=shape)
    dims = ("time", "x", "y", "z")
    coords = {"time": 0.2 * np.arange(n_t), "x": x, "y": [4.0], "z": z}
    cells = xr.Dataset({"phi": (dims, phi), "mu": (dims, mu), "I0": (dims, i0), "I0_gamma": (dims, np.sqrt(2) * i0),
                        "D0_norm": (dims, np.full(shape, 0.1))}, coords=coords,
                       attrs={"element_size": [2.5, 8.0, 2.5]})
    return cells, near, filled


def _boxes(cells, near_angle=40.0, far_angle=10.0):
    """5d boxes over the cells (2 x 2 blocks), angle ``near_angle`` in the boxes that hold a near cell."""
    from granel.study.boundaries import boundary_distance

    xb = cells.x.values.reshape(-1, 2).mean(axis=1)
    zb = cells.z.values.reshape(-1, 2).mean(axis=1)
    n_t = cells.sizes["time"]
    shape = (n_t, xb.size, 1, zb.size)
    dims = ("time", "x", "y", "z")
    phi = cells.phi.values.reshape(n_t, xb.size, 2, 1, zb.size, 2).mean(axis=(2, 5))
    boxes = xr.Dataset({"phi": (dims, phi), "D0_norm": (dims, np.full(shape, 0.1))},
                       coords={"time": cells.time, "x": xb, "y": [4.0], "z": zb}, attrs={"element_size": [5.0, 8.0, 5.0]})
    d = boundary_distance(boxes, cells, (-10.0, 10.0), np.zeros(n_t)).transpose("time", "x", "z").values[:, :, None, :]
    angle = np.where(d >= 5.0, far_angle, near_angle)
    return boxes.assign(coaxiality_angle=(dims, angle), coaxiality_angle_xz=(dims, angle / 2),
                        coaxiality_angle_compressive=(dims, angle * 0.75), coaxiality_angle_projected=(dims, angle / 3))


def test_free_surface_and_boundary_distance():
    from granel.study.boundaries import boundary_distance, free_surface

    cells, near, filled = _silo()
    surface = free_surface(cells)
    assert surface.shape == (6, 8)
    assert surface[0].tolist() == [25.0, 25.0, 25.0, 20.0, 25.0, 25.0, 25.0, 25.0]
    d = boundary_distance(cells, cells, (-10.0, 10.0), np.zeros(6)).isel(time=0)
    assert float(d.sel(x=-8.75, z=1.25)) == 0.0  # the corner cell touches the wall and the base
    assert float(d.sel(x=-1.25, z=11.25)) == pytest.approx(7.5)  # 7.5 from the left wall, 10 from the base, 12.5 from the surface
    assert float(d.sel(x=1.25, z=11.25)) == pytest.approx(7.5)
    assert float(d.sel(x=-1.25, z=16.25)) == pytest.approx(2.5)  # column 3's surface at 20: the cell's top is 17.5
    assert ((d.values < 5.0) == near).all()  # the cells the construction calls near, exactly
    boxes = _boxes(cells)
    db = boundary_distance(boxes, cells, (-10.0, 10.0), np.zeros(6)).isel(time=0)
    assert float(db.sel(x=-2.5, z=12.5)) == pytest.approx(5.0)  # x from -5 to 0 (5 from the wall); its columns' surface 20
    assert float(db.sel(x=2.5, z=12.5)) == pytest.approx(5.0)  # z from 10 to 15: 10 from the surface, 5 from the wall


def test_the_wall_test_removes_the_near_boundary_cells():
    from granel.study.boundaries import away_from_walls
    from granel.study.postulates import mu_inside, phi_I0_fit

    cells, near, filled = _silo()
    boxes = _boxes(cells)
    plan = SimpleNamespace(n_boot=60, coaxiality_threshold=0.01)
    record, kept = away_from_walls(cells, boxes, (-10.0, 10.0), np.zeros(6), plan)
    assert record["distances"] == [2.5, 5.0, 7.5] and record["headline"] == 5.0 and record["walls_x"] == [-10.0, 10.0]
    rows = {r["distance"]: r for r in record["by_distance"]}
    everything = mu_inside(cells, n_boot=60)
    assert everything["q05"].value == pytest.approx(0.3, abs=0.01)  # the near cells pull mu's 5 % down
    at5 = rows[5.0]
    for q in ("q05", "median", "q95"):  # without them only the far cells' mu is left
        assert at5["mu_inside"][q]["value"] == pytest.approx(0.5, abs=0.005)
    assert at5["n_cell_values"] == 6 * int((filled & ~near).sum())
    assert rows[7.5]["n_cell_values"] < at5["n_cell_values"] < rows[2.5]["n_cell_values"]
    coax = at5["coaxiality"]["readings"]
    assert coax["instantaneous_3d"]["estimate"]["value"] == pytest.approx(10.0)
    assert coax["instantaneous_xz"]["estimate"]["value"] == pytest.approx(5.0)
    from granel.study.readings import coaxiality_readings

    every_box = coaxiality_readings(boxes, 0.01, n_boot=60)["instantaneous_3d"]["estimate"]["value"]
    assert 10.0 < every_box < 40.0  # the near boxes' 40 degrees are in the all-boxes mean
    fit_all = phi_I0_fit([cells], n_boot=60)
    fit_away = phi_I0_fit([kept[5.0]], n_boot=60)
    assert fit_away.slope.value == pytest.approx(-0.123, abs=1e-6)  # the far cells' line, exactly
    assert fit_away.intercept.value == pytest.approx(0.635, abs=1e-6)
    assert abs(fit_all.intercept.value - 0.635) > 0.005  # the near cells' looser packing moves the fit


def test_the_push_base_follows_the_moving_block():
    from granel.study.boundaries import boundary_distance

    cells, _, _ = _silo()
    base = 7.5 + 0.2 * cells.time.values  # frozen_below + speed t
    d = boundary_distance(cells, cells, (-10.0, 10.0), base)
    assert float(d.isel(time=0).sel(x=-1.25, z=13.75)) == pytest.approx(5.0)  # 12.5 - 7.5
    assert float(d.isel(time=5).sel(x=-1.25, z=13.75)) == pytest.approx(4.8)  # the block rose 0.2 d


def test_principal_figure_draws_either_reading(tmp_path):
    """In the x-z reading each box shows the two axes of the tensors' x-z blocks, the major one at the
    known in-plane angle; in the 3D reading the three eigenvectors, projected."""
    from granel.study.maps import principal_figure

    delta, gamma = math.radians(10.0), math.radians(30.0)
    boxes = _series([_stress(delta, gamma)] * 2, [SHEAR] * 2)
    state = {"t = 0": boxes.isel(time=0)}
    in_plane = principal_figure(state, 0.01, tmp_path / "xz.png", plane="xz").axes[0]
    projected = principal_figure(state, 0.01, tmp_path / "3d.png", plane="3d").axes[0]
    assert len(in_plane.collections) == 2 + 2 and len(projected.collections) == 3 + 2  # T0 axes + D0 max, min
    red = [c for c in in_plane.collections if np.allclose(c.get_colors()[0][:3], (0.839, 0.153, 0.157), atol=0.01)]
    (a, b) = red[0].get_segments()[0]
    assert math.degrees(math.atan2(b[1] - a[1], b[0] - a[0])) % 180 == pytest.approx(10.0, abs=1e-6)
    assert "x-z plane" in in_plane.figure._suptitle.get_text() and "3D" in projected.figure._suptitle.get_text()


def test_a_selection_keeps_windows_of_elements_kept_in_all_their_snapshots():
    from granel.study.readings import Windows, coaxiality_readings

    boxes = _alternating(40)
    keep = np.ones((40, 12), bool)
    keep[5, :6] = False  # half the boxes left out in one snapshot: out of every window that holds it
    fresh = coaxiality_readings(boxes, 0.01, n_boot=30, keep=keep)
    reused = coaxiality_readings(boxes, 0.01, n_boot=30, windows=Windows(boxes).kept(keep))
    assert fresh == reused
    assert fresh["instantaneous_xz"]["n_values"] == 40 * 12 - 6
    assert fresh["window20_tensors_overlapping_xz"]["n_values"] == 21 * 12 - 6 * 6  # windows 0-5 hold snapshot 5
