"""A small property-based fuzzer (Hypothesis): Frame construction, scenario TOML and run-file damage
either succeed or raise granel's own error; never another exception, never a hang."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, find, given, settings
from hypothesis.errors import NoSuchExample
from hypothesis import strategies as st

import granel
from granel.errors import GranelError
from granel.model.scenario import Scenario

from .conftest import assert_no_traceback, isolated
from .damage import delete_dataset, flip_byte, set_index, truncate

#: examples per property; GRANEL_FUZZ_EXAMPLES raises them for a longer hunt (CI runs the defaults, derandomized
#: so that a run is reproducible)
_SCALE = int(os.environ.get("GRANEL_FUZZ_EXAMPLES", "0")) or None
FUZZ = settings(max_examples=_SCALE or 150, deadline=None, derandomize=_SCALE is None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
FUZZ_FILES = settings(max_examples=_SCALE or 40, deadline=None, derandomize=_SCALE is None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture])

# ---------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------

special = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 0.5, 1.0, -1.0])
number = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), special)


#: a sane value: finite and moderate (positive where ``positive``)
sane = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)
positive = st.floats(1e-3, 10.0, allow_nan=False, allow_infinity=False)


def _array(draw, n, tail, positive_only=False):
    """An argument for an array of ``n`` rows of shape ``tail``: most often a sane one (so that whole
    frames get accepted and checked), otherwise of any shape, kind and value."""
    if draw(st.sampled_from([True, True, True, False])):
        size = n * int(np.prod(tail))
        values = draw(st.lists(positive if positive_only else sane, min_size=size, max_size=size))
        return np.array(values, dtype=float).reshape((n,) + tail)
    shape = draw(st.sampled_from([(n,) + tail, (n,) + tail, (n,), (n + 1,) + tail, (n, 2), ()]))
    kind = draw(st.sampled_from(["float", "float", "int", "text", "list"]))
    size = int(np.prod(shape)) if shape else 1
    if kind == "text":
        return np.array(["x"] * size).reshape(shape)
    if kind == "int":
        return np.array(draw(st.lists(st.integers(-(2**70), 2**70), min_size=size, max_size=size)),
                        dtype=object).reshape(shape)
    values = np.array(draw(st.lists(number, min_size=size, max_size=size)), dtype=float).reshape(shape)
    return values.tolist() if kind == "list" else values


@st.composite
def frame_arguments(draw):
    n = draw(st.integers(0, 4))
    ids = draw(st.one_of(
        st.lists(st.integers(0, 10**6), min_size=n, max_size=n, unique=True).map(np.array),
        st.lists(st.integers(-(2**64), 2**64), min_size=n, max_size=n).map(lambda v: np.array(v, dtype=object)),
        st.lists(st.integers(0, 2**64 - 1), min_size=n, max_size=n).map(lambda v: np.array(v, dtype=np.uint64)),
        st.lists(number, min_size=n, max_size=n).map(np.array),
    ))
    if draw(st.booleans()):  # a sane box
        lo = draw(st.lists(st.floats(-50.0, 0.0), min_size=3, max_size=3))
        hi = [a + draw(st.floats(1.0, 100.0)) for a in lo]
    else:
        lo = draw(st.lists(number, min_size=3, max_size=3))
        hi = draw(st.lists(number, min_size=3, max_size=3))
    periodic = draw(st.one_of(st.lists(st.booleans(), min_size=3, max_size=3),
                              st.lists(st.sampled_from(["no", "yes", 2, 0, 1, None]), min_size=3, max_size=3)))
    return dict(time=draw(st.one_of(sane, number)), ids=ids, x=_array(draw, n, (3,)), v=_array(draw, n, (3,)),
                omega=_array(draw, n, (3,)), radius=_array(draw, n, (), True), mass=_array(draw, n, (), True),
                box_args=(lo, hi, periodic))


def _frame_or_none(args):
    """The Frame that ``args`` make, or None where granel refuses them with its own error."""
    args = dict(args)
    box_args = args.pop("box_args")
    try:
        box = granel.Box(*box_args)
        return granel.Frame(box=box, **args)
    except GranelError:
        return None


@FUZZ
@given(frame_arguments())
def test_fuzz_frame_construction(args):
    frame = _frame_or_none(args)
    if frame is None:
        return
    # what was accepted is valid: finite, right shapes, unique int64 ids
    box = frame.box
    assert np.all(np.isfinite(frame.x)) and frame.x.shape == (len(frame), 3)
    assert frame.ids.dtype == np.int64 and len(np.unique(frame.ids)) == len(frame)
    assert np.all(frame.radius > 0) and np.all(frame.mass > 0)
    assert np.all(box.hi > box.lo) and box.periodic.dtype == bool


#: for the reachability checks: enough tries to find an accepted input, derandomized
_FIND = settings(max_examples=2000, deadline=None, derandomize=True, database=None)


def test_the_frame_fuzzer_reaches_accepted_frames():
    """The property above checks what granel accepts, so the fuzzer must make inputs granel accepts (with
    particles); a strategy that never does (here: every radius negative) is caught."""
    accepted = find(frame_arguments(), lambda a: (f := _frame_or_none(a)) is not None and len(f) > 0, settings=_FIND)
    assert len(_frame_or_none(accepted)) > 0
    negative = frame_arguments().map(lambda a: {**a, "radius": np.full(len(a["ids"]), -1.0)})
    with pytest.raises(NoSuchExample):
        find(negative, lambda a: (f := _frame_or_none(a)) is not None and len(f) > 0,
             settings=settings(_FIND, max_examples=300))


# ---------------------------------------------------------------------------
# Scenario TOML
# ---------------------------------------------------------------------------

_KEYS = {section: [f.name for f in cls.__dataclass_fields__.values()]
         for section, cls in granel.model.scenario._SECTIONS.items()}
toml_value = st.one_of(
    st.integers(-(2**63), 2**63 - 1), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=8), st.lists(st.integers(0, 3), max_size=3),
    st.sampled_from([0, 1, 2**31, 1e308, -1.0, 1e-308, "drain", "push", "pour", "rain", "double", 0.2, 5.0]),
)


def _toml_literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value == math.inf else "-inf" if value == -math.inf else repr(value))
    if isinstance(value, str):
        return '"' + "".join(c if c.isalnum() or c in " -_." else f"\\u{ord(c):04x}" for c in value) + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_literal(v) for v in value) + "]"
    return str(value)


@st.composite
def scenario_toml(draw):
    lines = []
    if draw(st.booleans()):
        lines.append(f"seed = {_toml_literal(draw(toml_value))}")
    if draw(st.booleans()):
        lines.append(f"name = {_toml_literal(draw(toml_value))}")
    for section, keys in _KEYS.items():
        if not draw(st.booleans()):
            continue
        lines.append(f"[{draw(st.sampled_from([section, section, section, 'nonsense']))}]")
        for key in draw(st.lists(st.sampled_from(keys + ["unknown_key"]), max_size=4, unique=True)):
            lines.append(f"{key} = {_toml_literal(draw(toml_value))}")
    return "\n".join(lines) + "\n"


def _scenario_or_none(text):
    try:
        return Scenario.from_toml(text)
    except GranelError:
        return None


@FUZZ
@given(scenario_toml())
def test_fuzz_scenario_toml(text):
    scenario = _scenario_or_none(text)
    if scenario is None:
        return
    # what was accepted round-trips and is within the limits
    assert Scenario.from_toml(scenario.to_toml()) == scenario
    assert 1 <= scenario.seed <= granel.model.scenario.MAX_SEED


def test_the_scenario_fuzzer_reaches_accepted_scenarios():
    """The fuzzer makes TOML that granel accepts, including some that changes a setting; a strategy that
    never does (every text under an unknown section) is caught."""
    default = Scenario()
    accepted = find(scenario_toml(), lambda s: (sc := _scenario_or_none(s)) is not None and sc != default,
                    settings=_FIND)
    assert _scenario_or_none(accepted) != default
    unknown = scenario_toml().map(lambda s: "[nonsense]\nkey = 1\n" + s)
    with pytest.raises(NoSuchExample):
        find(unknown, lambda s: _scenario_or_none(s) is not None, settings=settings(_FIND, max_examples=300))


# ---------------------------------------------------------------------------
# Run-file damage
# ---------------------------------------------------------------------------

damage = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0)),
    st.tuples(st.just("delete"), st.sampled_from(["particles/x", "particles/mass", "contacts/i", "contacts/arm",
                                                  "frames/particle_count", "frames/contact_offset", "frames"])),
    st.tuples(st.just("index"), st.tuples(st.integers(0, 10), st.sampled_from(
        ["time", "particle_offset", "particle_count", "contact_offset", "contact_count"]),
        st.sampled_from([-1, 0, 1, 7, 10**6, 2**62, -(2**63)]))),
)


def _damage(src, dst, how):
    kind, arg = how
    size = os.path.getsize(src)
    if kind == "truncate":
        return truncate(src, dst, int(arg * size))
    if kind == "flip":
        return flip_byte(src, dst, min(size - 1, int(arg * size)))
    if kind == "delete":
        return delete_dataset(src, dst, arg)
    row, field, value = arg
    return set_index(src, dst, row, field, value)


def _use_damaged(path):
    """What a user does with a run file: open it, read every frame, check it, measure a frame."""
    from granel.measurement import CellGrid
    from granel.files.check import check_run

    with granel.load(path) as run:
        for frame in run:
            pass
        if len(run):
            granel.measure(run[-1], CellGrid.for_box(run[-1].box))
    return str(check_run(path))


@FUZZ_FILES
@given(damage)
def test_fuzz_run_file_damage(work, how):
    damaged = _damage(work / "run.h5", work / "damaged.h5", how)
    outcome = isolated(_use_damaged, damaged, timeout=30)
    assert_no_traceback(outcome)
    if isinstance(outcome.value, dict):
        assert outcome.value["granel"], outcome.value
    else:
        assert outcome.status == 0, outcome.stderr


# ---------------------------------------------------------------------------
# Dump damage (import)
# ---------------------------------------------------------------------------

_DUMPS = os.path.join(os.path.dirname(__file__), "..", "data", "liggghts_dumps")

dump_damage = st.tuples(
    st.sampled_from(["part", "pair", "wall"]),
    st.sampled_from(["truncate", "flip", "delete line", "duplicate line", "token"]),
    st.floats(0.0, 1.0),
    st.sampled_from(["x", "nan", "1e999", "-", "", "1.5.3", "0x10", "ITEM:", "1_000", "9" * 30]),
)


def _damage_dump(folder, how):
    """Copy the LIGGGHTS dumps of step 6000 into ``folder`` with one of them damaged."""
    import gzip

    which, kind, where, token = how
    texts = {"part": gzip.open(os.path.join(_DUMPS, "part.6000.dump.gz"), "rt").read(),
             "pair": open(os.path.join(_DUMPS, "pair.6000.dump")).read(),
             "wall": open(os.path.join(_DUMPS, "wall.6000.dump")).read()}
    text = texts[which]
    lines = text.splitlines(keepends=True)
    k = min(len(lines) - 1, int(where * len(lines)))
    if kind == "truncate":
        text = text[: int(where * len(text))]
    elif kind == "flip":
        at = min(len(text) - 1, int(where * len(text)))
        text = text[:at] + chr((ord(text[at]) + 37) % 127 or 1) + text[at + 1:]
    elif kind == "delete line":
        text = "".join(lines[:k] + lines[k + 1:])
    elif kind == "duplicate line":
        text = "".join(lines[: k + 1] + lines[k:])
    else:
        values = lines[k].split(" ")
        values[min(len(values) - 1, int(where * 7) % max(len(values), 1))] = token
        text = "".join(lines[:k] + [" ".join(values)] + lines[k + 1:])
    texts[which] = text
    for name, body in texts.items():
        with open(os.path.join(folder, f"{name}.6000.dump"), "w") as fh:
            fh.write(body)
    return folder


def _import_damaged(folder):
    """What a user does with dumps: read them as LIGGGHTS's, and the particles as LAMMPS's."""
    from granel.files.importers import read_lammps, read_liggghts

    frames = list(read_liggghts(os.path.join(folder, "part.6000.dump"), pairs=os.path.join(folder, "pair.6000.dump"),
                                walls=os.path.join(folder, "wall.6000.dump"), dt=1e-4,
                                pair_keywords="pos vel id force force_normal force_tangential torque history "
                                              "contactArea delta", wall_keywords="pos id force delta"))
    frames += list(read_lammps(os.path.join(folder, "part.6000.dump"), dt=1e-4))
    return [len(f) for f in frames]


@FUZZ_FILES
@given(dump_damage)
def test_fuzz_dump_damage(work, how):
    folder = work / "dumps"
    folder.mkdir(exist_ok=True)
    _damage_dump(str(folder), how)
    outcome = isolated(_import_damaged, str(folder), timeout=30)
    assert_no_traceback(outcome)
    if isinstance(outcome.value, dict):
        assert outcome.value["granel"], outcome.value
    else:
        assert outcome.status == 0, outcome.stderr
