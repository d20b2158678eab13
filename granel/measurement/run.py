"""Orchestration: measure the frames of a run, with time windows, in one process, in worker
processes or on a Dask cluster.

source (run file) -> a :class:`~granel.measurement.fields.Measurement` (per frame: every element size
from one pass) -> time windows -> fields. :func:`measure_windows` is the one loop; its faces,
:meth:`Measurement.stream` and :func:`~granel.measurement.fields.measure_run` (one element size), are in
:mod:`granel.measurement.fields`, which this module never imports: a measurement is anything with
``compute(frame)``, ``threads`` and ``with_threads``.
"""

from __future__ import annotations

import sys
import threading
import warnings
from collections import deque
from typing import Iterator, Sequence

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from .averaging import time_average
from .threads import available_cores

from ..errors import InputError, RunFileError

__all__ = ["parse_frames", "measure_windows", "window_groups", "capped_workers", "run_identity"]


def capped_workers(workers: int, n_windows: int, option: str = "workers") -> int:
    """How many worker processes measure ``n_windows`` windows when ``workers`` are asked for.

    Parameters
    ----------
    workers : int
        The processes asked for (a whole number >= 1).
    n_windows : int
        The windows to measure: no more processes than windows are started.
    option : str
        The name the warning gives the setting (``--workers`` on the command line).

    Returns
    -------
    int
        At most the cores this process may use (:func:`~granel.measurement.threads.available_cores`),
        with a warning when more were asked for (each process is a Python interpreter holding a window's
        frames, and more processes than cores measure no faster), and at most ``n_windows``.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f"{option} must be a whole number >= 1, got {workers!r}")
    cores = available_cores()
    if workers > cores:
        warnings.warn(f"{option} {int(workers)} is more than the {cores} cores this process may use: measuring in "
                      f"{min(cores, max(1, n_windows))} worker processes (more than one per core measure no faster, "
                      "and each holds a window's frames)", RuntimeWarning, stacklevel=2)
    return int(max(1, min(workers, cores, n_windows)))


def parse_frames(spec: str | None, n_frames: int) -> np.ndarray:
    """Frame indices from a selection string.

    ``None`` or ``":"``: every frame; ``"START:STOP[:STEP]"``: a Python
    slice (negative indices count from the end); ``"3,7,9"``: a list.
    """
    if spec is None or spec.strip() in ("", ":"):
        return np.arange(n_frames)
    spec = spec.strip()
    try:
        if ":" in spec:
            parts = [int(p) if p.strip() else None for p in spec.split(":")]
            if len(parts) > 3:
                raise InputError
            return np.arange(n_frames)[slice(*parts)]
        idx = np.array([int(p) for p in spec.split(",")], dtype=np.int64)
    except ValueError:
        raise InputError(f"frames {spec!r}: expected START:STOP[:STEP] or a comma-separated list of frame indices") from None
    bad = (idx < -n_frames) | (idx >= n_frames)
    if np.any(bad):
        raise InputError(f"frames {spec!r}: index {int(idx[bad][0])} is outside the run's {n_frames} frames")
    return np.mod(idx, n_frames)


def window_groups(indices: Sequence[int], window: int, stride: int | None = None) -> list[list[int]]:
    """Consecutive groups of ``window`` selected frames, starting every ``stride`` (default: ``window``).

    An incomplete last group is dropped, so every average uses exactly
    ``window`` frames.
    """
    if window < 1:
        raise InputError(f"window must be at least 1, got {window}")
    stride = window if stride is None else stride
    if stride < 1:
        raise InputError(f"window stride must be at least 1, got {stride}")
    indices = list(indices)
    return [indices[s : s + window] for s in range(0, len(indices) - window + 1, stride)]


def measure_windows(measurement, run, groups, *, progress: bool = False, workers: int = 1,
                    scheduler=None, security=None) -> Iterator[tuple[xr.Dataset, ...]]:
    """Measure each window of frames of ``run`` (``groups``: lists of frame indices, as
    :func:`window_groups` makes them) with ``measurement`` (a
    :class:`~granel.measurement.fields.Measurement`), yielding per window one Dataset per element
    size, averaged over the window's frames (:func:`granel.measurement.time_average`) where it holds
    several.

    Parameters
    ----------
    workers : measure windows in this many processes (each opens the run file itself: ``run`` must be a
        :class:`granel.files.runfile.Run`); the results, in order, are bitwise those of one process, and each
        worker holds one window's frames at a time. ``measurement.threads`` (None) then defaults to the
        cores shared out among them. At most one process per available core and per window is started
        (:func:`capped_workers`, with a warning past the cores).
    scheduler : measure windows on a Dask cluster instead: the address of its scheduler
        (``tcp://host:8786``) or a ``distributed.Client``. Every worker opens the run file by its path
        (a file system they share); the results are yielded in order, bitwise those of one process.
        Each task measures with ``measurement.threads`` threads (None: 1, as a Dask worker runs as many
        tasks at once as it has threads). Each worker checks that the file it opens is the client's run
        (its ``run_id`` and index digest) before measuring. Dask moves tasks and results as pickles: a
        scheduler (or a worker) can run code on the client, so connect only to a cluster you trust, over
        ``tls://`` where the network is shared.
    security : a ``distributed.Security`` with the client's TLS credentials, for a ``tls://`` scheduler
        (None: dask's configuration, ``distributed.comm.tls``).
    """
    groups = [list(g) for g in groups]
    if not groups:
        return
    window = max(len(g) for g in groups)
    if scheduler is not None:
        if workers > 1:
            raise InputError("measure on a Dask cluster (scheduler) or in local worker processes (workers), not both")
        if measurement.threads is None:
            measurement = measurement.with_threads(1)
        yield from _measure_on_dask(run, measurement, groups, scheduler, progress, window, security)
        return
    if workers > 1:
        workers = capped_workers(workers, len(groups))
    if workers > 1:
        if measurement.threads is None:
            measurement = measurement.with_threads(max(1, available_cores() // workers))
        yield from _measure_in_workers(run, measurement, groups, workers, progress, window)
        return
    needed = sorted({k for g in groups for k in g})
    cache: dict = {}  # frame index -> its fields, for frames the next window shares
    bar = tqdm(total=len(needed), unit="frame", desc="measure", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    try:
        for g, group in enumerate(groups):
            measured = []
            for k in group:
                if k not in cache:
                    frame = run[k]
                    cache[k] = measurement.compute(frame)
                    bar.update(1)
                    bar.set_postfix_str(f"t = {frame.time:.2f} tau, {len(frame)} particles")
                measured.append(cache[k])
            keep = set(groups[g + 1]) if g + 1 < len(groups) else set()
            cache = {k: ds for k, ds in cache.items() if k in keep}
            yield _averaged(measured)
    finally:
        bar.close()


def _averaged(measured: list[tuple[xr.Dataset, ...]]) -> tuple[xr.Dataset, ...]:
    """One window's fields, per element size: the frame's own, or the time average of its frames'."""
    if len(measured) == 1:
        return measured[0]
    return tuple(time_average([m[k] for m in measured]) for k in range(len(measured[0])))


def _measure_in_workers(run, measurement, groups, workers, progress, window):
    """Windows measured by a pool of ``workers`` processes, yielded in order; at most two windows per
    worker are in flight, so memory stays a few windows' frames per worker."""
    import multiprocessing  # noqa: PLC0415
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

    path = getattr(run, "path", None)
    if path is None:
        raise InputError("measuring in several workers needs a run file (each worker opens it); got frames in memory")
    if not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be a whole number >= 1, got {workers!r}")
    bar = tqdm(total=len(groups), unit="window" if window > 1 else "frame", desc=f"measure ({workers} workers)",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    context = multiprocessing.get_context("spawn")  # no HDF5 handle or thread state crosses a fork
    try:
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_open,
                                 initargs=(path, run_identity(run))) as pool:
            yield from _in_order(lambda group: pool.submit(_worker_measure, group, measurement), groups,
                                 2 * workers, bar, deque())
    finally:
        bar.close()


def _in_order(submit, groups, in_flight: int, bar, pending):
    """``submit(group)`` for each window (a future), at most ``in_flight`` pending at once (in
    ``pending``, a deque the caller may cancel), and the results yielded in the windows' order."""
    todo = iter(groups)
    for group in todo:
        pending.append(submit(group))
        if len(pending) >= in_flight:
            break
    while pending:
        fields = pending[0].result()
        pending.popleft()
        group = next(todo, None)
        if group is not None:
            pending.append(submit(group))
        bar.update(1)
        bar.set_postfix_str(f"t = {fields[0].attrs.get('time', float('nan')):.2f} tau")
        yield fields


def _measure_on_dask(run, measurement, groups, scheduler, progress, window, security=None):
    """Windows measured as tasks on a Dask cluster, yielded in order; at most two tasks per worker
    thread are in flight."""
    from pathlib import Path  # noqa: PLC0415

    try:
        import distributed  # noqa: PLC0415
    except ImportError:
        raise InputError("measuring on a Dask cluster needs the distributed package: pip install 'granel[dask]' "
                         "(or pip install distributed)") from None
    path = getattr(run, "path", None)
    if path is None:
        raise InputError("measuring on a Dask cluster needs a run file (each worker opens it); got frames in memory")
    path = str(Path(path).resolve())
    expected = run_identity(run)
    own_client = not isinstance(scheduler, distributed.Client)
    if own_client:
        client = _dask_client(distributed, scheduler, security)
    else:
        client = scheduler
    bar = tqdm(total=len(groups), unit="window" if window > 1 else "frame", desc="measure (dask)",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    pending: deque = deque()
    try:
        info = client.scheduler_info()
        workers = info.get("workers", {})
        if not workers:
            raise InputError(f"the Dask scheduler at {info.get('address', scheduler)} has no workers: start some "
                             "(dask worker ADDRESS) before measuring")
        threads = sum(w.get("nthreads", 1) for w in workers.values()) or 1
        try:
            yield from _in_order(lambda group: client.submit(_dask_measure, path, group, measurement, expected,
                                                             pure=False), groups, 2 * threads, bar, pending)
        except OSError as exc:
            raise InputError(f"a Dask worker could not read {path} ({exc}); every worker must see the run file "
                             "at that path (a shared file system)") from None
    finally:
        bar.close()
        if pending:  # abandoned (an error, or the caller stopped early): no work left behind
            client.cancel(list(pending))
        if own_client:
            client.close()


_DASK_RUNS: dict = {}  # path -> (the file's identity, its open run), in each Dask worker process
_DASK_LOCK = threading.Lock()


def _dask_client(distributed, scheduler: str, security):
    """A client of the scheduler at ``scheduler``; a ``tls://`` address with ``security`` (a
    ``distributed.Security``, or the certificates of dask's own configuration)."""
    tls = str(scheduler).startswith("tls://")
    if security is None and tls:
        configured = distributed.Security()  # dask's configuration (distributed.comm.tls), if any
        if not (configured.tls_ca_file or configured.tls_client_cert):
            raise InputError(f"the scheduler {scheduler} speaks TLS: give the client's credentials (--tls-ca-file, "
                             "--tls-cert, --tls-key) or set them in dask's configuration (distributed.comm.tls)")
    if security is not None and not tls:
        raise InputError(f"TLS credentials were given but the scheduler address {scheduler} is not tls://; give its "
                         "tls:// address")
    try:
        return distributed.Client(scheduler, timeout="10s", **({"security": security} if security else {}))
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}. Start one (dask scheduler; "
                         "dask worker ADDRESS on each machine) and give its address, tcp://host:8786 or "
                         "tls://host:8786") from None


def run_identity(run) -> dict:
    """What a worker checks the run file it opens against: the run's ``run_id`` and the digest of its
    index rows (each frame's time, counts and box)."""
    return {"run_id": getattr(run, "run_id", None), "index": run.index_digest()}


def _open_checked(path: str, expected: dict):
    """The run file at ``path``, opened by a worker, refused unless it is the client's run."""
    import socket  # noqa: PLC0415

    from ..files.runfile import load  # noqa: PLC0415

    run = load(path)
    found = run_identity(run)
    if found != expected:
        run.close()
        what = (f"run_id {found['run_id']}, not the client's {expected['run_id']}" if found["run_id"] != expected["run_id"]
                else "the same run_id but other frames (times, counts or boxes)")
        raise RunFileError(f"the worker on {socket.gethostname()} opened {path} and found another run ({what}): every "
                           "worker must see the client's run file at that path (a shared file system); nothing was "
                           "measured from it")
    return run


def _dask_measure(path, group, measurement, expected):
    """One window on a Dask worker: the run file is opened once per worker process (again if the file
    at that path was replaced) and checked against the client's (:func:`run_identity`); its frames are
    read under a lock (a worker's threads share the file), then measured."""
    import os  # noqa: PLC0415

    with _DASK_LOCK:
        st = os.stat(path)
        identity = (st.st_ino, st.st_mtime_ns, st.st_size)
        known = _DASK_RUNS.get(path)
        if known is None or known[0] != identity:
            if known is not None:
                known[1].close()
            known = _DASK_RUNS[path] = (identity, _open_checked(path, expected))
        frames = [known[1][k] for k in group]
    return _measure_window(frames, measurement)


def _measure_window(frames, measurement):
    """One window of frames measured (and averaged when it holds more than one), in a worker."""
    return _averaged([measurement.compute(frame) for frame in frames])


_WORKER_RUN = None


def _worker_open(path, expected):
    global _WORKER_RUN  # noqa: PLW0603 - one open run file per worker process
    _WORKER_RUN = _open_checked(path, expected)


def _worker_measure(group, measurement):
    return _measure_window([_WORKER_RUN[k] for k in group], measurement)
