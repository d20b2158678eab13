"""The wedge hopper on every engine: inclined walls (granel.model.geometry.InclinedWall) hold the packing
and let it drain through the slit.

* particles drain: the count falls, every deleted particle left through the slit, and a particle whose
  centre is below the base is in the slit (|x| < 3d + R);
* none passes through an inclined wall: in every snapshot every particle's centre is at least its
  radius (less 0.01d of overlap) from the side walls and the inclined walls' solids;
* every wall contact lies on a wall: a side plane, an inclined wall's surface or (before the flow) the
  plug's top face.
"""

from __future__ import annotations

import numpy as np
import pytest

import granel
from granel.model.surfaces import polygon_distance as _polygon_distance

pytestmark = pytest.mark.engine


def test_hopper_drains_through_the_slit(hopper):
    s = hopper["summary"]
    with granel.load(hopper["out"]) as run:
        counts = np.asarray(run.particle_counts)
        assert counts[0] == hopper["scenario"].geometry.n_particles
        assert counts[-1] < counts[0] - 30, counts
        assert counts[0] - counts[-1] <= s.deleted  # (deleted after each snapshot, the last too)
        half = 0.5 * hopper["scenario"].geometry.orifice_width
        for frame in run:
            below = frame.x[:, 2] < -frame.radius
            assert np.all(np.abs(frame.x[below, 0]) < half + frame.radius[below]), frame.time


def test_no_particle_passes_through_the_inclined_walls(hopper):
    container = hopper["scenario"].container()
    worst = np.inf
    with granel.load(hopper["out"]) as run:
        for frame in run:
            worst = min(worst, float(np.min(container.clearance(frame.x) - frame.radius)))
    assert worst > -0.01, f"a particle overlaps a wall by {-worst:.3g} d"


def test_hopper_wall_contacts_lie_on_the_walls(hopper):
    container = hopper["scenario"].container()
    h, half = container.half_width, 0.5 * container.slit_width
    polygons = [w.polygon() for w in container.inclined]
    seen = 0
    with granel.load(hopper["out"]) as run:
        for k in (0, len(run) // 2, len(run) - 1):
            frame = run[k]
            c = frame.contacts
            p = c.point[c.j < 0]
            d = np.minimum(np.abs(np.abs(p[:, 0]) - h),
                           np.min([_polygon_distance(q, p[:, 0], p[:, 2]) for q in polygons], axis=0))
            if k == 0:  # the plug is in place until the flow starts
                d = np.minimum(d, np.where(np.abs(p[:, 0]) <= half, np.abs(p[:, 2]), np.inf))
            assert np.all(d < 1e-6), (frame.time, p[d >= 1e-6][:5])
            seen += len(p)
    assert seen > 50


def test_unknown_parts_and_unbuilt_wall_kinds_are_refused(engine_name):
    """Every engine refuses, with an EngineError, to remove a part its container lacks and to build a
    wall kind it has no geometry for (the cylinder, which exists only as a kind for now)."""
    from granel.errors import EngineError
    from granel.model.contact_law import HookeanHistory
    from granel.model.geometry import Cylinder, FlatBase, SidePlanes, SlitSilo, Walls
    from granel.simulation.engines import make_engine

    engine = make_engine(engine_name)
    try:
        engine.build(SlitSilo(10.0, 8.0), HookeanHistory(), dt=1e-4, bottom=-2.0, top=10.0)
        with pytest.raises(EngineError, match="no part 'slit'"):
            engine.remove_part("slit")
    finally:
        engine.close()
    drum = Walls(10.0, 8.0, (SidePlanes(name="walls", lo=-5.0, hi=5.0), FlatBase(name="base"),
                             Cylinder(name="drum", centre=(0.0, 5.0), radius=2.0)))
    engine = make_engine(engine_name)
    try:
        with pytest.raises(EngineError, match="cylinder"):
            engine.build(drum, HookeanHistory(), dt=1e-4, bottom=-2.0, top=10.0)
    finally:
        engine.close()
