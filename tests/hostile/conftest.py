"""The hostile-input suite: every case runs in a forked child with a time limit, its input files are
checked byte for byte afterwards, and no traceback may reach the user.

* :func:`isolated` runs a function in a forked child (granel and its compiled kernels are inherited,
  so a case costs milliseconds) and kills it at the time limit: a hang fails the case instead of
  hanging the suite, also when it is in C code that no signal handler could interrupt.
* :func:`cli` runs ``granel ARGS`` that way; :func:`assert_refused` checks the outcome of a
  refused command: exit status 2, one line on stderr starting ``granel: error:``, no traceback.
* :class:`Unchanged` records the SHA-256 of files and checks them afterwards.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import granel
from granel.errors import GranelError

#: seconds any one case may take
CASE_TIME_LIMIT = 60.0


@dataclass
class Outcome:
    status: int | None  # exit status (None: killed at the time limit)
    stdout: str
    stderr: str
    value: object = None  # what the function returned (JSON), or {"raised": ...}
    seconds: float = 0.0

    @property
    def hung(self) -> bool:
        return self.status is None


def isolated(fn, *args, timeout: float = CASE_TIME_LIMIT) -> Outcome:
    """Run ``fn(*args)`` in a forked child; its return value (or the exception it raised) comes back."""
    scratch = Path(tempfile.mkdtemp(prefix="granel-hostile-"))
    out_path, err_path, value_path = scratch / "out", scratch / "err", scratch / "value.json"
    sys.stdout.flush()
    sys.stderr.flush()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child
        code = 0
        try:
            with open(out_path, "w") as out, open(err_path, "w") as err:
                os.dup2(out.fileno(), 1)
                os.dup2(err.fileno(), 2)
                sys.stdout, sys.stderr = os.fdopen(1, "w", closefd=False), os.fdopen(2, "w", closefd=False)
                try:
                    value = fn(*args)
                    if isinstance(value, int) and not isinstance(value, bool):
                        code = value
                except SystemExit as exc:
                    value, code = None, int(exc.code or 0)
                except BaseException as exc:  # noqa: BLE001 - reported to the parent
                    value = {"raised": type(exc).__name__, "message": str(exc),
                             "granel": isinstance(exc, GranelError), "traceback": traceback.format_exc()}
                    code = 99
                with open(value_path, "w") as f:
                    json.dump(value, f, default=str)
                sys.stdout.flush()
                sys.stderr.flush()
        finally:
            os._exit(code)
    deadline = t0 + timeout
    status = None
    while time.monotonic() < deadline:
        done, raw = os.waitpid(pid, os.WNOHANG)
        if done:
            status = os.waitstatus_to_exitcode(raw)
            break
        time.sleep(0.005)
    if status is None:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    seconds = time.monotonic() - t0
    value = json.loads(value_path.read_text()) if value_path.exists() else None
    outcome = Outcome(status, out_path.read_text(), err_path.read_text(), value, seconds)
    shutil.rmtree(scratch, ignore_errors=True)
    return outcome


def cli(*argv, timeout: float = CASE_TIME_LIMIT) -> Outcome:
    """``granel ARGV`` in a forked child (quiet: no progress bars where the command has them)."""
    from granel.cli import main

    return isolated(main, [str(a) for a in argv], timeout=timeout)


def assert_no_traceback(outcome: Outcome) -> None:
    assert not outcome.hung, f"hung (killed after {outcome.seconds:.0f} s)"
    for text in (outcome.stderr, outcome.stdout):
        assert "Traceback" not in text, text
        assert "internal error" not in text, text
    if isinstance(outcome.value, dict) and "traceback" in outcome.value:
        assert outcome.value["granel"], outcome.value["traceback"]


def assert_refused(outcome: Outcome, *words: str) -> str:
    """The command failed cleanly: status 2, one ``granel: error:`` line naming ``words``."""
    assert_no_traceback(outcome)
    assert outcome.status == 2, (outcome.status, outcome.stderr, outcome.stdout)
    lines = [line for line in outcome.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("granel: error: "), outcome.stderr
    for word in words:
        assert word.lower() in lines[0].lower(), (word, lines[0])
    return lines[0]


def assert_api_refused(outcome: Outcome, kind: type = GranelError, *words: str) -> str:
    """The function raised a granel error of ``kind`` whose message names ``words``."""
    assert_no_traceback(outcome)
    value = outcome.value
    assert isinstance(value, dict) and "raised" in value, f"did not raise: returned {value!r}"
    assert value["granel"], value["traceback"]
    assert value["raised"] in {c.__name__ for c in _subclasses(kind)}, value
    for word in words:
        assert word.lower() in value["message"].lower(), (word, value["message"])
    return value["message"]


def _subclasses(kind):
    out = {kind}
    for sub in kind.__subclasses__():
        out |= _subclasses(sub)
    return out


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class Unchanged:
    """Records files' SHA-256 now; :meth:`check` asserts they are byte-identical (and still there)."""

    def __init__(self, *paths):
        self.hashes = {Path(p): sha256(p) for p in paths}

    def check(self):
        for path, digest in self.hashes.items():
            assert path.exists(), f"{path} was deleted"
            assert sha256(path) == digest, f"{path} was changed"


def leftovers(folder, before: set) -> set:
    """Files in ``folder`` that were not there before (temporaries a case left)."""
    return {p.name for p in Path(folder).iterdir()} - before


# ---------------------------------------------------------------------------
# Shared inputs: the bundled run, its fields, and a run that is not the same one
# ---------------------------------------------------------------------------


@pytest.fixture(scope="session")
def assets(tmp_path_factory):
    """The bundled example run, its fields (window 1 and window 3), and a foreign run whose frame
    times are the example's (a subset of its particles), with fields measured from it."""
    from granel.cli import main
    from granel.files.runfile import RunWriter

    folder = tmp_path_factory.mktemp("hostile-assets")
    run = folder / "run.h5"
    assert main(["example", str(run)]) == 0
    fields = folder / "fields.nc"
    assert main(["measure", str(run), "--out", str(fields), "-q"]) == 0  # also compiles the kernels once
    windowed = folder / "fields-w3.nc"
    assert main(["measure", str(run), "--out", str(windowed), "--window", "3", "--window-stride", "1", "-q"]) == 0
    foreign = folder / "foreign.h5"
    with granel.load(run) as source, RunWriter(foreign, metadata=source.metadata, scenario_toml=source.scenario_toml,
                                               precision=source.precision) as writer:
        for frame in source:
            keep = np.arange(len(frame)) % 7 != 0
            writer.append(_subset(frame, keep))
    foreign_fields = folder / "foreign-fields.nc"
    assert main(["measure", str(foreign), "--out", str(foreign_fields), "-q"]) == 0
    return {"folder": folder, "run": run, "fields": fields, "windowed": windowed, "foreign": foreign,
            "foreign_fields": foreign_fields}


def _subset(frame, keep):
    """The frame with only the particles ``keep`` (and the contacts among them and with walls)."""
    rows = np.flatnonzero(keep)
    new_row = np.full(len(frame), -1)
    new_row[rows] = np.arange(len(rows))
    c = frame.contacts
    ok = keep[c.i] & ((c.j < 0) | keep[np.maximum(c.j, 0)])
    j = np.where(c.j[ok] < 0, -1, new_row[np.maximum(c.j[ok], 0)])
    contacts = granel.Contacts(new_row[c.i[ok]], j, c.point[ok], c.force[ok])
    return granel.Frame(frame.time, frame.ids[rows], frame.x[rows], frame.v[rows], frame.omega[rows],
                        frame.radius[rows], frame.mass[rows], frame.box, contacts)


@pytest.fixture
def work(tmp_path, assets):
    """A fresh folder with copies of the shared inputs (cases may damage their copies)."""
    for name in ("run", "fields", "windowed", "foreign", "foreign_fields"):
        shutil.copy(assets[name], tmp_path / assets[name].name)
    return tmp_path
