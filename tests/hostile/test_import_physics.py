"""Imported dumps checked against physics (issue 32, part 2): data that fit together in no physical run
are refused with one line naming the snapshot, the rows and the fix, and real LAMMPS dumps are not.

Every input here is written by the wheel's LAMMPS during the test (small runs of
``tests/data/lammps_dumps/in.user-silo`` and variants, seconds each), then imported as a user would:

* the atom columns swapped (``--columns patom1=c_cpp[2] patom2=c_cpp[1]``): every normal force attractive;
* a particle dump whose wall-contact columns belong to other atoms: contact points d away from their sphere;
* ``reset_atoms id`` between two runs: the ids renumbered, the particles jump several d in 0.1 tau;
* a block of 216 spheres moving at 2 d/tau, and a container that holds none of them;
* the script's walls at x = -5 and 5 while the run that wrote the dumps had them at -4.5 and 4.5.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from granel.errors import InputError
from granel.files.importers import import_run, read_lammps
from granel.files.importers.lammps_script import read_script
from granel.files.importers.lammps_text import iter_dump
from granel.model.container import Container, ContainerError

from tests.helpers import skip_without_lammps

from .conftest import assert_no_traceback, assert_refused, cli

pytestmark = pytest.mark.lammps

SCRIPT = Path(__file__).resolve().parents[1] / "data" / "lammps_dumps" / "in.user-silo"
SETTLE = 100000


def _lammps(script: Path, variables: dict, extra=()):
    from granel.simulation.engines.lammps_library import new_lammps

    lmp = new_lammps()
    for name, value in variables.items():
        lmp.command(f"variable {name} {value}")
    lmp.file(str(script))
    for line in extra:
        lmp.command(line)
    lmp.close()


def _silo(folder: Path, script: Path = SCRIPT, drain: int = 6000, extra=(), n: int = 400, settle: int = SETTLE):
    folder.mkdir(parents=True, exist_ok=True)
    _lammps(script, {"dir": f'string "{folder}"', "seed": "equal 7", "n": f"equal {n}", "top": "equal 20",
                     "boxtop": "equal 30", "settle": f"equal {settle}", "drain": f"equal {drain}"}, extra)
    return folder


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The user's silo drained 0.6 tau; the same with ``reset_atoms id`` after 0.3 tau; a pour (dumps while
    the spheres fall and collide); the silo with its walls at x = -4.5 and 4.5; a moving block."""
    skip_without_lammps()
    root = tmp_path_factory.mktemp("physics")
    out = {"silo": _silo(root / "silo")}
    out["reset"] = _silo(root / "reset", drain=3000, n=450, extra=["reset_atoms id", "run 3000"])
    out["pour"] = _silo(root / "pour", settle=1000, drain=60000)
    narrow = root / "in.narrow"
    narrow.write_text(SCRIPT.read_text().replace("xplane -5 5", "xplane -4.5 4.5")
                      .replace("fill block -4.4 4.4", "fill block -3.9 3.9"))
    out["narrow"] = _silo(root / "narrow", script=narrow)
    deep = root / "in.deep"
    deep.write_text(SCRIPT.read_text().replace("region          box block -6 6 0 8 -4 ", "region          box block -6 6 0 8 -60 "))
    out["deep"] = _silo(root / "deep", script=deep, drain=40000, n=300)
    out["deep-script"] = deep
    block = root / "block"
    block.mkdir()
    (root / "in.block").write_text(f"""\
units lj
atom_style sphere
boundary f f f
comm_modify vel yes
region box block -10 10 -10 10 -10 40 units box
create_box 1 box
lattice sc 1.0
region cube block 0 5.5 0 5.5 0 5.5 units box
create_atoms 1 region cube
set group all diameter 0.95
set group all density 1.909859317102744
pair_style gran/hooke/history 200000.0 NULL 50.0 NULL 0.5 1
pair_coeff * *
fix integrate all nve/sphere
velocity all set 0 0 2
timestep 1e-4
dump parts all custom 1000 {block}/block.*.dump id radius mass x y z vx vy vz omegax omegay omegaz
dump_modify parts time yes
run 3000
""")
    _lammps(root / "in.block", {})
    out["block"] = block
    return out


def _import(tmp_path, folder, name="run", **options):
    options.setdefault("script", SCRIPT)
    return import_run(tmp_path / f"{name}.h5", str(folder / "silo.*.dump"), pairs=folder / "contacts.dump",
                      precision="double", **options)


def _script_columns(folder):
    first = next(iter_dump(folder / "contacts.dump"))
    return read_script(SCRIPT).columns(list(first.columns))[0]


# ---------------------------------------------------------------------------
# 1. Normal forces push pairs apart
# ---------------------------------------------------------------------------

def test_swapped_atom_columns_are_refused_naming_the_swap(runs, tmp_path):
    with pytest.raises(InputError) as err:
        _import(tmp_path, runs["silo"], columns={"patom1": "c_cpp[2]", "patom2": "c_cpp[1]"})
    message = str(err.value)
    assert "\n" not in message and "swapped" in message and "attractive" in message
    assert "timestep 100000" in message and "c_cpp[2]" in message, message
    assert not (tmp_path / "run.h5").exists()


def test_swapped_atom_columns_from_the_command_line_are_one_line(runs, tmp_path):
    folder = runs["silo"]
    outcome = cli("import", "lammps", "--input", SCRIPT, "--particles", folder / "silo.*.dump", "--pairs",
                  folder / "contacts.dump", "--columns", "patom1=c_cpp[2]", "patom2=c_cpp[1]", "--out",
                  tmp_path / "cli.h5")
    assert_refused(outcome, "swapped", "patom1")


def test_a_pair_dump_with_its_atom_columns_swapped_is_refused(runs, tmp_path):
    text = (runs["silo"] / "contacts.dump").read_text()
    (tmp_path / "swapped.dump").write_text(text.replace("ENTRIES c_cpp[1] c_cpp[2]", "ENTRIES c_cpp[2] c_cpp[1]"))
    parts = sorted(runs["silo"].glob("silo.*.dump"))
    with pytest.raises(InputError, match="swapped"):
        list(read_lammps(parts, pairs=tmp_path / "swapped.dump", columns=_script_columns(runs["silo"]), dt=1e-4))


def test_the_few_attractive_rows_of_real_dumps_are_accepted(runs, tmp_path):
    """Damping pulls a separating pair together (PHYSICS.md: the normal force includes it): a pour's
    collisions and the draining silo have such rows, and import whole."""
    for name in ("silo", "pour"):
        summary = _import(tmp_path, runs[name], name)
        assert summary.frames > 5


# ---------------------------------------------------------------------------
# 2. A wall contact point lies on its sphere's surface
# ---------------------------------------------------------------------------

def _walls_of_other_atoms(src: Path, dst: Path, fix: str = "sides"):
    """The snapshot with the ``contacts`` columns of ``fix`` moved one row on (each atom gets another's)."""
    lines = src.read_text().splitlines(keepends=True)
    head = next(k for k, t in enumerate(lines) if t.startswith("ITEM: ATOMS"))
    columns = lines[head].split()[2:]
    cols = [columns.index(f"f_{fix}[{k}]") for k in range(1, 9)]
    rows = [t.split() for t in lines[head + 1:]]
    moved = [list(r) for r in rows]
    for k, row in enumerate(moved):
        donor = rows[(k + 1) % len(rows)]
        for c in cols:
            row[c] = donor[c]
    dst.write_text("".join(lines[:head + 1]) + "".join(" ".join(r) + "\n" for r in moved))


def test_wall_contacts_off_their_spheres_are_refused(runs, tmp_path):
    src = runs["silo"] / f"silo.{SETTLE + 2000}.dump"
    _walls_of_other_atoms(src, tmp_path / f"silo.{SETTLE + 2000}.dump")
    with pytest.raises(InputError) as err:
        list(read_lammps(tmp_path / f"silo.{SETTLE + 2000}.dump", dt=1e-4))
    message = str(err.value)
    assert "fix sides" in message and "surface" in message and f"timestep {SETTLE + 2000}" in message, message
    assert re.search(r"atom \d+", message), message


def test_real_wall_contacts_lie_on_their_spheres(runs):
    """The pour's impacts (overlaps up to 1.4 % of the radius) and the draining silo's resting contacts."""
    frames = [f for name in ("pour", "silo") for f in read_lammps(str(runs[name] / "silo.*.dump"), dt=1e-4)]
    walls = sum(int(np.count_nonzero(f.contacts.j < 0)) for f in frames)
    assert walls > 100


# ---------------------------------------------------------------------------
# 3. Displacements consistent with the velocities
# ---------------------------------------------------------------------------

def test_renumbered_ids_are_refused_naming_the_snapshot(runs, tmp_path):
    with pytest.raises(InputError) as err:
        _import(tmp_path, runs["reset"])
    message = str(err.value)
    assert "\n" not in message and "renumbered" in message, message
    assert f"timestep {SETTLE + 4000}" in message and f"timestep {SETTLE + 3000}" in message, message
    assert re.search(r"\d+ of 450", message), message


def test_renumbered_ids_are_one_line_from_the_command_line(runs, tmp_path):
    folder = runs["reset"]
    outcome = cli("import", "lammps", "--input", SCRIPT, "--particles", folder / "silo.*.dump", "--pairs",
                  folder / "contacts.dump", "--out", tmp_path / "cli.h5")
    # the snapshots before the renumbered one are kept, marked incomplete (a bad later file, docs/import.md)
    assert_no_traceback(outcome)
    assert outcome.status == 2, outcome.stderr
    lines = [line for line in outcome.stderr.splitlines() if line.startswith("granel: ")]
    assert len(lines) == 2 and "marked incomplete" in lines[0], outcome.stderr
    assert lines[1].startswith("granel: error: ") and "renumbered" in lines[1], lines
    assert f"timestep {SETTLE + 4000}" in lines[1], lines


def test_snapshots_far_apart_and_a_collisional_pour_are_accepted(runs, tmp_path):
    """Every sixth snapshot of the pour (0.6 tau apart, spheres falling and bouncing), periodic along y."""
    files = sorted(runs["pour"].glob("silo.*.dump"), key=lambda p: int(p.name.split(".")[1]))[::6]
    frames = list(read_lammps(files, pairs=runs["pour"] / "contacts.dump", columns=_script_columns(runs["pour"]),
                              dt=1e-4))
    assert len(frames) >= 8


# ---------------------------------------------------------------------------
# 4. A container that leaves out most particles, whatever their speed
# ---------------------------------------------------------------------------

def test_a_container_holding_none_of_a_moving_block_is_refused(runs, tmp_path):
    with pytest.raises(ContainerError) as err:
        import_run(tmp_path / "block.h5", str(runs["block"] / "block.*.dump"), container=Container.parse("x=20:30"))
    message = str(err.value)
    assert "216" in message and "x = 20" in message, message


def test_the_moving_block_in_a_container_around_it_is_accepted(runs, tmp_path):
    summary = import_run(tmp_path / "ok.h5", str(runs["block"] / "block.*.dump"),
                         container=Container.parse("x=-1:6 z=-1:"))
    assert summary.frames == 4


def test_a_silo_drained_into_a_deep_box_is_accepted(runs, tmp_path):
    """Its later frames hold most of the particles below the base (58 % at 4 tau), falling out: only the
    frame that chose the container must hold most of them."""
    summary = _import(tmp_path, runs["deep"], script=runs["deep-script"])
    assert summary.frames == 41 and summary.container.lo[2] == 0.0
    with pytest.raises(ContainerError, match="leaves out"):
        Container.parse("x=-5:5 z=0:").check(read_last(runs["deep"]))


def read_last(folder):
    files = sorted(folder.glob("silo.*.dump"), key=lambda p: int(p.name.split(".")[1]))
    return next(iter(read_lammps(files[-1], dt=1e-4)))


def test_measure_with_a_container_leaving_out_the_block_is_refused(runs, tmp_path):
    import_run(tmp_path / "block.h5", str(runs["block"] / "block.*.dump"))
    outcome = cli("measure", tmp_path / "block.h5", "--container", "z=20:30", "--out", tmp_path / "f.nc", "-q")
    assert_refused(outcome, "216")


# ---------------------------------------------------------------------------
# 5. The script's wall planes agree with the planes the wall contacts lie on
# ---------------------------------------------------------------------------

def test_script_walls_where_no_wall_contact_lies_are_refused_naming_both(runs, tmp_path):
    """The dumps of a run with its walls at x = -4.5 and 4.5, imported with a script that has them at -5, 5."""
    with pytest.raises(InputError) as err:
        _import(tmp_path, runs["narrow"])
    message = str(err.value)
    assert "\n" not in message and "x = -5" in message and "-4.5" in message, message


def test_the_plane_check_takes_the_candidate_planes_and_frames(runs):
    from granel.files.importers.container_of import check_planes_against_contacts

    frames = list(read_lammps(str(runs["narrow"] / "silo.*.dump"), dt=1e-4))[:10]
    planes = {(0, "lo"): [(-5.0, "fix sides xplane")], (0, "hi"): [(5.0, "fix sides xplane")],
              (2, "lo"): [(0.0, "fix lbase region lplate")]}
    with pytest.raises(InputError, match=r"x = -5 .*fix sides xplane.*-4\.5"):
        check_planes_against_contacts(planes, frames)
    right = {(0, "lo"): [(-4.5, "fix sides xplane")], (0, "hi"): [(4.5, "fix sides xplane")],
             (2, "lo"): [(0.0, "fix lbase region lplate")]}
    check_planes_against_contacts(right, frames)  # agrees: nothing raised
