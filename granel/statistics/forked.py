"""A map over forked worker processes, for bootstrap statistics costly enough to share the cores.

The fluidity tests fit the nonlocal model once per bootstrap resample (hundreds of fits a flow at the
study's size), each fit a Python loop around small solves that holds the GIL, so threads do not overlap
them; forked processes do, and share the parent's arrays (the flow's rows) without copying them. Each
item's result is the function's alone, so the results are those of a plain map for any number of workers.
Where the platform cannot fork, or one worker is asked for, it is a plain map.
"""

from __future__ import annotations

import multiprocessing
import os
from typing import Callable, Sequence

__all__ = ["map_forked"]

_FUNCTION: Callable | None = None  # the function the forked workers call (set before the fork)


def _call(item):
    return _FUNCTION(item)


def map_forked(function: Callable, items: Sequence, workers: int) -> list:
    """``[function(item) for item in items]``, on ``workers`` forked processes where the platform forks and
    ``workers`` > 1 (the items in chunks, the results in order)."""
    global _FUNCTION
    items = list(items)
    if workers <= 1 or len(items) < 2 * workers or "fork" not in multiprocessing.get_all_start_methods() \
            or _FUNCTION is not None:  # a nested call (a statistic that maps again) runs in its own worker
        return [function(item) for item in items]
    _FUNCTION = function
    try:
        with multiprocessing.get_context("fork").Pool(min(workers, os.cpu_count() or workers)) as pool:
            return pool.map(_call, items, chunksize=max(1, len(items) // (4 * workers)))
    finally:
        _FUNCTION = None
