"""Bounded work (issue 32, part 4): a killed writer's temporaries do not pile up, and ``--workers`` does
not start a process per frame.

A ``granel measure`` writes ``OUT.<pid>-<token>.part`` and moves it into place when finished. SIGTERM or
SIGHUP remove it before the process dies; a writer killed outright (SIGKILL) leaves it, and the next
writer of the same output removes it, never a live writer's temporary nor a result kept for the user.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.helpers import sigint_as_default
from .conftest import assert_no_traceback, assert_refused, cli

#: seconds to wait for a measurement to start writing its temporary
START_WAIT = 60


def _parts(folder, name="o.nc"):
    """The temporaries beside ``folder / name`` (kept results excluded)."""
    return sorted(p for p in os.listdir(folder) if p.startswith(name + ".") and p.endswith(".part")
                  and not p.endswith(".kept.part"))


def _long_measure(work, out="o.nc"):
    """A real ``granel measure`` subprocess that measures for minutes, once its ``.part`` exists.

    Returns
    -------
    subprocess.Popen
        The running measurement (its temporary is beside ``work / out``).
    """
    frames = ",".join(str(k % 11) for k in range(2200))  # the run's 11 frames, 200 times each: minutes
    cmd = [sys.executable, "-m", "granel.cli", "measure", str(work / "run.h5"), "--out", str(work / out),
           "--cell", "0.5", "8", "0.5", "--frames", frames, "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_as_default)
    deadline = time.monotonic() + START_WAIT
    while time.monotonic() < deadline and proc.poll() is None and not _parts(work, out):
        time.sleep(0.1)
    if proc.poll() is not None or not _parts(work, out):
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"the measurement did not start writing within {START_WAIT} s: {err}")
    return proc


def _next_start(work, out="o.nc"):
    """The next writer of ``work / out``: a measurement of one frame, which must succeed."""
    outcome = cli("measure", work / "run.h5", "--out", work / out, "--frames", "0", "--overwrite", "-q")
    assert_no_traceback(outcome)
    assert outcome.status == 0, outcome.stderr
    return outcome


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_terminated_measurement_removes_its_temporary(work, signum):
    proc = _long_measure(work)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signum, (proc.returncode, err)  # it dies of the signal, as before
    assert "Traceback" not in err, err
    assert not _parts(work), "the temporary of a terminated writer is removed as it dies"
    assert not (work / "o.nc").exists()
    _next_start(work)
    assert not _parts(work) and (work / "o.nc").is_file()


def test_ctrl_c_removes_the_partial_fields(work):
    proc = _long_measure(work)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "granel: interrupted" in err, (proc.returncode, err)
    assert not _parts(work), "Ctrl-C leaves no partial fields beside the output"


def test_a_killed_measurement_s_temporary_goes_at_the_next_start(work):
    proc = _long_measure(work)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    (left,) = _parts(work)  # SIGKILL cannot be handled: the temporary stays ...
    assert left.startswith(f"o.nc.{proc.pid}-")
    _next_start(work)  # ... until the next writer of the same output starts
    assert not _parts(work), f"left: {os.listdir(work)}"
    assert (work / "o.nc").is_file()


def test_the_next_start_leaves_a_live_writer_s_temporary(work):
    first = _long_measure(work)
    try:
        (live,) = _parts(work)
        _next_start(work)  # a second writer of the same output, while the first is measuring
        assert (work / live).exists(), "a live writer's temporary was removed"
        assert first.poll() is None, "the first writer stopped"
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert not _parts(work)


def _dead_pid() -> int:
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return pid


def test_only_a_dead_writer_s_temporaries_of_this_machine_go(work):
    from granel.errors import OutputExistsError
    from granel.files.publish import _host_tag, publish, remove_stale_temporaries, temporary_beside

    out = work / "x.nc"
    out.write_bytes(b"the user's")
    pid = os.fork()
    if pid == 0:  # a writer refused at the move keeps its result, named, and exits
        code = 1
        try:
            tmp = temporary_beside(out)
            tmp.write_bytes(b"a result")
            publish(tmp, out, overwrite=False)
        except OutputExistsError as exc:
            code = 0 if ".kept.part" in str(exc) else 2
        finally:
            os._exit(code)
    assert os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0
    (kept,) = [p for p in os.listdir(work) if p.endswith(".kept.part")]
    dead, here = _dead_pid(), _host_tag()
    stale = work / f"x.nc.{dead}-{here}0123abcd.part"
    elsewhere = work / f"x.nc.{dead}-{'0' if here[0] != '0' else '1'}{here[1:]}0123abcd.part"  # another machine
    live = work / f"x.nc.{os.getppid()}-{here}0123abcd.part"
    other = work / f"x.nc.{dead}-notours.part"
    for path in (stale, elsewhere, live, other):
        path.write_bytes(b"")
    assert remove_stale_temporaries(out) == [stale]
    assert {kept, elsewhere.name, live.name, other.name} <= set(os.listdir(work))
    assert out.read_bytes() == b"the user's"


def test_workers_beyond_the_cores_are_capped_with_a_warning(work):
    from granel.measurement.threads import available_cores

    outcome = cli("measure", work / "run.h5", "--out", work / "w.nc", "--workers", "1000", "-q", timeout=120)
    assert_no_traceback(outcome)
    assert outcome.status == 0, outcome.stderr
    warnings = [line for line in outcome.stderr.splitlines() if line.startswith("granel: warning: --workers")]
    assert len(warnings) == 1, outcome.stderr
    assert f"more than the {available_cores()} cores" in warnings[0]
    assert f"measuring in {min(available_cores(), 11)} worker processes" in warnings[0]


def test_threads_in_all_the_workers_are_capped(work):
    from granel.measurement.threads import available_cores, max_threads

    if available_cores() < 2:
        pytest.skip("two workers need two cores here")
    assert_refused(cli("measure", work / "run.h5", "--out", work / "t.nc", "--workers", "2", "--threads",
                       str(max_threads()), "-q"), "--threads", "--workers")
    assert_refused(cli("measure", work / "run.h5", "--out", work / "t.nc", "--threads", str(max_threads() + 1),
                       "-q"), "threads")
    assert not (work / "t.nc").exists()
