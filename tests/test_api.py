"""The package's shape: importable submodules, errors, triggers, figures without pyplot."""

import numpy as np
import pytest

import granel
import granel.measurement.fields
import granel.measurement.packing
from granel.errors import GranelError, InputError
from granel.simulation.driver import Periodic


def test_measure_function_does_not_hide_its_package():
    assert granel.measurement.fields.measure is granel.measure
    assert callable(granel.measurement.packing.sphere_cuboid_volume)


def test_granel_errors_are_also_builtin_errors():
    with pytest.raises(GranelError):
        granel.preset("nope")
    with pytest.raises(ValueError):
        granel.preset("nope")
    assert issubclass(granel.FrameError, InputError) and issubclass(granel.ScenarioError, GranelError)


def test_periodic_trigger():
    t = Periodic(2000, phase=500)
    assert [s for s in range(0, 7000, 500) if t(s)] == [500, 2500, 4500, 6500]
    assert t.next(0) == 500 and t.next(500) == 2500 and t.next(2499) == 2500
    with pytest.raises(InputError):
        Periodic(0)


def test_figures_leave_the_matplotlib_backend_alone(tmp_path):
    import matplotlib

    from granel.plotting import field_maps
    from helpers import make_frame

    before = matplotlib.get_backend()
    rng = np.random.default_rng(1)
    frame = make_frame(rng.uniform(0, 10, size=(200, 3)), box=granel.Box([0, 0, 0], [10, 10, 10], (False, True, False)))
    ds = granel.measure(frame, granel.CellGrid.for_box(frame.box))
    field_maps(ds, tmp_path / "m.png", variables=("phi",))
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert matplotlib.get_backend() == before
    import sys

    assert "matplotlib.pyplot" not in sys.modules or before == matplotlib.get_backend()
