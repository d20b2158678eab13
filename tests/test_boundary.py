"""A flow's moving boundary as an object (granel.model.boundary): what it excludes at time t, and the steady
signal as the flow protocol's own function."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from granel.model.boundary import Boundary, RisingFloor
from granel.model.flows import FLOW_PROTOCOLS, FlowProtocol
from granel.model.scenario import preset
from granel.statistics.steady import DISCHARGE, MEAN_SPEED, SteadySignal


def test_the_push_protocol_gives_a_rising_floor_and_the_drain_none():
    push = preset("wide-push")
    boundary = push.flow_protocol().boundary(push)
    assert isinstance(boundary, Boundary) and boundary == RisingFloor(7.5, 0.2)
    assert boundary.record() == {"frozen_below": 7.5, "speed": 0.2}
    drain = preset("tall-silo")
    assert drain.flow_protocol().boundary(drain) is None
    assert FLOW_PROTOCOLS["push"].moving_boundary and FLOW_PROTOCOLS["drain"].moving_boundary is None


def test_the_floor_rises_until_the_arrest():
    floor = RisingFloor(7.5, 0.2)
    assert np.allclose(floor.floor(np.array([0.0, 5.0, 10.0, 20.0]), arrest_time=10.0), [7.5, 8.5, 9.5, 9.5])
    assert np.allclose(floor.floor(np.array([20.0])), [11.5]), "no arrest: it keeps rising"


def test_elements_excluded_at_t_are_those_whose_bottom_lies_below_the_floor():
    floor = RisingFloor(7.5, 0.2)
    z = np.array([6.25, 8.75, 11.25])  # 2.5 d rows: bottoms 5, 7.5, 10
    out = floor.excludes_elements([0.0, 10.0, 20.0], z, 2.5, arrest_time=15.0)
    # t = 0: floor 7.5 (the row from 7.5 is material); t = 10: 9.5; t = 20: arrested at 15, 10.5
    assert out.tolist() == [[True, False, False], [True, True, False], [True, True, True]]


def test_tracers_excluded_are_those_inside_the_boundary_at_their_time():
    floor = RisingFloor(7.5, 0.2)
    seeds = np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 7.5], [-3.0, 0.0, 9.0]])
    assert floor.excludes_points(0.0, seeds).tolist() == [True, False, False]
    assert floor.excludes_points(10.0, seeds).tolist() == [True, True, True]
    assert floor.excludes_points(10.0, seeds, arrest_time=5.0).tolist() == [True, True, False]


def test_the_study_blanks_what_the_boundary_excludes():
    """The analysis reads the boundary object: the fields' rows below the floor at each time are NaN, the
    tracers seeded in the frozen layer dropped."""
    from granel.study.analysis import material_tracers, without_pusher

    times, z = np.array([0.0, 10.0]), np.array([6.25, 8.75, 11.25])
    fields = xr.Dataset({"phi": (("time", "z"), np.ones((2, 3)))}, coords={"time": times, "z": z})
    blanked = without_pusher(fields, RisingFloor(7.5, 0.2), arrest_time=math.inf)
    assert np.isnan(blanked.phi.values).tolist() == [[True, False, False], [True, True, False]]
    history = xr.Dataset({"phi": (("tracer", "time"), np.full((3, 2), 0.6))},
                         coords={"time": times}).assign(x_start=("tracer", [0.0, 1.0, 2.0]),
                                                        z_start=("tracer", [2.0, 7.5, 9.0]))
    kept = material_tracers(history, math.inf, RisingFloor(7.5, 0.2))
    assert kept.sizes["tracer"] == 2 and kept.x_start.values[:, 0].tolist() == [1.0, 2.0]


def test_the_steady_signal_is_the_protocols_function():
    assert FLOW_PROTOCOLS["drain"].steady_signal is DISCHARGE and FlowProtocol.steady_signal is MEAN_SPEED
    assert FLOW_PROTOCOLS["push"].steady_signal is MEAN_SPEED
    assert DISCHARGE.cumulative and not MEAN_SPEED.cumulative

    class Run:
        times = [0.0, 1.0, 2.0]
        particle_counts = [10, 8, 5]

    times, gone = DISCHARGE(Run())
    assert times.tolist() == [0.0, 1.0, 2.0] and gone.tolist() == [0.0, 2.0, 5.0]
    mine = SteadySignal("count", lambda run: (np.asarray(run.times), np.asarray(run.particle_counts, float)), False,
                        "particles")
    assert mine(Run())[1].tolist() == [10.0, 8.0, 5.0]
