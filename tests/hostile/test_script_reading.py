"""The input script read as LAMMPS reads it (issue 32): each case that granel's first reader misread, run
for real by the wheel's ``lmp``, imported with ``--input``, and checked against what the run's dumps show
(the wall contacts lie on the walls LAMMPS put there, normal forces push pairs apart, the time step is
the one the run used). Each case is also read by granel's own reader (``through_lammps=False``), which
must either give the same facts or say what it could not follow.

A small silo: 60 spheres fall 3 d at most onto a base and settle between side walls, then 2 snapshots are dumped
at LAMMPS's default %g format.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granel.files.importers import import_run
from granel.files.importers.lammps_commands import MAX_LINE, read_commands
from granel.files.importers.lammps_expression import evaluate
from granel.files.importers.lammps_script import ScriptError, read_script
from granel.files.runfile import load

from tests.helpers import skip_without_lammps

pytestmark = pytest.mark.lammps

HEAD = """units lj
atom_style sphere
atom_modify map array
boundary f p f
newton on
comm_modify vel yes
region box block -6 6 0 4 -2 12 units box
create_box 1 box
neighbor 0.2 bin
neigh_modify delay 0 every 1 check yes
region fill block -3.9 3.9 0 4 0.6 4 units box
create_atoms 1 random 60 7 fill overlap 1.0 maxtry 1000
set group all diameter 1.0
set group all density 1.909859317102744
pair_style gran/hooke/history 200000.0 57142.857142857145 50.0 50.0 0.5 1
pair_coeff * *
fix integrate all nve/sphere
fix gravity all gravity 1.0 vector 0 0 -1
thermo_modify lost ignore
timestep 1e-4
"""
WALL = "granular hooke 200000.0 50.0 tangential linear_history 57142.857142857145 1.0 0.5 damping mass_velocity"
SETTLE = "run 60000\n"
COMPUTES = ("compute cpl all pair/local dist fx fy fz p1 p2 p3 cutoff radius\n"
            "compute cpp all property/local patom1 patom2 cutoff radius\n")
PAIRS = "c_cpp[1] c_cpp[2] " + " ".join(f"c_cpl[{k}]" for k in range(1, 8))


def _columns(*fixes):
    return " ".join(f"f_{w}[{k}]" for w in fixes for k in range(1, 9))


def dumps(walls=("sides", "base"), every=500):
    return (f"dump parts all custom {every} p.*.dump id radius mass x y z vx vy vz omegax omegay omegaz "
            f"{_columns(*walls)}\n"
            f"dump pairs all local {every} c.dump {PAIRS}\n")


def simulate(folder: Path, body: str, variables=(), files=None, tail="run 1000\n") -> Path:
    """Run HEAD + body + tail with the wheel's lmp in ``folder`` (as a user would) and return the script."""
    skip_without_lammps()
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in (files or {}).items():
        (folder / name).write_text(text)
    script = folder / "in.case"
    script.write_text(HEAD + body + tail)
    args = [sys.executable, "-c", "import sys; from lammps.executable import lmp; sys.argv[0]='lmp'; sys.exit(lmp())",
            "-in", script.name, "-log", "none", "-screen", "none", "-nocite"]
    for name, value in variables:
        args += ["-var", name, value]
    done = subprocess.run(args, cwd=folder, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return script


def imported(folder: Path, script: Path, variables=None, **options):
    out = folder / f"run-{time.monotonic_ns()}.h5"
    summary = import_run(out, str(folder / "p.*.dump"), pairs=folder / "c.dump", script=script,
                         variables=variables, **options)
    return load(out), summary


def contact_planes(run, axis):
    """The planes normal to ``axis`` on which the run's wall contacts lie (what LAMMPS put there): the
    points of contacts whose normal is along ``axis``, rounded to 1e-3 d."""
    found = set()
    for f in run:
        wall = f.contacts.j < 0
        points, centres = f.contacts.point[wall], f.x[f.contacts.i[wall]]
        along = np.abs(points[:, axis] - centres[:, axis]) > 0.45
        found.update(np.round(points[along, axis], 3).tolist())
    return sorted(found)


def repulsive_share(run):
    """Share of particle contacts whose force on i points from j to i (pushes the pair apart)."""
    good = total = 0
    for f in run:
        c = f.contacts
        pair = c.j >= 0
        branch = f.x[c.i[pair]] - f.x[c.j[pair]]
        period = f.box.hi[1] - f.box.lo[1]
        branch[:, 1] -= period * np.round(branch[:, 1] / period)
        good += int(np.count_nonzero(np.einsum("ij,ij->i", c.force[pair], branch) > 0))
        total += int(np.count_nonzero(pair))
    return good / total


# ---------------------------------------------------------------------------------------------- the cases
def test_a_wall_fix_given_twice_keeps_its_last_definition(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane -5 5 contacts\n"
            f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
            f"fix base all wall/gran {WALL} zplane 0 NULL contacts\n" + SETTLE + COMPUTES + dumps())
    script = simulate(tmp_path, body)
    run, summary = imported(tmp_path, script)
    assert -4.5 in contact_planes(run, 0) or 4.5 in contact_planes(run, 0)  # LAMMPS's walls
    assert (summary.container.lo[0], summary.container.hi[0]) == (-4.5, 4.5)
    assert any("read through LAMMPS" in n for n in summary.notes)
    planes, _ = read_script(script, through_lammps=False).container_planes()
    assert planes[(0, "lo")] == [(-4.5, planes[(0, "lo")][0][1])]


def test_a_region_deleted_and_redefined_is_its_new_definition(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
            "region plate block INF INF INF INF -3 -2 side out units box\n"
            "region plate delete\n"
            "region plate block INF INF INF INF -1 0 side out units box\n"
            f"fix base all wall/gran/region {WALL} region plate contacts\n" + SETTLE + COMPUTES + dumps())
    script = simulate(tmp_path, body)
    run, summary = imported(tmp_path, script)
    assert 0.0 in contact_planes(run, 2)
    assert summary.container.lo[2] == 0.0
    for how in (True, False):
        planes, _ = read_script(script, through_lammps=how).container_planes()
        assert sorted(v for v, _ in planes[(2, "any")]) == [-1.0, 0.0]


def test_a_compute_redefined_after_uncompute_gives_the_columns_of_the_new_definition(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
            f"fix base all wall/gran {WALL} zplane 0 NULL contacts\n" + SETTLE + COMPUTES +
            "uncompute cpp\ncompute cpp all property/local patom2 patom1 cutoff radius\n" + dumps())
    script = simulate(tmp_path, body)
    run, summary = imported(tmp_path, script)
    assert repulsive_share(run) > 0.95
    for how in (True, False):
        mapping, _ = read_script(script, through_lammps=how).columns(PAIRS.split())
        assert (mapping["patom1"], mapping["patom2"]) == ("c_cpp[2]", "c_cpp[1]")


def test_walls_and_timestep_in_an_include_file(tmp_path):
    include = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
               f"fix base all wall/gran {WALL} zplane 0 NULL contacts\ntimestep 2e-4\n")
    script = simulate(tmp_path, "include in.walls\n" + SETTLE + COMPUTES + dumps(), files={"in.walls": include})
    run, summary = imported(tmp_path, script)
    assert summary.container.lo[0] == -4.5 and summary.container.lo[2] == 0.0
    assert run.metadata["imported_from"]["dt"] == 2e-4
    assert 0.0 in contact_planes(run, 2)
    own = read_script(script, through_lammps=False)  # granel's reader: says it did not follow the include
    assert own.how == "granel" and any("include" in what for _, what in own.unfollowed)
    assert own.dt == 1e-4  # the include's 2e-4 is not seen, and the notes say so
    assert any("f_sides" in line and "no fix sides" in line for line in own.check_fix_columns(["f_sides[1]"]))


def test_a_timestep_inside_if_and_a_loop_that_changes_it(tmp_path):
    walls = f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\nfix base all wall/gran {WALL} zplane 0 NULL contacts\n"
    body = walls + 'variable big equal 1\nif "${big} > 0" then "timestep 2e-4" else "timestep 1e-4"\n' + SETTLE \
        + COMPUTES + dumps()
    script = simulate(tmp_path / "if", body)
    run, summary = imported(tmp_path / "if", script)
    assert run.metadata["imported_from"]["dt"] == 2e-4
    times = run.times
    assert np.isclose(times[1] - times[0], 500 * 2e-4)

    loop = ('variable dts index 1e-4 2e-4\nlabel again\ntimestep ${dts}\nrun 500\nnext dts\njump SELF again\n')
    script = simulate(tmp_path / "loop", walls + "timestep 1e-4\n" + SETTLE + COMPUTES + dumps(), tail=loop)
    with pytest.raises(ScriptError, match="different time steps.*--dt"):
        imported(tmp_path / "loop", script)
    own = read_script(script, through_lammps=False)
    assert any(what.startswith("jump") for _, what in own.unfollowed)
    # with the dumps' own times (dump_modify time yes) the time step is not needed
    timed = dumps().replace("\ndump pairs", "\ndump_modify parts time yes\ndump pairs")
    script = simulate(tmp_path / "timed", walls + "timestep 1e-4\n" + SETTLE + COMPUTES + timed, tail=loop)
    run, summary = imported(tmp_path / "timed", script)
    assert np.allclose(run.times, [6.0, 6.0 + 500 * 1e-4, 6.0 + 500 * 1e-4 + 500 * 2e-4], rtol=1e-6)
    assert any("the dumps' own" in n for n in summary.notes)


def test_variables_on_the_command_line_and_immediate_expressions(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane $(-v_half) $(v_half) contacts\n"
            f"fix base all wall/gran {WALL} zplane ${{floor}} NULL contacts\n" + SETTLE + COMPUTES + dumps())
    script = simulate(tmp_path, "variable half equal 4.5\n" + body, variables=[("floor", "0")])
    run, summary = imported(tmp_path, script, variables={"floor": "0"})
    assert (summary.container.lo[0], summary.container.hi[0], summary.container.lo[2]) == (-4.5, 4.5, 0.0)
    assert 4.5 in contact_planes(run, 0) or -4.5 in contact_planes(run, 0)
    own = read_script(script, {"floor": "0"}, through_lammps=False)
    planes, _ = own.container_planes()
    assert planes[(0, "hi")][0][0] == 4.5 and planes[(2, "lo")][0][0] == 0.0


def test_regions_in_lattice_units_are_scaled_by_the_lattice(tmp_path):
    # lattice sc 0.5 in lj units: spacing (1/0.5)^(1/3) = 1.259921 d; the region's floor at -0.4 lattice
    body = ("lattice sc 0.5\nregion inside block -3.6 3.6 INF INF -0.4 INF\n"
            f"fix walls all wall/gran/region {WALL} region inside contacts\n" + SETTLE + COMPUTES + dumps(("walls",)))
    script = simulate(tmp_path, body)
    run, summary = imported(tmp_path, script)
    spacing = 2.0 ** (1 / 3)
    assert np.isclose(summary.container.lo[2], -0.4 * spacing, rtol=1e-6)
    assert np.isclose(summary.container.hi[0], 3.6 * spacing, rtol=1e-6)
    assert contact_planes(run, 2) == [round(-0.4 * spacing, 3)]  # where LAMMPS put the floor
    own = read_script(script, through_lammps=False)  # granel computes the simple lattices itself
    planes, _ = own.container_planes()
    assert np.isclose(max(v for v, _ in planes[(0, "hi")]), 3.6 * spacing)


def test_a_region_named_side_and_open_and_moving_regions(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
            "region side block INF INF INF INF -1 0 side out units box\n"
            f"fix base all wall/gran/region {WALL} region side contacts\n"
            "region cup block -4.5 4.5 INF INF 0 8 units box open 6\n"
            f"fix cupwall all wall/gran/region {WALL} region cup contacts\n"
            "variable lid equal 11-0.1*time\n"
            "region lid block INF INF INF INF 11 12 side out move NULL NULL v_lid units box\n"
            f"fix lidwall all wall/gran/region {WALL} region lid contacts\n" + SETTLE + COMPUTES +
            dumps(("sides", "base", "cupwall", "lidwall")))
    script = simulate(tmp_path, body)
    run, summary = imported(tmp_path, script)
    c = summary.container
    assert c.lo[2] == 0.0 and c.hi[2] is None  # the cup's top is open, the lid moves: no top plane
    assert any("moves" in n for n in summary.notes)
    for how in (True, False):
        planes, other = read_script(script, through_lammps=how).container_planes()
        assert 8.0 not in [v for v, _ in planes.get((2, "hi"), [])]
        assert any("lid" in o and "moves" in o for o in other)


def test_wall_columns_of_a_fix_the_script_does_not_define_are_refused(tmp_path):
    body = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n"
            f"fix base all wall/gran {WALL} zplane 0 NULL contacts\n" + SETTLE + COMPUTES + dumps())
    simulate(tmp_path, body)
    other = tmp_path / "in.other"
    other.write_text(HEAD + f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n" + COMPUTES
                     + "dump parts all custom 500 p.*.dump id x y z f_sides[1]\nrun 0\n")
    with pytest.raises(ScriptError, match="defines no fix base"):
        imported(tmp_path, other)


# ---------------------------------------------------------------------------------------------- bounded work
@pytest.mark.parametrize("quote", ["", '"'])
def test_doubling_string_variables_are_refused_quickly(tmp_path, quote):
    lines = ['variable v0 string xy'] + [f'variable v{k} string {quote}${{v{k - 1}}}${{v{k - 1}}}{quote}'
                                         for k in range(1, 60)] + ["print ${v59}"]
    script = tmp_path / "in.double"
    script.write_text("\n".join(lines) + "\n")
    assert len(script.read_text()) < 2500
    start = time.monotonic()
    with pytest.raises(ScriptError, match="longer than|substitutions in one command"):
        read_commands(script)
    assert time.monotonic() - start < 5
    assert MAX_LINE == 1_000_000
    self_naming = tmp_path / "in.self"
    self_naming.write_text('variable a string "${b}"\nvariable b string "${a}"\nprint ${a}\n')
    with pytest.raises(ScriptError, match="substitutions in one command"):
        read_commands(self_naming)


def test_a_long_expression_is_evaluated_without_recursion():
    assert evaluate("+".join(["1"] * 30000)) == 30000.0
    assert evaluate("(" * 5000 + "2" + ")" * 5000 + "^3") == 8.0
    assert evaluate("-2^2") == 4.0 and evaluate("2^3^2") == 64.0 and evaluate("10/4/5") == 0.5  # as lmp


@pytest.mark.parametrize("line, message", [
    ("region plate block -1 1 0 1", "needs 6 values"),
    ("region plate block -1 1 INF INF -1 0 side", "no value for 'side'"),
    ("region plate block -1 1 INF INF -1 0 units", "no value for 'units'"),
    ("region plate block -1 1 INF INF -1 0 wiggle 3", "unknown keyword 'wiggle'"),
])
def test_a_malformed_line_is_one_clear_line(tmp_path, line, message):
    script = tmp_path / "in.bad"
    script.write_text(f"units lj\n{line}\nfix w all wall/gran/region {WALL} region plate contacts\ndump d all custom 1 "
                      "p.dump id x\nrun 0\n")
    with pytest.raises(ScriptError, match=f"line 2: .*{message}"):
        read_script(script, through_lammps=False).container_planes()
    with pytest.raises(ScriptError, match="line 3: .*two values"):
        s = tmp_path / "in.bad2"
        s.write_text(f"units lj\nboundary f p f\nfix w all wall/gran {WALL} xplane -1\ndump d all custom 1 p.dump id x\n"
                     "run 0\n")
        read_script(s, through_lammps=False).container_planes()


# ---------------------------------------------------------------------------------------------- falling back
DATA = """LAMMPS data file written for the test

2 atoms
1 atom types

-6 6 xlo xhi
0 4 ylo yhi
-2 12 zlo zhi

Atoms # sphere

1 1 1.0 1.909859317102744 0.0 1.0 1.0 0 0 0
2 1 1.0 1.909859317102744 1.5 1.0 1.0 0 0 0
"""
TAIL = (f"fix sides all wall/gran {WALL} xplane -4.5 4.5 contacts\n" + COMPUTES
        + "dump parts all custom 500 p.*.dump id x y z f_sides[1]\nrun 0\n")
SPHERES = "units lj\natom_style sphere\nboundary f p f\n"
GRAN = "pair_style gran/hooke/history 200000.0 57142.857142857145 50.0 50.0 0.5 1\npair_coeff * *\n"


def test_a_data_file_in_the_script_folder_is_given_to_lammps(tmp_path):
    skip_without_lammps()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "silo.data").write_text(DATA)
    script = tmp_path / "in.data"
    script.write_text(SPHERES + "read_data data/silo.data\n" + GRAN + TAIL)
    s = read_script(script)
    assert s.how == "lammps" and "copied from the script's folder: data/silo.data" in s.notes[0]
    assert not (tmp_path / "log.lammps").exists()  # nothing written beside the user's files
    (tmp_path / "data" / "silo.data").unlink()
    s = read_script(script)
    assert s.how == "granel" and "Cannot open file data/silo.data" in s.notes[0]
    assert s.container_planes()[0][(0, "lo")][0][0] == -4.5  # granel's reader still reads the walls


@pytest.mark.parametrize("line, reason", [
    ("echo none", "turns LAMMPS's echo to the screen off"),
    ("shell touch made-by-the-script", "shell or python commands"),
    ("fix extra all unknown/style 1", "LAMMPS could not run the script here: ERROR"),
])
def test_what_lammps_cannot_follow_falls_back_with_the_reason(tmp_path, line, reason):
    skip_without_lammps()
    script = tmp_path / "in.case"
    script.write_text(SPHERES + "region box block -6 6 0 4 -2 12 units box\ncreate_box 1 box\n" + GRAN + line + "\n"
                      + TAIL)
    s = read_script(script)
    assert s.how == "granel" and reason in s.notes[0], s.notes
    assert not (tmp_path / "made-by-the-script").exists()
    with pytest.raises(ScriptError, match=reason.split(":")[0]):
        read_script(script, through_lammps=True)


def test_a_shell_command_in_an_included_file_is_not_run(tmp_path):
    skip_without_lammps()
    (tmp_path / "in.inner").write_text("shell touch made-by-the-include\n")
    (tmp_path / "in.outer").write_text("include in.inner\n")
    script = tmp_path / "in.case"
    script.write_text(SPHERES + "region box block -6 6 0 4 -2 12 units box\ncreate_box 1 box\n" + GRAN
                      + "include in.outer\n" + TAIL)
    s = read_script(script)
    assert s.how == "granel" and "in.inner: line 1" in s.notes[0], s.notes
    assert not list(tmp_path.rglob("made-by-the-include")) and not list(Path("/tmp").glob(
        "granel-lammps-echo-*/made-by-the-include"))


def test_an_endless_loop_is_stopped(tmp_path):
    skip_without_lammps()
    from granel.files.importers.lammps_echo import run_through_lammps

    script = tmp_path / "in.loop"
    script.write_text("units lj\nlabel again\nvariable x equal 1\njump SELF again\n")
    start = time.monotonic()
    echo = run_through_lammps(script, timeout=3)
    assert echo.commands is None and "did not finish reading the script within 3 s" in echo.reason
    assert time.monotonic() - start < 10
    time.sleep(0.5)
    assert _processes_naming(script) == []  # the lmp binary the wheel's launcher started is stopped too


def _processes_naming(path: Path) -> list[int]:
    """Pids of the processes whose command line names ``path``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if str(path).encode() in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found
