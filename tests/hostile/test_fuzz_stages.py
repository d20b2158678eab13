"""The fuzzer, extended (issue 22) to the reproduction's stage cache and to the exports: a damaged
manifest, start marker or product is recomputed, or refused with granel's error; never a traceback, and
a stage is reused only while its products are the ones recorded (no stale result)."""

from __future__ import annotations

import json
import os
import shutil

from hypothesis import given
from hypothesis import strategies as st

from granel.errors import GranelError
from granel.study.stages import StageStore

from .conftest import assert_no_traceback, isolated
from .damage import flip_byte, truncate
from .test_fuzz import FUZZ_FILES

VALUES = st.one_of(st.none(), st.booleans(), st.integers(-3, 10**12), st.floats(allow_nan=True),
                   st.text(max_size=5), st.lists(st.integers(0, 3), max_size=3), st.just({}),
                   st.just({"out.txt": {"size": "x"}}), st.just({"out.txt": None}))

manifest_damage = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0)),
    st.tuples(st.just("set"), st.tuples(st.sampled_from(["digest", "products", "inputs", "seconds", "stage",
                                                         "granel_version"]), VALUES)),
    st.tuples(st.just("delete"), st.sampled_from(["digest", "products", "inputs", "seconds"])),
    st.tuples(st.just("product"), st.sampled_from(["edit", "delete", "grow", "replace"])),
    st.tuples(st.just("started"), st.sampled_from(["garbage", "json list", "other digest", "empty"])),
    st.tuples(st.just("not json"), st.sampled_from(["[]", "null", "1", '"x"', "{"])),
)


class Stage:
    """Writes out.txt; the text says which call made it."""

    def __init__(self):
        self.calls = 0

    def __call__(self, folder, resume):
        self.calls += 1
        (folder / "out.txt").write_text(f"made by call {self.calls}\n")
        return ["out.txt"]


def _damage(folder, how):
    kind, arg = how
    manifest, product, started = folder / "stage.json", folder / "out.txt", folder / "stage.started"
    if kind in ("truncate", "flip"):
        tmp = folder.parent / "m.tmp"
        shutil.copy(manifest, tmp)
        size = os.path.getsize(tmp)
        (truncate(tmp, manifest, int(arg * size)) if kind == "truncate"
         else flip_byte(tmp, manifest, min(size - 1, int(arg * size))))
        tmp.unlink()
    elif kind in ("set", "delete"):
        record = json.loads(manifest.read_text())
        if kind == "set":
            record[arg[0]] = arg[1]
        else:
            record.pop(arg, None)
        manifest.write_text(json.dumps(record))
    elif kind == "product":
        if arg == "edit":
            product.write_text("made by call 9\n")  # same size, other bytes
        elif arg == "delete":
            product.unlink()
        elif arg == "grow":
            product.write_text(product.read_text() + "more\n")
        else:
            product.unlink()
            product.mkdir()
    elif kind == "started":
        started.write_text({"garbage": "\x00\xff{", "json list": "[1, 2]", "other digest": '{"digest": "00"}',
                            "empty": ""}[arg])
    else:
        manifest.write_text(arg)


def _use(root, how):
    store, stage = StageStore(root), Stage()
    inputs = {"cell": 2.5}
    first = store.run("a", inputs, stage)
    _damage(first.folder, how)
    result = None
    try:
        result = store.run("a", inputs, stage)
    except GranelError as exc:
        return {"refused": str(exc)}
    text = (result.folder / "out.txt").read_text()
    if result.reused:  # reused only with the product it recorded
        assert text == "made by call 1\n", f"a damaged stage was reused: {how}: {text!r}"
    else:
        assert text == f"made by call {stage.calls}\n"
    again = store.run("a", inputs, stage)  # once remade, the stage is whole again: reused
    assert again.reused, how
    try:
        store.load("a")
    except GranelError as exc:
        return {"refused": str(exc)}
    return {"reused": result.reused}


def _use_kept(root, how):
    """A kept stage (a simulation: hours of work) is never remade unasked: reused while intact, else
    refused (with what to do), its folder left in place."""
    store, stage = StageStore(root), Stage()
    first = store.run("sim", {"seed": 1}, stage, keep=True)
    _damage(first.folder, how)
    try:
        result = store.run("sim", {"seed": 1}, stage, keep=True)
    except GranelError as exc:
        assert stage.calls == 1 and first.folder.is_dir()
        return {"refused": str(exc)}
    assert result.reused and stage.calls == 1, f"a kept stage was remade unasked: {how}"
    assert (result.folder / "out.txt").read_text() == "made by call 1\n"
    return {"reused": True}


@FUZZ_FILES
@given(manifest_damage)
def test_fuzz_kept_stage(tmp_path_factory, how):
    outcome = isolated(_use_kept, tmp_path_factory.mktemp("kept"), how, timeout=30)
    assert_no_traceback(outcome)
    if "raised" in (outcome.value or {}):
        assert outcome.value["granel"], outcome.value
    else:
        assert outcome.status == 0, (outcome.status, outcome.stderr)


@FUZZ_FILES
@given(manifest_damage)
def test_fuzz_stage_cache(tmp_path_factory, how):
    root = tmp_path_factory.mktemp("stages")
    outcome = isolated(_use, root, how, timeout=30)
    assert_no_traceback(outcome)
    if "raised" in (outcome.value or {}):
        assert outcome.value["granel"], outcome.value
    else:
        assert outcome.status == 0, (outcome.status, outcome.stderr)


field_damage = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0)),
)


def _export(fields, run, out):
    from granel.measurement.per_particle import particles_dump
    from granel.files.exporters.vtk import fields_to_vtk

    fields_to_vtk(fields, os.path.join(out, "vtk"))
    return {"particles": particles_dump(run, fields, os.path.join(out, "p.dump"))}  # not an int: the exit status


@FUZZ_FILES
@given(field_damage)
def test_fuzz_exports_of_damaged_fields(work, how):
    kind, where = how
    size = os.path.getsize(work / "fields.nc")
    damaged = work / "damaged.nc"
    (truncate(work / "fields.nc", damaged, int(where * size)) if kind == "truncate"
     else flip_byte(work / "fields.nc", damaged, min(size - 1, int(where * size))))
    out = work / f"out-{kind}-{where:.6f}"
    out.mkdir(exist_ok=True)
    outcome = isolated(_export, str(damaged), str(work / "run.h5"), str(out), timeout=60)
    assert_no_traceback(outcome)
    if "raised" in (outcome.value or {}):
        assert outcome.value["granel"], outcome.value
    else:
        assert outcome.status == 0, (outcome.status, outcome.stderr)


def test_a_fields_file_with_a_damaged_attribute_is_one_error(work):
    """Found by the long hunt (GRANEL_FUZZ_EXAMPLES=400): a byte flipped in the fields file's header
    (offset 1/128 of its size) made netCDF4 raise AttributeError ("Can't open HDF5 attribute"), a
    traceback; now one RunFileError for the fields and the tracers files alike."""
    size = os.path.getsize(work / "fields.nc")
    damaged = flip_byte(work / "fields.nc", work / "damaged.nc", int(0.0078125 * size))
    out = work / "out"
    out.mkdir()
    outcome = isolated(_export, str(damaged), str(work / "run.h5"), str(out), timeout=60)
    assert_no_traceback(outcome)
    assert outcome.value["granel"] and "cannot read it as a netCDF fields file" in outcome.value["message"]
