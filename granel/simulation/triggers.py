"""The schedule's pieces: a trigger on the step count (in the spirit of HOOMD-blue's) and the progress bar."""

from __future__ import annotations

import sys
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["Periodic", "Progress"]


@dataclass(frozen=True)
class Periodic:
    """A trigger: fires at every step that is a multiple of ``period`` after ``phase``."""

    period: int
    phase: int = 0

    def __post_init__(self):
        if self.period < 1:
            raise InputError(f"trigger period must be at least one step, got {self.period}")

    def __call__(self, step: int) -> bool:
        return step >= self.phase and (step - self.phase) % self.period == 0

    def next(self, step: int) -> int:
        """The first step after ``step`` at which it fires."""
        if step < self.phase:
            return self.phase
        return self.phase + ((step - self.phase) // self.period + 1) * self.period


class Progress:
    """A progress bar in tau on stderr, or nothing (``enabled`` False); never fails on an overrun."""

    def __init__(self, enabled: bool, total: float, desc: str, initial: float = 0.0):
        self.bar = None
        self.total = max(float(total), 1e-9)
        self._timed = False  # the rate (and the ETA) is timed from the first update on
        if enabled:
            from tqdm.auto import tqdm  # noqa: PLC0415

            self.bar = tqdm(total=self.total, initial=min(initial, self.total), unit="tau", desc=desc,
                            file=sys.stderr, dynamic_ncols=True,
                            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} tau [{elapsed}<{remaining}{postfix}]")
            self.bar.set_postfix_str("starting (a first run after an install compiles its kernels first)")

    def advance_to(self, t: float, postfix: str = ""):
        if self.bar is not None:
            t = min(float(t), self.total)
            if not self._timed:
                # the first chunk holds the start-up (a cold numba cache: tens of seconds of compiling), which
                # would make the ETA hours: the rate is timed from here on
                self._timed = True
                self.bar.reset(total=self.total)
                self.bar.initial = self.bar.n = t
                self.bar.refresh()
            else:
                self.bar.update(max(0.0, t - self.bar.n))
            self.bar.set_postfix_str(postfix)

    def close(self):
        if self.bar is not None:
            self.bar.close()
