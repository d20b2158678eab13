"""The coaxiality plane as a typed reading (granel.measurement.coaxiality.CoaxialityPlane): what each
plane names, and that the study's readings, figures and numbers.json keys go through it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from granel.errors import InputError
from granel.measurement.coaxiality import CoaxialityPlane


def test_each_plane_says_its_field_label_and_components():
    xz, d3 = CoaxialityPlane.XZ, CoaxialityPlane.THREE_D
    c3, pr = CoaxialityPlane.COMPRESSIVE, CoaxialityPlane.PROJECTED
    assert (xz.field, xz.label, xz.components) == ("coaxiality_angle_xz", "x-z plane", (0, 2))
    assert (d3.field, d3.label, d3.components) == ("coaxiality_angle", "3D, tensile axes", (0, 1, 2))
    assert (c3.field, c3.components) == ("coaxiality_angle_compressive", (0, 1, 2))
    assert (pr.field, pr.components) == ("coaxiality_angle_projected", (0, 2))
    assert xz.others == (d3, c3, pr) and c3.others == (d3, pr, xz)
    # its value keys numbers.json and names files as the strings did
    assert f"instantaneous_{xz}" == "instantaneous_xz" and json.dumps({"plane": d3}) == '{"plane": "3d"}'
    assert f"instantaneous_{c3}" == "instantaneous_3d_compressive"
    assert CoaxialityPlane.of("xz") is xz and CoaxialityPlane.of(d3) is d3 and CoaxialityPlane.of("projected") is pr
    with pytest.raises(InputError, match="plane must be one of '3d', '3d_compressive', 'projected', 'xz'"):
        CoaxialityPlane.of("xy")


def test_the_readings_name_their_planes_by_the_type():
    from granel.study.readings import FAVOURED, READINGS, reading_name

    assert all(isinstance(plane, CoaxialityPlane) for *_, plane in READINGS.values())
    assert all(name.endswith(f"_{plane}") for name, (*_, plane) in READINGS.items())
    assert isinstance(FAVOURED["plane"], CoaxialityPlane)
    assert reading_name(20, CoaxialityPlane.XZ) == "window20_tensors_overlapping_xz"


def test_principal_axes_of_the_xz_block_use_the_planes_components():
    from granel.study.maps import _principal

    t = np.diag([3.0, 2.0, 1.0])[None]
    vals, vecs = _principal(t, CoaxialityPlane.XZ)
    assert vals.tolist() == [[3.0, 1.0]] and vecs.shape == (1, 3, 2)
    assert np.allclose(np.abs(vecs[0, :, 0]), [1, 0, 0]) and np.allclose(np.abs(vecs[0, :, 1]), [0, 0, 1])
    assert _principal(t, "3d")[0].shape == (1, 3)


def test_no_study_module_spells_a_plane_as_a_string():
    """The planes are compared as the type, not as "3d"/"xz" strings (verdicts.py reads numbers.json's
    favoured plane, a string there, and is left to its own)."""
    root = Path(__file__).resolve().parents[1] / "granel"
    spelled = re.compile(r"""plane\s*==\s*["'](3d|xz|3d_compressive|projected)["']|["'](3d|xz|3d_compressive|projected)["']\s*==\s*plane""")
    offenders = [str(p.relative_to(root)) for p in (root / "study").glob("*.py") if spelled.search(p.read_text())]
    offenders += [str(p.relative_to(root)) for p in (root / "measurement").glob("*.py") if spelled.search(p.read_text())]
    assert offenders == []
