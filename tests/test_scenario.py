"""Scenario: presets match docs/physics.md, TOML round trips, validation names the offending key."""

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

from granel.model.scenario import (
    PRESETS,
    SIZES,
    Geometry,
    Material,
    Output,
    Protocol,
    Scenario,
    ScenarioError,
    preset,
)

ALL = [(p, s) for p in PRESETS for s in SIZES]
REDUCED = [(p, s) for p in PRESETS for s in SIZES if s != "paper"]


def key_error(key):
    """pytest.raises for a ScenarioError whose message starts with ``key``."""
    return pytest.raises(ScenarioError, match="^" + re.escape(key))


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize("name, size", ALL)
def test_toml_round_trip_every_preset(name, size):
    s = preset(name, size)
    text = s.to_toml()
    assert Scenario.from_toml(text) == s
    assert Scenario.from_toml(text).to_toml() == text


@pytest.mark.parametrize("name, size", ALL)
def test_save_load_round_trip_every_preset(tmp_path, name, size):
    s = preset(name, size)
    path = s.save(tmp_path / f"{name}-{size}.toml")
    assert path.read_text() == s.to_toml()
    assert Scenario.load(path) == s
    assert Scenario.load(str(path)) == s


def test_toml_holds_every_key_of_every_section():
    data = tomllib.loads(preset("wide-push", "quick").to_toml())
    assert set(data) == {"name", "seed", "geometry", "material", "protocol", "output"}
    for section, kind in [("geometry", Geometry), ("material", Material), ("protocol", Protocol), ("output", Output)]:
        assert list(data[section]) == [f.name for f in dataclasses.fields(kind)]


def test_round_trip_of_edited_values():
    s = preset("tall-silo", "demo").replace(
        name='odd "name" \\ with\ttab, newline\nand ünïcode',
        seed=12345,
        geometry__width=13,  # an int for a float: equal after the round trip
        geometry__orifice_width=0.0,
        material__dt=3.3e-5,
        material__kn=1.234567890123e5,
        protocol__flow="push",
        protocol__fill="pour",
        protocol__settle_ke=1e-12,
        output__snapshot_interval=0.0033,
        output__contacts=False,
        output__precision="double",
    )
    back = Scenario.from_toml(s.to_toml())
    assert back == s
    assert isinstance(back.geometry.width, float)


def test_empty_and_partial_toml_take_the_defaults():
    assert Scenario.from_toml("") == Scenario()
    s = Scenario.from_toml("[geometry]\nwidth = 60\n")
    assert s.geometry == Geometry(width=60.0) and isinstance(s.geometry.width, float)
    assert s.material == Material() and s.protocol == Protocol() and s.output == Output()


def test_load_missing_file_names_the_presets(tmp_path):
    with pytest.raises(FileNotFoundError, match="tall-silo"):
        Scenario.load(tmp_path / "nope.toml")


# ------------------------------------------------------------------ defaults and presets


def test_material_defaults_are_the_papers():
    m = Material()
    assert m.kn == 2.0e5
    assert m.kt == pytest.approx(2.0 / 7.0 * 2.0e5, rel=1e-15)
    assert m.gamma_n == 50.0 and m.gamma_t == 50.0
    assert m.mu_particles == 0.5 and m.mu_walls == 0.5
    assert m.dt == 1.0e-4
    assert m.diameter == 1.0
    assert m.density == pytest.approx(6.0 / math.pi, rel=1e-15)
    assert m.mass == pytest.approx(1.0, rel=1e-15)


def test_geometry_protocol_output_defaults():
    g = Geometry()
    assert (g.width, g.depth, g.n_particles) == (50.0, 8.0, 55_000)
    assert (g.orifice_width, g.fill_top, g.frozen_below, g.push_speed) == (6.0, 160.0, 7.5, 0.2)
    assert Output().snapshot_interval == 0.2
    assert Scenario().steps_per_snapshot == 2000
    p = Protocol()
    assert p.flow == "drain" and p.pour_rate == 123.0


def test_paper_presets_are_the_studys_three_flows():
    tall, wide, push = (preset(n, "paper") for n in ("tall-silo", "wide-silo", "wide-push"))
    assert tall.geometry.width == 50.0 and tall.geometry.n_particles == 55_000
    assert wide.geometry.width == 150.0 and wide.geometry.n_particles == 100_000
    assert push.geometry == wide.geometry
    for s in (tall, wide, push):
        assert s.geometry.depth == 8.0 and s.geometry.orifice_width == 6.0
        assert s.geometry.frozen_below == 7.5 and s.geometry.push_speed == 0.2
        assert s.geometry.fill_top == 160.0 and s.protocol.fill == "fast"
        assert s.material == Material() and s.output.snapshot_interval == 0.2
    assert tall.protocol.pour_rate == 123.0
    assert wide.protocol.pour_rate == 379.0 and push.protocol.pour_rate == 379.0
    assert (tall.protocol.flow, wide.protocol.flow, push.protocol.flow) == ("drain", "drain", "push")
    # docs/physics.md: the tall silo fills to about z = 110d at phi ~ 0.635
    assert tall.geometry.settled_height() == pytest.approx(110.0, rel=0.05)


@pytest.mark.parametrize("name, size", ALL)
def test_preset_name_and_validity(name, size):
    s = preset(name, size)
    assert s.name == f"{name}/{size}"
    assert s.geometry.fill_top > s.geometry.settled_height()


@pytest.mark.parametrize("name, size", REDUCED)
def test_reduced_sizes_shrink_widths_and_heights_only(name, size):
    small, paper = preset(name, size), preset(name, "paper")
    g, G = small.geometry, paper.geometry
    kept = ("depth", "orifice_width", "push_speed", "frozen_below")
    assert [getattr(g, k) for k in kept] == [getattr(G, k) for k in kept]
    assert small.material == paper.material  # same particle size d, contact law and time step
    assert small.output == paper.output
    assert small.protocol.flow == paper.protocol.flow
    # an inclined chute keeps its 20 d along the flow (Silbert et al.'s 20 d) and thins its layer
    assert (g.width < G.width or name == "inclined-chute") and g.fill_top < G.fill_top and g.n_particles < G.n_particles
    assert g.settled_height() < G.settled_height()
    assert small.protocol.fill == paper.protocol.fill == "fast"


@pytest.mark.parametrize("size", SIZES)
def test_wide_push_uses_the_wide_silo_container(size):
    assert preset("wide-push", size).geometry == preset("wide-silo", size).geometry


def test_unknown_preset_and_size():
    with pytest.raises(ScenarioError, match="unknown preset 'narrow-silo'"):
        preset("narrow-silo")
    with pytest.raises(ScenarioError, match="unknown size 'huge'"):
        preset("tall-silo", "huge")


def test_settled_height_formula():
    g = Geometry(width=20.0, depth=8.0, n_particles=6000, fill_top=100.0)
    assert g.settled_height() == pytest.approx(6000 * math.pi / 6 / (0.635 * 20 * 8))
    assert g.settled_height(phi=0.6) == pytest.approx(6000 * math.pi / 6 / (0.6 * 20 * 8))


# ------------------------------------------------------------------ collision time


def test_collision_time_formula():
    m = Material()
    m_eff = m.mass / 2
    assert m.collision_time() == pytest.approx(math.pi / math.sqrt(m.kn / m_eff - m.gamma_n**2 / 4), rel=1e-14)
    assert m.collision_time() / m.dt == pytest.approx(49.7, abs=0.05)  # the paper resolves a collision in ~50 steps
    other = Material(kn=1.0e5, gamma_n=20.0, density=2.0, dt=1e-5)
    m_eff = other.mass / 2
    assert other.collision_time() == pytest.approx(math.pi / math.sqrt(1.0e5 / m_eff - 100.0), rel=1e-14)


def test_collision_time_matches_a_head_on_collision():
    """Two equal spheres meet head on under F_n = k_n delta - m_eff gamma_n v_n; time the contact."""
    m = Material()
    mass, k, g = m.mass, m.kn, m.gamma_n
    m_eff = mass * mass / (mass + mass)
    h = m.collision_time() / 20000
    x1, x2, v1, v2 = -0.5, 0.5, 1.0, -1.0  # centres touching (d = 1), closing at 2 d/tau
    t = 0.0
    while True:
        delta = 1.0 - (x2 - x1)
        if delta < 0 and t > 0:
            break
        f = k * delta - m_eff * g * (v1 - v2)  # on particle 2, along +x
        # semi-implicit Euler is plenty at 20,000 steps per collision
        v2 += f / mass * h
        v1 -= f / mass * h
        x1 += v1 * h
        x2 += v2 * h
        t += h
    assert t == pytest.approx(m.collision_time(), rel=2e-4)


def test_overdamped_contact_names_gamma_n():
    with key_error("material.gamma_n"):
        Material(gamma_n=1.0e4).collision_time()
    with key_error("material.gamma_n"):
        Scenario(material=Material(gamma_n=1.0e4))


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "key, value",
    [
        ("geometry__width", -50.0),
        ("geometry__depth", -8.0),
        ("geometry__depth", 0.0),
        ("geometry__n_particles", -10),
        ("geometry__n_particles", 0),
        ("geometry__orifice_width", -1.0),
        ("geometry__fill_top", -1.0),
        ("geometry__frozen_below", -7.5),
        ("geometry__push_speed", -0.2),
        ("material__kn", -2e5),
        ("material__kt", 0.0),
        ("material__gamma_n", -1.0),
        ("material__mu_particles", -0.5),
        ("material__mu_walls", -0.5),
        ("material__diameter", -1.0),
        ("material__density", 0.0),
        ("material__dt", -1e-4),
        ("protocol__pour_rate", -1.0),
        ("protocol__settle_friction", -0.1),
        ("protocol__flow_time", 0.0),
        ("protocol__max_settle_time", -1.0),
        ("output__snapshot_interval", -0.2),
        ("output__checkpoint_interval", 0.0),
    ],
)
def test_negative_or_zero_values_name_the_key(key, value):
    with key_error(key.replace("__", ".")):
        preset("tall-silo", "demo").replace(**{key: value})


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_values_name_the_key(value):
    with key_error("geometry.fill_top"):
        preset("tall-silo", "demo").replace(geometry__fill_top=value)


def test_zero_orifice_and_zero_friction_are_allowed():
    s = preset("wide-push", "demo").replace(
        geometry__orifice_width=0.0, material__mu_particles=0.0, material__gamma_t=0.0, protocol__settle_friction=0.0
    )
    assert s.geometry.orifice_width == 0.0


@pytest.mark.parametrize("orifice", [12.0, 20.0])
def test_orifice_as_wide_as_the_base_or_wider(orifice):
    with key_error("geometry.orifice_width"):
        preset("tall-silo", "demo").replace(geometry__orifice_width=orifice)
    assert preset("tall-silo", "demo").replace(geometry__orifice_width=11.9).geometry.orifice_width == 11.9


@pytest.mark.parametrize("key", ["width", "depth"])
def test_container_narrower_than_two_particles(key):
    base = preset("tall-silo", "demo").replace(geometry__orifice_width=0.0, geometry__n_particles=10)
    with key_error(f"geometry.{key}"):
        base.replace(**{f"geometry__{key}": 1.5})


def test_time_step_too_large_for_the_collision_time():
    s = preset("tall-silo", "demo")
    with key_error("material.dt"):
        s.replace(material__dt=1.0e-3)
    with key_error("material.dt"):
        s.replace(material__kn=2.0e7)  # stiffer contact: the paper's dt is now too coarse
    assert s.material.dt == 1.0e-4  # the paper's dt, ~50 steps per collision, is accepted


@pytest.mark.parametrize("kn", [2.0e5, 1.0e4, 3.7e6, 2.0e7, 5.0e8])
def test_time_step_limit_is_a_twentieth_of_the_collision_time(kn):
    """dt <= t_c/20 passes, anything above fails, and the dt the message advises passes."""
    material = Material(kn=kn, kt=2.0 / 7.0 * kn)
    tc = material.collision_time()
    Material(kn=kn, kt=material.kt, dt=tc / 20 * (1 - 1e-9)).validate()
    with pytest.raises(ScenarioError, match=r"^material\.dt: .*20 or more steps") as info:
        Material(kn=kn, kt=material.kt, dt=tc / 20 * (1 + 1e-9)).validate()
    suggested = float(re.search(r"use dt <= ([0-9.eE+-]+)", str(info.value)).group(1))
    assert tc / 25 < suggested <= tc / 20
    Material(kn=kn, kt=material.kt, dt=suggested).validate()


@pytest.mark.parametrize(
    "text, key",
    [
        ("colour = 'red'", "colour"),
        ("[geometry]\nwidth = 50.0\n[solver]\nname = 'x'", "solver"),
        ("[geometry]\nheight = 100.0", "geometry.height"),
        ("[material]\nk_n = 2e5", "material.k_n"),
        ("[protocol]\nrate = 1.0", "protocol.rate"),
        ("[output]\nevery = 0.2", "output.every"),
    ],
)
def test_unknown_keys_in_toml(text, key):
    with key_error(key):
        Scenario.from_toml(text)


@pytest.mark.parametrize(
    "text, key",
    [
        ("[geometry]\nwidth = '50'", "geometry.width"),
        ("[material]\nkn = '2e5'", "material.kn"),
        ("[material]\ndt = true", "material.dt"),
        ("[geometry]\nn_particles = true", "geometry.n_particles"),
        ("[geometry]\nn_particles = 5000.0", "geometry.n_particles"),
        ("[geometry]\nn_particles = '5000'", "geometry.n_particles"),
        ("seed = true", "seed"),
        ("seed = 1.5", "seed"),
        ("seed = 0", "seed"),
        ("name = 3", "name"),
        ("[output]\ncontacts = 1", "output.contacts"),
        ("[output]\nprecision = 'single'", "output.precision"),
        ("[protocol]\nflow = 'shear'", "protocol.flow"),
        ("[protocol]\nfill = 3", "protocol.fill"),
        ("[protocol]\nflow_time = [1.0]", "protocol.flow_time"),
        ("geometry = 3", "geometry"),
    ],
)
def test_wrong_types_in_toml(text, key):
    with key_error(key):
        Scenario.from_toml(text)


def test_bad_toml_syntax_and_non_table():
    with key_error("scenario TOML"):
        Scenario.from_toml("width = = 3")
    with key_error("scenario"):
        Scenario.from_dict([1, 2])


def test_wrong_section_objects():
    with key_error("geometry"):
        Scenario(geometry={"width": 50.0})


@pytest.mark.parametrize("interval", [0.00015, 0.2 + 0.5e-4, 0.5e-4, 1.0e-5])
def test_snapshot_interval_not_a_whole_number_of_steps(interval):
    with key_error("output.snapshot_interval"):
        preset("tall-silo", "demo").replace(output__snapshot_interval=interval)


@pytest.mark.parametrize("interval, steps", [(0.2, 2000), (0.3, 3000), (0.7, 7000), (1.0e-4, 1), (1.0, 10000)])
def test_snapshot_interval_whole_steps(interval, steps):
    assert preset("tall-silo", "demo").replace(output__snapshot_interval=interval).steps_per_snapshot == steps


def test_fill_top_below_the_settled_height():
    s = preset("tall-silo", "demo")
    with key_error("geometry.fill_top"):
        s.replace(geometry__fill_top=10.0)  # settled height is ~17.2d
    with key_error("geometry.fill_top"):
        s.replace(geometry__n_particles=10_000)  # settles to ~86d, above fill_top = 60d
    with key_error("geometry.fill_top"):
        s.replace(geometry__depth=2.1)  # shallower: settles to ~65d
    with key_error("geometry.fill_top"):
        preset("tall-silo", "paper").replace(geometry__fill_top=110.0)  # below ~113.4d


# ------------------------------------------------------------------ replace


def test_replace_section_key():
    s = preset("tall-silo", "demo")
    t = s.replace(geometry__width=14.0)
    assert t.geometry.width == 14.0 and s.geometry.width == 12.0
    assert dataclasses.replace(t.geometry, width=12.0) == s.geometry
    assert (t.material, t.protocol, t.output, t.name, t.seed) == (s.material, s.protocol, s.output, s.name, s.seed)


def test_replace_several_keys_and_sections():
    s = preset("wide-silo", "quick")
    t = s.replace(seed=7, name="mine", geometry__width=30.0, geometry__n_particles=5000, protocol__flow="push")
    assert (t.seed, t.name, t.protocol.flow) == (7, "mine", "push")
    assert (t.geometry.width, t.geometry.n_particles) == (30.0, 5000)
    u = s.replace(geometry=Geometry(width=30.0, n_particles=5000, fill_top=60.0), geometry__depth=10.0)
    assert u.geometry == Geometry(width=30.0, depth=10.0, n_particles=5000, fill_top=60.0)


def test_replace_validates_and_names_the_key():
    s = preset("tall-silo", "demo")
    with key_error("geometry.orifice_width"):
        s.replace(geometry__width=5.0)  # narrower than the 6d slit
    with key_error("geometry.width"):
        s.replace(geometry__width="wide")
    with key_error("geometry.colour"):
        s.replace(geometry__colour=1)
    with key_error("solver"):
        s.replace(solver__steps=1)
    with key_error("colour"):
        s.replace(colour=1)


def test_scenarios_are_immutable():
    s = preset("tall-silo", "demo")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.geometry.width = 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3


# ------------------------------------------------------------------ docs/scenario.md stays accurate

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"


def test_doc_example_is_the_demo_tall_silo():
    text = DOC.read_text()
    example = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    assert example.strip() == preset("tall-silo", "demo").to_toml().strip()


def test_doc_preset_table_matches_the_code():
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) == 10 and cells[0] in PRESETS:
            rows[cells[0], cells[1]] = cells[2:]
    assert set(rows) == set(ALL)
    for (name, size), (width, depth, n, settled, fill_top, fill, flow, flow_time) in rows.items():
        s = preset(name, size)
        g, p = s.geometry, s.protocol
        assert (float(width), float(depth), int(n.replace(",", ""))) == (g.width, g.depth, g.n_particles)
        assert (float(settled), float(fill_top)) == (round(g.settled_height(), 1), g.fill_top)
        assert fill == (p.fill if p.fill != "pour" else f"pour, {p.pour_rate:g}/tau")
        assert (flow, float(flow_time)) == (p.flow, p.flow_time)


def test_doc_lists_every_key_with_its_default():
    text = DOC.read_text()
    for kind in (Geometry, Material, Protocol, Output):
        for f in dataclasses.fields(kind):
            assert f"| `{f.name}` |" in text, f.name


def test_fill_protocols():
    for fill in ("rain", "fast", "pour"):
        s = preset("tall-silo", "demo").replace(protocol__fill=fill)
        assert Scenario.from_toml(s.to_toml()) == s
    with key_error("protocol.fill"):
        preset("tall-silo", "demo").replace(protocol__fill="drop")


@pytest.mark.parametrize("changes", [dict(geometry__hopper_angle=85.0), dict(geometry__orifice_width=0.0)])
def test_a_hopper_needs_walls_below_80_degrees_and_a_slit(changes):
    """A wedge hopper's walls lie below 80 degrees from vertical and converge on a slit: refused by its key
    before any container is built (the check was once lost in an edit, and 85 degrees built a container)."""
    with pytest.raises(ScenarioError, match="geometry.hopper_angle"):
        preset("wedge-hopper", "demo").replace(**changes)


def test_a_checkpoint_from_before_a_new_key_is_the_same_scenario():
    """A checkpoint records its scenario's TOML; one written before granel added a key (here the split
    bottom's two) reads back as the same scenario, so --resume goes on instead of saying it differs."""
    from granel.simulation.driver import _same_scenario

    s = preset("tall-silo", "demo")
    older = "\n".join(line for line in s.to_toml().splitlines()
                      if not line.startswith(("split_speed", "rough_layer")))
    assert older != s.to_toml() and _same_scenario(older, s)
    assert not _same_scenario(older.replace("n_particles = 2000", "n_particles = 2001"), s)
    assert not _same_scenario("not = [toml", s)
