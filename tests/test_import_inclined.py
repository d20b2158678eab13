"""An imported run's inclined walls: a LAMMPS script whose wall fixes act on ``region prism ... side out``
(a wedge hopper, as granel writes it: granel.simulation.engines.lammps_input) gives the importer's
container those walls (:class:`granel.model.geometry.InclinedWall`), read by granel's own script reader;
prisms tilted in y, or ``side in``, are not walls of the container and stay among the walls it names."""

from __future__ import annotations

from granel.files.importers.container_of import inclined_walls
from granel.files.importers.lammps_script import read_script
from granel.model.contact_law import HookeanHistory
from granel.model.geometry import WedgeHopper
from granel.simulation.engines.lammps_input import base_region_commands, wall_commands

HEAD = """units lj
atom_style sphere
dimension 3
boundary f p fm
region box block -5 5 0 8 -4 20 units box
create_box 1 box
"""
DUMP = "dump parts all custom 500 p.*.dump id radius mass x y z vx vy vz\nrun 1000\n"


def test_the_script_reader_finds_granel_hopper_walls(tmp_path):
    hopper = WedgeHopper(10.0, 8.0, 6.0, 30.0)
    body = "\n".join(base_region_commands(hopper) + wall_commands(hopper, HookeanHistory())) + "\n"
    body += "region tilted prism -5 -4 0 8 0 1 0.5 0.3 0 side out units box\n"
    body += "fix odd all wall/gran/region granular hooke 1.0 1.0 tangential linear_history 1.0 1.0 0.5 region tilted\n"
    script = tmp_path / "in.hopper"
    script.write_text(HEAD + body + DUMP)
    parsed = read_script(script, through_lammps=False)
    walls = inclined_walls(parsed)
    assert [w.name for w in walls] == ["hopper_left", "hopper_right"]
    for got, want in zip(walls, hopper.inclined):
        assert got == want
    _, other = parsed.container_planes()  # the importer keeps those that are not inclined walls
    assert any("tilted" in o for o in other)
