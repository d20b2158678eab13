"""The container object (granel.model.geometry.Walls) and its measurement view (granel.model.container.Container).

* the slit silo's surfaces keep the names the LAMMPS engine has always given its wall fixes, its plug is
  the part "slit", and a silo without a slit has none;
* the wedge hopper's inclined walls run from the slit's edges to the side walls, at the angle asked for;
* Walls and Container round-trip through their dicts; a run file's container record from before the
  inclined walls (no ``walls`` key) reads back the same and writes the same dict again.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granel.errors import InputError
from granel.model.container import Container
from granel.model.geometry import SLIT, InclinedWall, SidePlanes, SlitSilo, Walls, WedgeHopper


def test_slit_silo_surfaces_and_parts():
    silo = SlitSilo(10.0, 8.0, 6.0)
    assert [w.name for w in silo.surfaces] == ["walls", "base_left", "base_slit", "base_right"]
    assert silo.parts == (SLIT,) and [w.name for w in silo.of_part(SLIT)] == ["base_slit"]
    flat = SlitSilo(10.0, 8.0)
    assert [w.name for w in flat.surfaces] == ["walls", "base"] and flat.parts == () and not flat.has_slit


def test_wedge_hopper_geometry():
    hopper = WedgeHopper(12.0, 8.0, 6.0, 30.0)
    left, right = hopper.inclined
    top = 3.0 / math.tan(math.radians(30.0))
    assert hopper.open_above == pytest.approx(top)
    for z in (0.0, 1.0, top):
        half = 3.0 + z * math.tan(math.radians(30.0))
        assert hopper.cross_section(z) == pytest.approx(2 * half, abs=0.01)
    np.testing.assert_allclose(left.polygon()[1], (-3.0, 0.0))
    np.testing.assert_allclose(right.polygon()[0], (3.0, 0.0))
    c30, s30 = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    # (-2, 2) is nearest the left wall's face; (0, 0.5) its lower edge, the slit's (-3, 0)
    assert hopper.clearance(np.array([[-2.0, 1.0, 2.0]]))[0] == pytest.approx(1.0 * c30 + 2.0 * s30)
    assert hopper.clearance(np.array([[0.0, 1.0, 0.5]]))[0] == pytest.approx(math.hypot(3.0, 0.5))
    with pytest.raises(InputError):
        WedgeHopper(12.0, 8.0, 0.0, 30.0)
    with pytest.raises(InputError):
        Walls(10.0, 8.0, (InclinedWall(name="w", xlo=0, xhi=1, zlo=0, zhi=1, tilt=0.5),))
    with pytest.raises(InputError):
        Walls(10.0, 8.0, (SidePlanes(name="a", lo=-5, hi=5), SidePlanes(name="a", lo=-5, hi=5)))


def test_walls_and_containers_round_trip():
    hopper = WedgeHopper(12.0, 8.0, 6.0, 30.0)
    assert Walls.from_dict(hopper.to_dict()) == hopper
    c = hopper.container()
    assert Container.from_dict(c.to_dict()) == c and c.walls == hopper.inclined
    assert str(c).endswith("+ prism hopper_left + prism hopper_right") and c.spec == "x=-6:6 z=0:"


def test_an_old_container_record_reads_back_the_same():
    old = {"lo": [-5.0, None, 0.0], "hi": [5.0, None, None], "source": "the wall fixes of in.silo",
           "planes": {"x lo": "fix walls", "x hi": "fix walls", "z lo": "fix base"}}
    c = Container.from_dict(old)
    assert c.walls == () and c.to_dict() == old


def test_the_wall_test_measures_elements_from_the_inclined_walls():
    """granel.study.boundaries.inclined_distance: an element 0.5d off the left wall's face is 0.5d from
    it; one that overlaps it is at 0; without inclined walls every element is infinitely far."""
    from granel.study.boundaries import SideWalls, inclined_distance

    hopper = WedgeHopper(10.0, 8.0, 6.0, 30.0)
    xl, xr = np.array([-3.0, -4.5, 0.0]), np.array([-2.0, -3.5, 1.0])
    zb, zt = np.array([1.0]), np.array([2.0])
    d = inclined_distance(xl, xr, zb, zt, hopper.inclined)
    assert d[0, 0] == pytest.approx(0.5)  # its corner (-3, 1): 1 x sin 30 from the face through (-3, 0)
    assert d[1, 0] == 0.0
    assert d[2, 0] == pytest.approx(math.hypot(2.0, 1.0))  # (1, 1) to the right wall's lower edge (3, 0)
    assert np.all(np.isinf(inclined_distance(xl, xr, zb, zt, ())))
    walls = SideWalls(-5.0, 5.0, hopper.inclined)
    assert tuple(walls) == (-5.0, 5.0) and walls.inclined == hopper.inclined
