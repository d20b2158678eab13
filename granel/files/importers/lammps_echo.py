"""LAMMPS reads its own script: the commands it executes, as it executes them.

:func:`run_through_lammps` runs the user's input script through the ``lammps`` wheel's ``lmp`` with
``-skiprun`` (every ``run`` and ``minimize`` is skipped, nothing is integrated, no dump is written) and
``-echo screen`` (every command is printed as LAMMPS executes it). The printed stream is LAMMPS's own
reading of the script: variables substituted (those given on the command line with ``-var`` too),
``include`` files read, ``if`` branches taken, ``label``/``jump`` loops unrolled, in the order they ran.
:func:`commands_of_echo` turns it into :class:`~granel.files.importers.lammps_commands.Command` s,
placing each on its line of the script where it is one of the script's own lines.

The script runs in a new empty folder, so nothing it writes (``log``, ``write_data``, ``print ...
file``) lands beside the user's files; a file it reads (``read_data``, ``include``, ``molecule``,
``read_restart``) is copied there from the script's folder when LAMMPS asks for it, and the script is
run again. Bounded: at most :data:`TIMEOUT` seconds (a loop that waits on the simulation never ends
when runs are skipped), :data:`MAX_OUTPUT` bytes printed, :data:`MEMORY` bytes of address space,
:data:`MAX_COPIES` files copied, :data:`MAX_COPY_BYTES` in all. Where it cannot run the script (no
``lammps`` wheel, a missing file or package, a script that turns the echo off, one that runs shell
commands) it says why, and the caller reads the script itself.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from .lammps_commands import Command, has_unquoted_dollar, logical_lines, split_words, strip_comment

__all__ = ["Echo", "run_through_lammps", "commands_of_echo", "TRACKED", "TIMEOUT", "lammps_available"]

#: seconds LAMMPS may take to read the script
TIMEOUT = 60.0
#: bytes of printed output (an endless loop prints without end)
MAX_OUTPUT = 64 << 20
#: bytes of address space for LAMMPS (a script whose variables double each other would take them all)
MEMORY = 4 << 30
#: files LAMMPS asked for that are copied into its folder, and their bytes in all
MAX_COPIES = 32
MAX_COPY_BYTES = 2 << 30

#: the commands whose executed form granel reads
TRACKED = frozenset({"units", "lattice", "region", "fix", "unfix", "compute", "uncompute", "dump", "undump",
                     "timestep", "run", "rerun", "minimize", "pair_style", "clear", "echo", "print", "shell",
                     "boundary", "dump_modify"})

#: the wheel's launcher, under the memory limit (set in the child itself: no preexec_fn, which is unsafe
#: beside threads), inherited by the lmp binary it starts
_LAUNCH = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, ({m}, {m})); "
           "from lammps.executable import lmp; sys.argv[0] = 'lmp'; sys.exit(lmp())")
_CANNOT_OPEN = re.compile(r"Cannot open (?:input script|[\w /-]*?file) (\S+?)(?::| \(|$)")
_LATTICE = re.compile(r"^Lattice spacing in x,y,z = (\S+) (\S+) (\S+)")


@dataclass
class Echo:
    """LAMMPS's reading of a script: the executed commands (None where it could not run the script),
    why not, and the files it was given from the script's folder."""

    commands: list[Command] | None
    reason: str | None = None
    copied: list[str] = field(default_factory=list)
    seconds: float = 0.0


def lammps_available() -> bool:
    """Whether the ``lammps`` wheel (the ``lammps`` extra) is installed."""
    return importlib.util.find_spec("lammps") is not None


def _run_once(script: Path, folder: Path, variables: dict[str, str], timeout: float) -> tuple[int | None, str]:
    """LAMMPS's exit status (None: stopped by granel) and printed output, at most MAX_OUTPUT bytes."""
    args = [sys.executable, "-c", _LAUNCH.format(m=MEMORY), "-in", str(script), "-skiprun", "-echo", "screen", "-log", "none",
            "-nocite"]
    for name, value in variables.items():
        args += ["-var", name, *split_words(str(value))]
    out_path = folder / ".granel-echo.txt"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(out_path, "wb") as out:
        # a session of its own: the wheel's launcher starts the lmp binary as its child, and both must go
        proc = subprocess.Popen(args, cwd=folder, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=env, start_new_session=True)
        try:
            status = _wait(proc, out_path, timeout)
        finally:
            _kill_group(proc)  # whatever happened, nothing of it stays behind
    with open(out_path, "rb") as f:
        text = f.read(MAX_OUTPUT).decode("utf-8", "replace")
    out_path.unlink()
    return status, text


def _wait(proc: subprocess.Popen, out_path: Path, timeout: float) -> int | None:
    """The exit status, or None where LAMMPS ran out of time or printed too much."""
    start = time.monotonic()
    while True:
        try:
            return proc.wait(timeout=0.05)
        except subprocess.TimeoutExpired:
            pass
        if time.monotonic() - start > timeout or out_path.stat().st_size > MAX_OUTPUT:
            return None


def _kill_group(proc: subprocess.Popen) -> None:
    """Stop LAMMPS: the wheel's launcher and the ``lmp`` binary it starts, its whole process group."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _error_of(text: str) -> str | None:
    for line in text.splitlines():
        if line.startswith("ERROR"):
            return line.strip()
    return None


def run_through_lammps(script, variables: dict[str, str] | None = None, *, timeout: float = TIMEOUT,
                       base: Path | None = None) -> Echo:
    """Run ``script`` through LAMMPS with ``-skiprun -echo screen`` in an empty folder (module
    docstring) and read the commands it executed; files it reads are copied from ``base`` (default: the
    script's folder), where a user would have run it."""
    script = Path(script).resolve()
    base = Path(base).resolve() if base is not None else script.parent
    if not lammps_available():
        return Echo(None, "the lammps extra is not installed (pip install granel[lammps])")
    started = time.monotonic()
    copied: list[str] = []
    copied_bytes = 0
    with tempfile.TemporaryDirectory(prefix="granel-lammps-echo-") as tmp:
        folder = Path(tmp)
        while True:
            status, text = _run_once(script, folder, dict(variables or {}), timeout)
            seconds = time.monotonic() - started
            if status is None:
                return Echo(None, f"LAMMPS did not finish reading the script within {timeout:g} s or "
                                  f"{MAX_OUTPUT >> 20} MB of output (a loop that waits on the simulation never ends "
                                  "when runs are skipped)", copied, seconds)
            error = _error_of(text)
            if error is None and status != 0:
                error = (f"LAMMPS stopped with exit status {status}"
                         + (" (out of the memory granel gives it)" if status in (-6, -9, 134, 137) else ""))
            if error is None:
                commands, reason = commands_of_echo(text, script)
                return Echo(commands, reason, copied, seconds)
            m = _CANNOT_OPEN.search(error)
            wanted = m.group(1) if m else None
            source = None if wanted is None else (Path(wanted) if Path(wanted).is_absolute() else base / wanted)
            target = None if wanted is None or Path(wanted).is_absolute() else folder / wanted
            if source is None or target is None or not source.is_file() or target.exists() \
                    or ".." in Path(wanted).parts:
                last = _last_input_line(text)
                return Echo(None, f"LAMMPS could not run the script here: {error}"
                                  + (f" (at `{last}`)" if last else ""), copied, seconds)
            size = source.stat().st_size
            if len(copied) >= MAX_COPIES or copied_bytes + size > MAX_COPY_BYTES:
                return Echo(None, f"the script reads more than {MAX_COPIES} files or {MAX_COPY_BYTES >> 30} GB "
                                  f"({wanted} would be next)", copied, seconds)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            copied.append(wanted)
            copied_bytes += size


def _last_input_line(text: str) -> str | None:
    for line in text.splitlines():
        if line.startswith("Last input line:"):
            return line.split(":", 1)[1].strip()[:80]
    return None


def commands_of_echo(text: str, script: Path) -> tuple[list[Command] | None, str | None]:
    """The commands LAMMPS executed, from its ``-echo screen`` output ``text``, and why they are not
    the whole script where they are not (None, reason).

    Lines whose first word is one of :data:`TRACKED` are commands (LAMMPS's own messages start with a
    capital or a blank); a line with a ``$`` outside quotes is echoed before its substitution and is
    followed by the substituted one, which is kept. The output of ``print`` is skipped. A command is
    placed on its line of ``script`` where its text is one of the script's lines (or the substituted form
    of one)."""
    try:
        lines_of = {" ".join(t.split()): n for n, t in reversed(logical_lines(Path(script).read_text()))}
    except (OSError, UnicodeDecodeError):
        lines_of = {}
    out: list[Command] = []
    pending_line: int | None = None
    pending_name = None
    skip = 0
    for raw in text.splitlines():
        if skip:
            skip -= 1
            continue
        m = _LATTICE.match(raw)
        if m and out and out[-1].name == "lattice":
            out[-1] = Command(out[-1].line, out[-1].words, (m.group(0),))
            continue
        if not raw or raw[0].isspace() or raw[0].isupper():
            continue
        body = strip_comment(raw).strip()
        if not body:
            continue
        first = body.split(None, 1)[0]
        line = lines_of.get(" ".join(body.split()))
        if has_unquoted_dollar(body):  # echoed before substitution: its substituted form follows
            pending_line, pending_name = line, first
            continue
        if first not in TRACKED:
            pending_line = None
            continue
        if line is None and pending_name == first:
            line = pending_line
        pending_line = pending_name = None
        words = split_words(body)
        if first == "echo" and len(words) > 1 and words[1] in ("none", "log"):
            return None, (f"the script turns LAMMPS's echo to the screen off ({body}, "
                          f"{'line ' + str(line) if line else 'in an included file'}), so the commands after it "
                          "cannot be followed")
        if first == "print":
            skip = 1
            continue
        out.append(Command(line, words))
    return out, None
