"""Frame, Box, Contacts: validation names the offending field."""

import numpy as np
import pytest

import granel
from granel import Box, Contacts, Frame, FrameError


def arrays(n=3):
    rng = np.random.default_rng(0)
    return dict(
        time=0.5, ids=np.arange(n) + 10, x=rng.uniform(0, 5, (n, 3)), v=np.zeros((n, 3)), omega=np.zeros((n, 3)),
        radius=np.full(n, 0.5), mass=np.ones(n), box=Box([0, 0, 0], [5, 8, 5]),
    )


def test_valid_frame_is_read_only_float64():
    f = Frame(**arrays())
    assert f.x.dtype == np.float64 and f.ids.dtype == np.int64 and len(f) == 3
    with pytest.raises(ValueError):
        f.x[0, 0] = 1.0
    assert len(f.contacts) == 0


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("x", np.zeros((3, 2)), "x: expected shape"),
        ("v", np.zeros((2, 3)), "v: expected 3 rows"),
        ("omega", np.full((3, 3), np.nan), "omega: non-finite"),
        ("radius", np.array([0.5, 0.0, 0.5]), "radius: must be > 0"),
        ("mass", np.array([1.0, -1.0, 1.0]), "mass: must be > 0"),
        ("ids", np.array([1, 1, 2]), "ids: particle ids must be unique"),
        ("ids", np.array([1.5, 2, 3]), "ids: expected integers"),
        ("time", float("inf"), "time: must be finite"),
        ("box", "box", "box: expected a granel.Box"),
        ("x", "abc", "x: cannot be read"),
    ],
)
def test_invalid_fields_are_named(field, value, message):
    kwargs = arrays()
    kwargs[field] = value
    with pytest.raises(FrameError, match=message):
        Frame(**kwargs)


def test_contact_indices_checked():
    kwargs = arrays()
    for i, j, message in (([3], [0], "contacts.i"), ([0], [-2], "contacts.j"), ([1], [1], "with itself")):
        c = Contacts(i, j, [[0.0, 0, 0]], [[1.0, 0, 0]])
        with pytest.raises(FrameError, match=message):
            Frame(**kwargs, contacts=c)
    with pytest.raises(FrameError, match="contacts.force: expected 2 rows"):
        Contacts([0, 1], [1, 2], np.zeros((2, 3)), np.zeros((1, 3)))
    c = Contacts([0, 1], [2, -1], np.zeros((2, 3)), np.ones((2, 3)))
    f = Frame(**kwargs, contacts=c)
    assert f.contacts.is_wall.tolist() == [False, True]


def test_box_validation_and_periodic_helpers():
    with pytest.raises(FrameError, match="hi must exceed lo"):
        Box([0, 0, 0], [1, 0, 1])
    with pytest.raises(FrameError, match="periodic"):
        Box([0, 0, 0], [1, 1, 1], [True, False])
    b = Box([0, 0, 0], [10, 8, 10], [False, True, False])
    assert np.allclose(b.wrap([[1.0, 9.0, -1.0]]), [[1.0, 1.0, -1.0]])
    assert np.allclose(b.minimum_image([[0.0, 7.5, 0.0]]), [[0.0, -0.5, 0.0]])
    assert b == Box([0, 0, 0], [10, 8, 10], [False, True, False])


def test_empty_frame():
    f = Frame(0.0, [], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), [], [], Box([0, 0, 0], [1, 1, 1]))
    assert len(f) == 0 and "0 particles" in repr(f)


def test_grid_construction():
    g = granel.CellGrid([0, 0, 0], [10, 8, 5], (2.5, 8, 2.5))
    assert g.shape == (4, 1, 2) and g.cell_volume == pytest.approx(50.0)
    assert np.allclose(g.centres[0], [1.25, 3.75, 6.25, 8.75])
    with pytest.raises(ValueError, match="does not tile"):
        granel.CellGrid([0, 0, 0], [10, 8, 5.5], (2.5, 8, 2.5))
    with pytest.raises(ValueError, match="must be > 0"):
        granel.CellGrid([0, 0, 0], [10, 8, 5], (2.5, 0, 2.5))
    box = Box([-25, 0, 0], [25, 7.9, 101], [False, True, False])
    g = granel.CellGrid.for_box(box)
    assert g.shape == (20, 1, 41)  # the last z cell reaches beyond the box top
    assert g.cell[1] == pytest.approx(7.9)  # a cell spans the whole periodic depth
    assert g.lo[0] == -25 and g.hi[2] == pytest.approx(102.5)
    g2 = granel.CellGrid.for_box(Box([-24, 0, 0], [24, 8, 10]), align=(0, 0, 0))
    assert g2.lo[0] == pytest.approx(-25.0) and 0.0 in g2.edges(0)


def test_grid_and_box_do_not_share_the_callers_arrays():
    cell = np.array([2.5, 8.0, 2.5])
    g = granel.CellGrid([0, 0, 0], [10, 8, 10], cell)
    cell[0] = 5.0
    assert g.cell[0] == 2.5
    b = Box([-4.1, 0, 0], [3.9, 8, 1], [True, True, True])
    w = b.wrap([[np.nextafter(-4.1, -np.inf), 8.0, 1.0]])
    assert np.all(w >= b.lo) and np.all(w < b.hi)
