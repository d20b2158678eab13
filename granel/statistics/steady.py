"""Steady flow, detected from the run rather than assumed.

A drainage is steady while its discharge rate is constant: the rate over a
sliding window of frames stays within a stated relative tolerance of its mean
over the steady interval. :func:`discharge` turns a run's particle counts into
the discharge rate; :func:`steady_window` finds the longest interval over
which a rate series is constant within the tolerance. A pushing flow has no
discharge; its steadiness is judged the same way on the mean particle speed
(:func:`mean_speed`), which is constant once the pusher has set the packing
in motion. A flow protocol names its series as a :class:`SteadySignal` (:data:`DISCHARGE`,
:data:`MEAN_SPEED`): called on a run, it gives the series; it says whether the series is cumulative and
what it measures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError

__all__ = ["SteadyWindow", "SteadySignal", "DISCHARGE", "MEAN_SPEED", "discharge", "mean_speed", "steady_window",
           "REST_SPEED", "last_share", "at_rest"]

#: d/tau: a flow whose mean speed over its last tenth is below this has stopped (a packing at rest, whose
#: "steady" speed is noise)
REST_SPEED = 0.01


@dataclass(frozen=True)
class SteadyWindow:
    """An interval of steady flow: frames ``start`` to ``stop`` (exclusive), times ``t_start`` to
    ``t_stop`` (tau), the mean rate over it and the largest relative deviation of the windowed rate
    from that mean (at most ``tolerance``)."""

    start: int
    stop: int
    t_start: float
    t_stop: float
    mean_rate: float
    max_deviation: float
    tolerance: float
    #: frames the rate was averaged over (None: not recorded, in numbers written before granel kept it)
    window: int | None = None

    @property
    def n_frames(self) -> int:
        return self.stop - self.start

    def __str__(self):
        return (f"steady from t = {self.t_start:.2f} to {self.t_stop:.2f} tau ({self.n_frames} frames): rate "
                f"{self.mean_rate:.4g}, within {self.max_deviation:.1%} (tolerance {self.tolerance:.0%}, "
                f"windows of {self.window} frames)")


def discharge(run) -> tuple[np.ndarray, np.ndarray]:
    """(times, particles gone since the first frame) of a run (a :class:`granel.Run` or a sequence of Frames)."""
    times = np.asarray(run.times, dtype=np.float64)
    if hasattr(run, "particle_counts"):  # a run file: from its index, without reading the frames
        counts = np.asarray(run.particle_counts, dtype=np.float64)
    else:
        counts = np.array([len(frame) for frame in run], dtype=np.float64)
    return times, counts[0] - counts if len(counts) else counts


def mean_speed(run) -> tuple[np.ndarray, np.ndarray]:
    """(times, mean particle speed in d/tau) of a run, one frame at a time."""
    times, speeds = [], []
    for frame in run:
        times.append(frame.time)
        speeds.append(float(np.linalg.norm(frame.v, axis=1).mean()) if len(frame) else np.nan)
    return np.asarray(times), np.asarray(speeds)


@dataclass(frozen=True)
class SteadySignal:
    """The series that tells a flow's steady state: ``series(run)`` gives (times, values); ``cumulative``
    says whether the values accumulate (particles discharged: their rate must be steady) or are the rate
    themselves (a mean speed); ``quantity`` is what they measure, with units."""

    name: str
    series: Callable
    cumulative: bool
    quantity: str

    def __call__(self, run) -> tuple[np.ndarray, np.ndarray]:
        """(times, values) of ``run`` (a :class:`granel.Run` or a sequence of Frames)."""
        return self.series(run)


#: a drain's signal: the particles discharged since the first frame, a cumulative count
DISCHARGE = SteadySignal("discharge", discharge, True, "particles discharged")
#: a flow without discharge: the mean particle speed, steady itself
MEAN_SPEED = SteadySignal("mean_speed", mean_speed, False, "mean particle speed (d/tau)")


def _windowed_rate(times, cumulative, window):
    """Rate of ``cumulative`` over windows of ``window`` frames, at the window's first frame."""
    dt = times[window:] - times[:-window]
    return (cumulative[window:] - cumulative[:-window]) / dt


def steady_window(times, values, *, tolerance: float = 0.1, window: int = 5, cumulative: bool = True,
                  min_frames: int | None = None) -> SteadyWindow | None:
    """The longest interval over which the rate is constant within ``tolerance`` (relative).

    ``values`` is a cumulative quantity (``cumulative=True``: particles discharged; the rate is its
    slope over ``window`` frames) or the rate itself (``cumulative=False``, e.g. a mean speed,
    smoothed over ``window`` frames). Returns None when no interval of at least ``min_frames``
    (default ``2 * window``) frames is steady, or the rate there is zero.
    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if times.shape != values.shape or times.ndim != 1:
        raise InputError("steady_window: times and values must be 1-D arrays of the same length")
    if not 0 < tolerance < 1:
        raise InputError(f"steady_window: tolerance must be in (0, 1), got {tolerance}")
    if window < 1:
        raise InputError(f"steady_window: window must be at least 1 frame, got {window}")
    min_frames = 2 * window if min_frames is None else int(min_frames)
    if len(times) < window + 1:
        return None
    if cumulative:
        rate = _windowed_rate(times, values, window)
    else:
        kernel = np.ones(window) / window
        rate = np.convolve(values, kernel, mode="valid")[:-1] if window > 1 else values[:-1]
    n = len(rate)
    best = None
    for a in range(n):  # the longest run of windows whose rates all lie within the tolerance of their mean
        lo = hi = rate[a]
        for b in range(a, n):
            lo, hi = min(lo, rate[b]), max(hi, rate[b])
            mean = float(np.mean(rate[a : b + 1]))
            if not np.isfinite(mean) or mean == 0 or (hi - mean) > tolerance * abs(mean) or \
                    (mean - lo) > tolerance * abs(mean):
                break
            frames = b - a + 1 + window  # windows a..b span frames a .. b + window
            if best is None or frames > best[1] - best[0]:
                deviation = max(hi - mean, mean - lo) / abs(mean)
                best = (a, b + window + 1, mean, deviation)
    if best is None or best[1] - best[0] < min_frames:
        return None
    start, stop, mean, deviation = best
    stop = min(stop, len(times))
    return SteadyWindow(start, stop, float(times[start]), float(times[stop - 1]), mean, deviation, tolerance, window)


def last_share(times, share: float = 0.1) -> np.ndarray:
    """(n,) True at the frames in the last ``share`` of the span of ``times``."""
    times = np.asarray(times, dtype=np.float64)
    return times >= times[0] + (1.0 - share) * (times[-1] - times[0])


def at_rest(times, speeds, speed: float = REST_SPEED) -> bool:
    """Whether the flow has stopped: the mean of |``speeds``| over the last tenth of ``times`` below
    ``speed`` (d/tau)."""
    speeds = np.asarray(speeds, dtype=np.float64)
    return float(np.nanmean(np.abs(speeds[last_share(times)]))) < speed
