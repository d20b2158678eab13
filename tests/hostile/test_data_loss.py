"""Data loss: no command writes over its own input, writers never share a temporary file, a damaged
index is reported (not hidden), and appending never drops frames it did not write."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

import granel
from granel.errors import GranelError, RunFileError

from .conftest import Unchanged, assert_api_refused, assert_no_traceback, assert_refused, cli, isolated
from .damage import set_index

# ---------------------------------------------------------------------------
# --out equal to an input, by the same name, another spelling, a symbolic link or a hard link
# ---------------------------------------------------------------------------


def _alias(work, target, how):
    """Another name for ``target``: itself, a spelling with ./.., a symbolic link, a hard link."""
    if how == "same":
        return target
    if how == "spelling":
        return work / "sub" / ".." / target.name if (work / "sub").mkdir() is None else None
    if how == "symlink":
        link = work / f"link-{target.name}"
        link.symlink_to(target)
        return link
    link = work / f"hard-{target.name}"
    os.link(target, link)
    return link


ALIASES = ["same", "spelling", "symlink", "hardlink"]


@pytest.mark.parametrize("how", ALIASES)
@pytest.mark.parametrize("case", ["measure-out", "measure-plot", "tracers-run", "tracers-fields", "plot-fields",
                                  "salvage-run", "run-scenario", "run-save-scenario"])
def test_output_never_overwrites_an_input(work, case, how):
    run, fields = work / "run.h5", work / "fields.nc"
    toml = work / "s.toml"
    toml.write_text('name = "x"\n[geometry]\nn_particles = 100\nwidth = 8.0\nfill_top = 30.0\n')
    target = {"measure-out": run, "measure-plot": run, "tracers-run": run, "tracers-fields": fields,
              "plot-fields": fields, "salvage-run": run, "run-scenario": toml, "run-save-scenario": toml}[case]
    alias = _alias(work, target, how)
    argv = {
        "measure-out": ("measure", run, "--out", alias, "--overwrite", "-q"),
        "measure-plot": ("measure", run, "--out", work / "f2.nc", "--plot", alias, "-q"),
        "tracers-run": ("tracers", run, "--fields", fields, "--out", alias, "--overwrite", "-q"),
        "tracers-fields": ("tracers", run, "--fields", fields, "--out", alias, "--overwrite", "-q"),
        "plot-fields": ("plot", fields, "--out", alias),
        "salvage-run": ("check", run, "--salvage", alias, "--overwrite", "-q"),
        "run-scenario": ("run", toml, "--out", alias, "--overwrite", "-q"),
        "run-save-scenario": ("run", toml, "--out", work / "r.h5", "--save-scenario", alias, "-q"),
    }[case]
    kept = Unchanged(run, fields, toml)
    outcome = cli(*argv, timeout=60)
    line = assert_refused(outcome)
    assert "same file" in line or ".png" in line, line
    kept.check()


@pytest.mark.parametrize("suffix", [".packing", ".restart", ".state.json"])
def test_run_outputs_never_overwrite_the_packing(work, suffix):
    packing = work / f"r.h5{suffix}"
    packing.write_bytes(b"a packing from another run")
    kept = Unchanged(packing)
    outcome = cli("run", "tall-silo", "--packing", packing, "--out", work / "r.h5", "--overwrite", "-q", timeout=60)
    if suffix == ".packing":  # a run from a packing writes no packing of its own: only the checkpoint files
        assert_no_traceback(outcome)
    else:
        assert_refused(outcome, "same file")
    kept.check()


@pytest.mark.parametrize("command", ["measure", "tracers", "salvage"])
def test_overwrite_replaces_only_files_of_its_kind(work, command):
    victim = work / "notes.toml"
    victim.write_text("precious = true\n")
    kept = Unchanged(victim)
    argv = {"measure": ("measure", work / "run.h5", "--out", victim, "--overwrite", "-q"),
            "tracers": ("tracers", work / "run.h5", "--fields", work / "fields.nc", "--out", victim, "--overwrite", "-q"),
            "salvage": ("check", work / "run.h5", "--salvage", victim, "--overwrite", "-q")}[command]
    assert_refused(cli(*argv), "not")
    kept.check()


def test_measure_refuses_to_overwrite_a_run_file_via_the_api(work):
    from granel.files.fields import FieldsWriter

    def write():
        FieldsWriter(work / "run.h5", overwrite=True)

    assert_api_refused(isolated(write), GranelError, "not a file written by granel measure")


# ---------------------------------------------------------------------------
# Two writers of the same output
# ---------------------------------------------------------------------------


def _two_measures(work, overwrite):
    """Start two `granel measure` of the same output at once (forked), return both exit statuses."""
    from granel.cli import main

    argv = ["measure", str(work / "run.h5"), "--out", str(work / "same.nc"), "-q"] + (["--overwrite"] if overwrite else [])
    pids = []
    for _ in range(2):
        pid = os.fork()
        if pid == 0:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            try:
                code = main(argv)
            except BaseException:  # noqa: BLE001
                code = 99
            os._exit(code)
        pids.append(pid)
    return [os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) for pid in pids]


@pytest.mark.parametrize("overwrite", [False, True])
@pytest.mark.parametrize("attempt", range(3))
def test_two_writers_of_one_output(work, overwrite, attempt):
    statuses = _two_measures(work, overwrite)
    assert 99 not in statuses and 3 not in statuses, statuses
    assert 0 in statuses
    if not overwrite:
        assert sorted(statuses) in ([0, 0], [0, 2]), statuses  # the second is refused, or both were in time
    ds = granel.files.fields.load_fields(work / "same.nc")  # whoever won, the file is complete and valid
    assert ds.sizes["time"] == 11
    assert not [p for p in os.listdir(work) if p.startswith("same.nc.") and not p.endswith(".part")]


def test_writer_temporaries_are_exclusive(work):
    from granel.files.publish import temporary_beside

    names = {temporary_beside(work / "x.nc") for _ in range(50)}
    assert len(names) == 50 and all(p.exists() for p in names)


def test_run_writers_do_not_replace_each_other(work):
    from granel.files.runfile import RunWriter

    with granel.load(work / "run.h5") as run:
        frame = run[0]
    first = RunWriter(work / "new.h5")
    second = RunWriter(work / "new.h5")  # both started before either created the file
    first.append(frame)
    with pytest.raises(granel.errors.OutputExistsError, match="another writer"):
        second.append(frame)
    first.close()
    with pytest.raises(granel.errors.OutputExistsError):  # nor by closing (an empty run)
        second.close()
    with granel.load(work / "new.h5") as run:
        assert len(run) == 1


# ---------------------------------------------------------------------------
# A damaged index row is reported, the other frames stay readable, appending refuses
# ---------------------------------------------------------------------------

BAD_ROWS = [
    (3, "time", np.nan),
    (5, "time", 1e300),
    (2, "time", -5.0),
    (4, "particle_offset", -1),
    (6, "particle_count", 10**12),
    (1, "contact_offset", 0),
    (7, "box_lo", [np.nan, 0.0, 0.0]),
    (9, "box_hi", [-1e9, -1e9, -1e9]),
    (0, "particle_offset", 10**9),
]


@pytest.mark.parametrize("row, field, value", BAD_ROWS)
def test_damaged_index_row_is_reported(work, row, field, value):
    damaged = set_index(work / "run.h5", work / "bad.h5", row, field, value)
    kept = Unchanged(damaged)
    outcome = cli("measure", damaged, "--out", work / "o.nc", "-q")
    line = assert_refused(outcome, "damaged", "index rows", "intact")
    assert f"{row}" in line
    kept.check()

    def skip():
        import warnings

        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            with granel.load(damaged, damaged="skip") as run:
                return [float(t) for t in run.times], list(run.damage)

    times, damage = isolated(skip).value
    with granel.load(work / "run.h5") as intact:
        expected = [float(t) for k, t in enumerate(intact.times) if k != row]
    assert times == expected  # every other frame is still there
    assert damage

    def append():
        from granel.files.runfile import RunWriter

        RunWriter(damaged, mode="a")

    assert_api_refused(isolated(append), RunFileError, "damaged", "drop")
    kept.check()  # appending never dropped the frames after the damage

    check = cli("check", damaged, "-q")
    assert_no_traceback(check)
    assert check.status == 1 and "damaged" in check.stdout
    salvage = cli("check", damaged, "--salvage", work / "saved.h5", "-q")
    assert salvage.status == 0, salvage.stderr
    with granel.load(work / "saved.h5") as saved:
        assert [float(t) for t in saved.times] == expected
        assert saved.metadata["salvaged_from"]["frames_kept"] == len(expected)


def test_unfinished_last_append_is_not_damage(work):
    """The last row of an append cut short (fill values in it) is simply not a frame yet."""
    shutil.copy(work / "run.h5", work / "cut.h5")
    import h5py

    with h5py.File(work / "cut.h5", "r+") as f:
        n = f["frames/time"].shape[0]
        for name in ("time", "particle_offset"):
            f["frames"][name].resize(n + 1, axis=0)  # resized, value not yet written: the fill value
    with granel.load(work / "cut.h5") as run:
        assert len(run) == n and not run.damage


def test_second_run_of_the_same_output_is_refused(work):
    """Two `granel run` of one --out would interleave their checkpoints: the second is refused at once."""
    import fcntl

    from granel.simulation.driver import simulate

    out = work / "r.h5"
    fd = os.open(work / "r.h5.lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)  # what a running `granel run --out r.h5` holds

    class Engine:
        """Builds nothing; the driver takes the lock once the engine is built."""

        name, is_root, closed = "stub", True, False

        def build(self, *args, **kwargs):
            pass

        def set_friction(self, *args):
            raise AssertionError("the fill went on although another run holds the lock")

        def close(self):
            Engine.closed = True

    try:
        from granel.errors import BusyError

        with pytest.raises(BusyError, match="another granel run"):
            simulate(granel.preset("tall-silo", "demo"), Engine(), out)
        assert Engine.closed and not out.exists()
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------
# issue 22, round two
# ---------------------------------------------------------------------------


def test_export_particles_never_replaces_a_run_file(work):
    """`granel export particles --out victim.h5` replaced a run file with a text dump, exit 0."""
    victim = work / "victim.h5"
    shutil.copy(work / "run.h5", victim)
    kept = Unchanged(victim)
    for extra in ((), ("--overwrite",)):
        outcome = cli("export", "particles", work / "run.h5", "--fields", work / "fields.nc", "--out", victim, *extra)
        assert_refused(outcome, "exists" if not extra else "not a LAMMPS text dump")
        kept.check()
    dump = work / "p.dump"
    assert cli("export", "particles", work / "run.h5", "--fields", work / "fields.nc", "--out", dump).status == 0
    assert_refused(cli("export", "particles", work / "run.h5", "--fields", work / "fields.nc", "--out", dump), "exists")
    assert cli("export", "particles", work / "run.h5", "--fields", work / "fields.nc", "--out", dump,
               "--overwrite").status == 0, "a dump of its own kind is replaced with --overwrite"
    assert not list(work.glob("p.dump.*.part")), "no temporary left behind"


def test_export_particles_refuses_fields_of_another_run(work, assets):
    outcome = cli("export", "particles", work / "run.h5", "--fields", work / assets["foreign_fields"].name, "--out",
                  work / "p.dump")
    assert_refused(outcome, "another run")
    assert not (work / "p.dump").exists()


@pytest.mark.parametrize("target", ["packing", "restart"])
def test_save_scenario_never_writes_over_the_packing_or_the_checkpoint(work, target):
    """`granel run tall-silo --packing P --save-scenario P` wrote the scenario over the packing."""
    packing = work / "r.h5.packing"
    packing.write_bytes(b"a packing from another run")
    restart = work / "r.h5.restart"
    restart.write_bytes(b"a checkpoint")
    victim = packing if target == "packing" else restart
    kept = Unchanged(packing, restart)
    outcome = cli("run", "tall-silo", "--packing", packing, "--out", work / "r.h5", "--save-scenario", victim, "-q",
                  timeout=60)
    assert_refused(outcome, "same file")
    kept.check()


@pytest.mark.parametrize("suffix", [".packing", ".packing.json", ".restart", ".state.json"])
def test_a_new_run_never_replaces_an_earlier_runs_files_unasked(work, suffix):
    """The run file is gone but its packing (or checkpoint) is still there: a new run with that --out is
    refused without --overwrite, before any work, and the file is kept byte for byte."""
    left = work / f"gone.h5{suffix}"
    left.write_bytes(b"hours of an earlier run")
    kept = Unchanged(left)
    assert_refused(cli("run", "tall-silo", "--size", "demo", "--out", work / "gone.h5", "-q", timeout=60),
                   "exist beside")
    kept.check()
    assert not (work / "gone.h5").exists()


@pytest.mark.parametrize("command", ["plot", "measure --plot", "example"])
def test_figures_and_the_example_replace_only_files_of_their_kind(work, command):
    """plot --out, measure --plot and example OUT: an existing file is refused without --overwrite, and
    with it only a PNG image (a run file for example) is replaced; the victim is kept byte for byte."""
    victim = work / ("victim.png" if command != "example" else "victim.h5")
    victim.write_text("precious = true\n")  # named like the output, of another kind
    kept = Unchanged(victim)
    argv = {"plot": ("plot", work / "fields.nc", "--out", victim),
            "measure --plot": ("measure", work / "run.h5", "--out", work / "new-fields.nc", "--plot", victim, "-q"),
            "example": ("example", victim)}[command]
    assert_refused(cli(*argv), "exists")
    assert_refused(cli(*argv, "--overwrite"), "not")
    kept.check()
    assert not (work / "new-fields.nc").exists(), "refused before measuring"


def test_plot_replaces_its_own_figure_with_overwrite(work):
    out = work / "maps.png"
    assert cli("plot", work / "fields.nc", "--out", out).status == 0
    first = out.read_bytes()
    assert first.startswith(b"\x89PNG")
    assert cli("plot", work / "fields.nc", "--out", out, "--vars", "phi", "--overwrite").status == 0
    assert out.read_bytes() != first and out.read_bytes().startswith(b"\x89PNG")
    assert not list(work.glob("maps.png.*")), "no temporary left"
