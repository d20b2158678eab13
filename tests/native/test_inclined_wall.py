"""The inclined wall (a LAMMPS ``region prism ... side out``) in the native kernel: its geometry against a
brute-force nearest point, and a single sphere against LAMMPS on the same input.

* :func:`granel.simulation.engines.native.physics.prism_gap` gives, for points around the solid
  parallelogram, the distance and direction to its nearest boundary point (a face, or a corner: the
  prism's edges along y) as a dense sampling of the boundary does, and no contact inside the solid;
* one sphere thrown at the wedge hopper's left inclined face (spinning, oblique), at the lower edge of
  that wall from below (the slit's edge, the plug removed) and at the wall's bottom face from below: the
  force and torque in contact and position, velocity and spin after the collision agree with LAMMPS's
  ``fix wall/gran/region`` on a ``prism`` to 1e-9 (relative), as the silo's walls do
  (tests/native/test_against_lammps.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granel.model.contact_law import HookeanHistory
from granel.model.geometry import WedgeHopper
from granel.simulation.engines.native.physics import prism_gap

from tests.helpers import skip_without_lammps

HOPPER = WedgeHopper(10.0, 8.0, 6.0, 30.0)
LEFT = HOPPER.inclined[0]


def _nearest_by_sampling(poly: np.ndarray, x: float, z: float, n: int = 20001):
    best = (math.inf, None)
    for k in range(4):
        a, b = poly[k], poly[(k + 1) % 4]
        s = np.linspace(0.0, 1.0, n)
        pts = a[None, :] + s[:, None] * (b - a)[None, :]
        d = np.hypot(x - pts[:, 0], z - pts[:, 1])
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (float(d[j]), pts[j])
    return best


def test_prism_gap_is_the_nearest_point_of_the_solid():
    rng = np.random.default_rng(5)
    poly = LEFT.polygon()
    w = (LEFT.xlo, LEFT.xhi, LEFT.zlo, LEFT.zhi, LEFT.tilt)
    inside = outside = 0
    for _ in range(400):
        x, z = rng.uniform(-11.0, -1.5), rng.uniform(-1.5, 7.0)
        touching, dx, dy, dz, r = prism_gap(*w, x, z, 0.9)
        dist, point = _nearest_by_sampling(poly, x, z)
        from granel.model.surfaces import in_polygon as _in_polygon
        if _in_polygon(poly, x, z):
            assert not touching
            inside += 1
            continue
        if dist < 0.9 - 1e-3:
            outside += 1
            assert touching
            assert r == pytest.approx(dist, abs=2e-3)
            np.testing.assert_allclose((x - dx, z - dz), point, atol=2e-3)
        elif dist > 0.9 + 1e-3:
            assert not touching
    assert inside > 20 and outside > 20


def _cases():
    t, c30, s30 = math.tan(math.radians(30.0)), math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    n = np.array([c30, 0.0, s30])  # the left face's outward normal (into the hopper)
    face = np.array([-3.0 - 1.5 * t, 4.0, 1.5]) + 0.503 * n
    # the lower edge (-3, 0) is the nearest point for centres between its faces' normals, (0, -1) and n
    edge = np.array([-3.0, 4.0, 0.0]) + 0.503 * np.array([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    return {  # (centre 0.003 d from the wall, velocity, spin, the slit open)
        "face": (face, -n + np.array([0.3, 0.2, -0.5]), np.array([1.0, -2.0, 3.0]), False),
        "slit edge": (edge, np.array([-1.0, 0.0, 1.2]), np.array([0.0, 2.0, 0.0]), True),
        "bottom face": (np.array([-4.5, 1.0, -0.503]), np.array([0.8, 0.1, 1.0]), np.array([0.5, 0.0, -1.0]), True),
    }


def _state(engine):
    if engine.name == "lammps":
        lmp = engine.lmp
        return {k: np.array(lmp.numpy.extract_atom(k)[:1], dtype=float)[0] for k in ("x", "v", "omega", "f", "torque")}
    s = engine.s
    return {k: getattr(s, k)[0].copy() for k in ("x", "v", "omega", "f", "torque")}


def _run(engine, case, steps):
    """One sphere of ``case`` thrown at the hopper's left wall without gravity: its state after ``steps``
    steps in one run (LAMMPS re-evaluates forces at the start of each run, which a split run would see
    mid-contact), and the frame."""
    x, v, w, open_slit = _cases()[case]
    try:
        engine.build(HOPPER, HookeanHistory(), dt=1e-4, gravity=0.0, bottom=-5.0, top=20.0)
        if open_slit:
            engine.remove_part("slit")
        engine.insert(x[None], v[None], w[None], diameter=1.0, density=6.0 / math.pi)
        engine.advance(steps)
        return _state(engine), engine.snapshot(steps * 1e-4)
    finally:
        engine.close()


@pytest.mark.lammps
@pytest.mark.parametrize("case", list(_cases()))
def test_one_sphere_on_the_inclined_wall_agrees_with_lammps(case):
    skip_without_lammps()
    from granel.simulation.engines.lammps import LammpsEngine
    from granel.simulation.engines.native import NativeEngine

    (mid_a, frame_a), (mid_b, frame_b) = (_run(e, case, 40) for e in (LammpsEngine(), NativeEngine(threads=1)))
    assert np.linalg.norm(mid_a["f"]) > 100.0, "in contact with the wall after 40 steps (a collision lasts ~70)"
    assert len(frame_a.contacts) == len(frame_b.contacts) == 1
    np.testing.assert_allclose(frame_b.contacts.point, frame_a.contacts.point, rtol=0, atol=1e-9)
    for name in ("f", "torque"):
        scale = max(np.max(np.abs(mid_a[name])), 1e-300)
        assert np.max(np.abs(mid_a[name] - mid_b[name])) / scale < 1e-9, (name, mid_a[name], mid_b[name])
    (end_a, _), (end_b, _) = (_run(e, case, 400) for e in (LammpsEngine(), NativeEngine(threads=1)))
    for name in ("x", "v", "omega"):
        scale = np.max(np.abs(end_a[name]))
        assert np.max(np.abs(end_a[name] - end_b[name])) / scale < 1e-9, (name, end_a[name], end_b[name])
    assert np.dot(end_a["v"], _cases()[case][1]) < 0, "it bounced"
