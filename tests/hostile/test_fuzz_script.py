"""The fuzzer reaches the script reader: random scripts made of the commands granel reads (wall fixes and
their redefinitions, unfix, regions in box and lattice units, region delete, computes with their
keywords in any order, uncompute, timestep set directly, through variables, ``$(...)``, ``if`` or an
``include``), each built together with what it defines, and read both by LAMMPS (``-skiprun -echo``)
and by granel's own reader. LAMMPS's reading must give exactly the facts the script defines; granel's
reader must give them too, or list what it did not follow (and then give no facts silently made up:
no default time step)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granel.files.importers.lammps_script import read_script

from tests.helpers import skip_without_lammps

pytestmark = pytest.mark.lammps

_SCALE = int(os.environ.get("GRANEL_FUZZ_EXAMPLES", "0")) or None
FUZZ_SCRIPTS = settings(max_examples=_SCALE or 30, deadline=None, derandomize=_SCALE is None,
                        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

HEAD = """units lj
atom_style sphere
boundary f p f
region box block -10 10 0 8 -10 10 units box
create_box 1 box
pair_style gran/hooke/history 200000.0 57142.857142857145 50.0 50.0 0.5 1
pair_coeff * *
"""
WALL = "granular hooke 2e5 50 tangential linear_history 5.7e4 1.0 0.5"
KEYWORDS = ["patom1", "patom2", "p1", "p2", "p3", "fx", "fy", "fz", "dist"]
SPACING = {0.5: 2.0 ** (1 / 3), 1.0: 1.0, 2.0: 0.5 ** (1 / 3)}  # sc lattice in lj units


@dataclass
class Model:
    """What the script defines, kept by the generator as LAMMPS's rules say."""

    fixes: dict = field(default_factory=dict)      # id -> [(axis, side, value)]
    regions: dict = field(default_factory=dict)    # id -> [(axis, side, value)] (box units)
    computes: dict = field(default_factory=dict)   # id -> keywords
    dt: float | None = None
    lattice: float = 1.0
    hidden: bool = False                           # something only LAMMPS follows (include, if)
    lines: list = field(default_factory=list)
    include: list = field(default_factory=list)

    def planes(self):
        return sorted((a, s, round(v, 6)) for fix in self.fixes.values() for a, s, v in fix)


numbers = st.sampled_from([-6.0, -5.0, -4.5, -3.0, -1.25, 0.0, 1.5, 3.0, 4.5, 5.0, 6.0])


@st.composite
def scripts(draw):
    m = Model()
    for _ in range(draw(st.integers(2, 12))):
        op = draw(st.sampled_from(["fix", "fix", "unfix", "region", "delete", "regionfix", "compute", "uncompute",
                                   "timestep", "lattice"]))
        hide = draw(st.integers(0, 11)) == 0  # now and then inside an include file or an if
        out = m.include if hide else m.lines
        if op == "fix":
            fid = draw(st.sampled_from(["w1", "w2"]))
            lo, hi = sorted(draw(st.lists(numbers, min_size=2, max_size=2, unique=True)))
            axis = draw(st.sampled_from([0, 2]))
            how = draw(st.sampled_from(["plain", "var", "immediate"]))
            if how == "var":
                out.append(f"variable lo{fid} equal {lo}")
                text = f"${{lo{fid}}} {hi}"
            elif how == "immediate":
                text = f"$({lo}*1) {hi}"
            else:
                text = f"{lo} {hi}"
            out.append(f"fix {fid} all wall/gran {WALL} {'xyz'[axis]}plane {text} contacts")
            m.fixes[fid] = [(axis, "lo", lo), (axis, "hi", hi)]
        elif op == "unfix" and m.fixes:
            fid = draw(st.sampled_from(sorted(m.fixes)))
            out.append(f"unfix {fid}")
            m.fixes.pop(fid)
        elif op == "region":
            rid = draw(st.sampled_from(["r1", "r2", "side"]))
            if rid in m.regions:
                continue
            lo, hi = sorted(draw(st.lists(numbers, min_size=2, max_size=2, unique=True)))
            box = draw(st.booleans())
            scale = 1.0 if box else SPACING[m.lattice]
            out_side = draw(st.booleans())
            out.append(f"region {rid} block INF INF INF INF {lo} {hi}{' side out' if out_side else ''}"
                       f"{' units box' if box else ''}")
            side = ("any", "any") if out_side else ("lo", "hi")
            m.regions[rid] = [(2, side[0], lo * scale), (2, side[1], hi * scale)]
        elif op == "delete" and m.regions:
            rid = draw(st.sampled_from(sorted(m.regions)))
            if "g" + rid in m.fixes:  # in use by a wall fix
                continue
            out.append(f"region {rid} delete")
            m.regions.pop(rid)
        elif op == "regionfix" and m.regions:
            rid = draw(st.sampled_from(sorted(m.regions)))
            fid = "g" + rid
            out.append(f"fix {fid} all wall/gran/region {WALL} region {rid} contacts")
            m.fixes[fid] = list(m.regions[rid])
        elif op == "compute":
            cid = draw(st.sampled_from(["ca", "cb"]))
            if cid in m.computes:
                continue
            keys = draw(st.lists(st.sampled_from(KEYWORDS), min_size=1, max_size=6, unique=True))
            style = "property/local" if set(keys) <= {"patom1", "patom2"} else "pair/local"
            if style == "pair/local":
                keys = [k for k in keys if k not in ("patom1", "patom2")]
            cutoff = " cutoff radius" if draw(st.booleans()) else ""
            out.append(f"compute {cid} all {style} {' '.join(keys)}{cutoff}")
            m.computes[cid] = keys
        elif op == "uncompute" and m.computes:
            cid = draw(st.sampled_from(sorted(m.computes)))
            out.append(f"uncompute {cid}")
            m.computes.pop(cid)
        elif op == "timestep":
            dt = draw(st.sampled_from([1e-4, 2e-4, 5e-5, 0.001]))
            how = draw(st.sampled_from(["plain", "var", "if"]))
            if how == "var":
                out.append(f"variable step equal {dt}/2*2")
                out.append("timestep ${step}")
            elif how == "if":
                out.append(f'if "2 > 1" then "timestep {dt}" else "timestep 1"')
                m.hidden = True
            else:
                out.append(f"timestep {dt}")
            m.dt = dt
        elif op == "lattice":
            scale = draw(st.sampled_from(sorted(SPACING)))
            out.append(f"lattice sc {scale}")
            m.lattice = scale
        if hide and out is m.include:
            m.lines.append("include in.part%d" % len(m.lines))
            m.include_files = getattr(m, "include_files", {})
            m.include_files[m.lines[-1].split()[1]] = list(m.include)
            m.include.clear()
            m.hidden = True
    m.lines.append("dump d all custom 1 p.*.dump id x y z")
    m.lines.append("run 0")
    return m


def _facts(script, header):
    planes, _ = script.container_planes()
    got = sorted((a, s, round(v, 6)) for (a, s), values in planes.items() for v, _ in values)
    mapping, _ = script.columns(header) if header else ({}, [])
    return got, mapping, script.dt


def _expected_mapping(m: Model):
    out = {}
    for cid, keys in m.computes.items():
        for k, key in enumerate(keys, start=1):
            out[key] = f"c_{cid}[{k}]"
    return out


@FUZZ_SCRIPTS
@given(m=scripts())
def test_random_scripts_read_by_lammps_and_by_granel(tmp_path_factory, m):
    skip_without_lammps()
    folder = tmp_path_factory.mktemp("script")
    for name, lines in getattr(m, "include_files", {}).items():
        (folder / name).write_text("\n".join(lines) + "\n")
    path = folder / "in.random"
    path.write_text(HEAD + "\n".join(m.lines) + "\n")
    header = [f"c_{cid}[{k}]" for cid, keys in m.computes.items() for k in range(1, len(keys) + 1)]
    if len(set(_expected_mapping(m))) < len([k for keys in m.computes.values() for k in keys]):
        header = []  # two computes name one keyword: granel asks which (tested in test_script_reading)
    lammps = read_script(path, through_lammps=True)
    assert lammps.how == "lammps"
    planes, mapping, dt = _facts(lammps, header)
    _same_planes(planes, m.planes())
    if header:
        assert mapping == _expected_mapping(m)
    assert dt == (m.dt if m.dt is not None else 0.005)

    own = read_script(path, through_lammps=False)
    if m.hidden:  # granel's reader cannot see inside: it must say so
        assert any(w.startswith(("include", "if")) for _, w in own.unfollowed)
        return
    assert own.unfollowed == []
    got, mapping_own, dt_own = _facts(own, header)
    _same_planes(got, planes)
    assert mapping_own == mapping and dt_own == dt


def _same_planes(got, expected):
    assert [(a, s) for a, s, _ in got] == [(a, s) for a, s, _ in expected]
    assert np.allclose([v for *_, v in got], [v for *_, v in expected], rtol=1e-6, atol=1e-9)
