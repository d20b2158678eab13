"""Checking a run file frame by frame, and salvaging the frames of a damaged one.

:func:`check_run` reads every frame of a run (every chunk's checksum is
verified on the way, see docs/runfile.md) and reports which frames can be
read and what is wrong with the others; :func:`salvage_run` copies the
frames that can be read into a new run file. ``granel check RUN.h5
[--salvage NEW.h5]`` is the command for both.
"""

from __future__ import annotations

import os
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from ..errors import OutputExistsError, RunFileError
from .hdf5_safety import check_length
from .publish import refuse_inputs_as_outputs
from .runfile import RunWriter, load
from .runfile.index import ranges_text

__all__ = ["RunCheck", "check_run", "salvage_run"]


@dataclass
class RunCheck:
    """What :func:`check_run` found.

    Attributes
    ----------
    path : the run file.
    readable : numbers of the frames that read back intact (in the numbering
        of the intact index, ``granel.load(path, damaged='skip')``).
    unreadable : ``(frame, reason)`` for frames whose data cannot be read.
    index_damage : damaged index rows (frames that cannot even be located).
    truncated : a sentence if the file is shorter than HDF5 says, else None.
    complete : whether its writer finished it (``Run.complete``; None: not recorded).
    """

    path: str
    readable: list[int] = field(default_factory=list)
    unreadable: list[tuple[int, str]] = field(default_factory=list)
    index_damage: tuple[str, ...] = ()
    truncated: str | None = None
    complete: bool | None = None

    @property
    def intact(self) -> bool:
        return not (self.unreadable or self.index_damage or self.truncated)

    def __str__(self) -> str:
        n = len(self.readable) + len(self.unreadable)
        unfinished = ("\n  not finished: its writer was interrupted, stopped by an error, or is still writing "
                      "(the frames it holds are whole; more were to follow)") if self.complete is False else ""
        if self.intact:
            return f"{self.path}: intact, {n} frames, all readable{unfinished}"
        lines = [f"{self.path}: damaged" + unfinished]
        if self.truncated:
            lines.append(f"  file: {self.truncated}")
        for problem in self.index_damage:
            lines.append(f"  index: {problem} (those frames cannot be located)")
        for k, why in self.unreadable[:10]:
            lines.append(f"  frame {k}: {why}")
        if len(self.unreadable) > 10:
            lines.append(f"  ... and {len(self.unreadable) - 10} more unreadable frames")
        lines.append(f"  readable: {len(self.readable)} of {n} located frames ({ranges_text(self.readable)})")
        return "\n".join(lines)


def check_run(path, progress: bool = False) -> RunCheck:
    """Read every frame of the run file ``path`` and report what can be read.

    Raises RunFileError only when nothing can be read (no run header).
    """
    path = str(path)
    report = RunCheck(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the damage is reported below instead
        run = load(path, damaged="skip")
    with run:
        report.truncated = check_length(path)
        report.index_damage = run.damage
        report.complete = run.complete
        for k in tqdm(range(len(run)), unit="frame", desc="check", disable=not progress, file=sys.stderr):
            try:
                run[k]
            except RunFileError as exc:
                report.unreadable.append((k, getattr(exc, "reason", str(exc))))
            else:
                report.readable.append(k)
    return report


def salvage_run(path, out, overwrite: bool = False, progress: bool = False) -> RunCheck:
    """Copy the readable frames of the run file ``path`` into a new run file ``out``.

    The new run keeps the metadata, scenario and precision, and records in
    its metadata (``salvaged_from``) where it came from and what was left
    out. Returns the check of ``path``.
    """
    refuse_inputs_as_outputs({"--salvage": out}, {"the run file": path})
    if os.path.exists(out) and not overwrite:  # before reading every frame
        raise OutputExistsError(f"{out} exists; choose another --salvage or pass --overwrite")
    report = check_run(path, progress=progress)
    if not report.readable:
        raise RunFileError(f"{path}: no frame can be read, so there is nothing to salvage")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run = load(path, damaged="skip")
    with run:
        metadata = run.metadata
        metadata["salvaged_from"] = {
            "path": str(Path(path).resolve()),
            "run_id": run.run_id,
            "frames_kept": len(report.readable),
            "problems": [report.truncated] * bool(report.truncated) + list(report.index_damage)
            + [f"frame {k}: {why}" for k, why in report.unreadable],
        }
        with RunWriter(out, metadata=metadata, scenario_toml=run.scenario_toml, precision=run.precision,
                       overwrite=overwrite, staged=True) as writer:
            for k in report.readable:
                writer.append(run[k])
    return report
