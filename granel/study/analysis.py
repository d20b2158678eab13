"""The reproduction's numbers, from its stored products (runs, fields, tracers, the size study).

Pure computation on data already measured: no simulation, no figure. :func:`analyse` returns one
JSON-able dict, ``numbers.json``, holding every number of the report (each with its interval and what
it was measured on) and the series the figures draw beyond the stored fields (the mean coaxiality
against the window length and the threshold, the steady windows, the times shown).

Choices the study leaves open (docs/reproduce.md):

* **Steady flow** is detected from each run: for a drain the discharge rate (particles leaving per
  tau), for the push the mean particle speed, measured over windows of ``plan.steady_window`` tau and
  constant within ``plan.steady_tolerance`` over the longest interval before the arrest
  (:func:`granel.statistics.steady.steady_window`).
* **Times shown**: the study's (25, 40, 25 tau after the flow starts) where the run's steady window
  reaches them, else the steady frame nearest to them.
* **Inside the packing**: cells with phi > 0.5; in the push, not the cells that overlap the frozen
  layer or the moving block (:func:`without_pusher`).
* **Deforming**: |D0| above the plan's threshold (1/tau) for the coaxiality statistics.
* **Every reading of the coaxiality** (:data:`READINGS`): the angle in 3D and in the x-z plane,
  instantaneous and over windows of 20 snapshots, the window averaging the tensors (then the angle) or
  the snapshots' angles, a new window every snapshot (overlapping) or every 20 (disjoint), each with its
  own interval (:class:`_Windows`: blocks of overlapping windows span at least the window), at every
  threshold of :data:`THRESHOLDS` (``threshold_verdicts``: where each verdict holds). The favoured
  reading (:data:`FAVOURED`, argued in the report) is the x-z plane, tensors averaged, overlapping.
* **The wall test** (:func:`away_from_walls`): the headline numbers again without the elements within
  2.5, 5 or 7.5 d of a side wall, the base or the free surface (:data:`EXCLUSION_RULE`).
* **Failing Lagrangian elements**: tracers whose phi (3-snapshot running mean) falls 0.01 below its
  value at the start; their dilation mu is the largest mu (3-snapshot running mean) before that fall.
  Tracers count while they are inside the packing (:func:`material_tracers`).
"""

from __future__ import annotations

import math
import sys
import warnings
from typing import Sequence

import numpy as np
import xarray as xr

from ..errors import InputError
from .postulates import (INSIDE_PHI, I0_phi_fit, _frames, _over_finite, codirectionality, lode_by_state, mu_inside,
                       phi_I0_fit)
from ..statistics.intervals import Estimate, block_bootstrap, fit_mu_of_I, integrated_autocorrelation_time, mu_of_I
from ..model.flows import flow_protocol
from ..statistics.steady import SteadyWindow, discharge, mean_speed, steady_window
from .plans import FLOW_BY_KEY
from .published import JOP_FORTERRE_POULIQUEN_2006, STUDY

__all__ = ["analyse", "steady_of", "shown_frame", "windowed", "estimate_dict", "coaxiality_readings", "threshold_verdicts",
           "out_of_plane", "free_surface", "boundary_distance", "away_from_walls", "reading_name", "READINGS",
           "FAVOURED", "EXCLUSION_DISTANCES", "EXCLUSION_HEADLINE", "DILATION_DROP", "NEAR_CRITICAL"]

#: |D0| thresholds (1/tau) of the coaxiality's dependence on the threshold
THRESHOLDS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
#: a tracer fails (dilates) once its phi has fallen this far below its value at the start
DILATION_DROP = 0.01
#: cells with |mu - STUDY dilation mu| below this count as near the study's critical value
NEAR_CRITICAL = 0.05


def estimate_dict(e: Estimate) -> dict:
    return {"value": _num(e.value), "low": _num(e.low), "high": _num(e.high), "level": e.level,
            "block_length": e.block_length, "n_independent": _num(e.n_independent)}


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def steady_of(run, protocol: str, plan) -> tuple[SteadyWindow | None, dict]:
    """The steady window of a run of the flow protocol ``protocol`` (drain, push: its steady signal,
    :class:`granel.model.flows.FlowProtocol`) before its arrest (``plan.arrest_time``), and the series it
    was detected on: rates over ``plan.steady_window`` tau constant within ``plan.steady_tolerance``."""
    signal = flow_protocol(protocol)
    times, values = _STEADY_SIGNALS[signal.steady_signal](run)
    cumulative, quantity = signal.steady_cumulative, signal.steady_quantity
    before = times < plan.arrest_time - 1e-9
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    frames = max(1, int(round(plan.steady_window / dt)))
    window = steady_window(times[before], values[before], tolerance=plan.steady_tolerance, window=frames,
                           cumulative=cumulative, min_frames=frames + 4)
    if window is not None:
        window = _after_start_up(window, times, values, cumulative, plan.steady_tolerance, frames)
    return window, {"times": times.tolist(), "values": values.tolist(), "quantity": quantity,
                    "cumulative": cumulative}


#: the series of granel.statistics.steady that a protocol's ``steady_signal`` names
_STEADY_SIGNALS = {"discharge": discharge, "mean_speed": mean_speed}


def _after_start_up(window: SteadyWindow, times, values, cumulative: bool, tolerance: float, frames: int):
    """The steady window without the flow's start-up, which a window-averaged rate can hide: a drain is
    steady only once particles have left; a push once every snapshot's speed, for ``frames`` snapshots
    on, lies within the tolerance of the mean."""
    start = window.start
    if cumulative:
        gone = np.flatnonzero(np.asarray(values) > 0)
        start = max(start, int(gone[0]) if gone.size else window.stop)
    else:
        ok = np.abs(np.asarray(values) - window.mean_rate) <= tolerance * abs(window.mean_rate)
        while start < window.stop and not ok[start : min(start + frames, window.stop)].all():
            start += 1
    if window.stop - start < frames + 4:
        return None
    from dataclasses import replace

    return replace(window, start=start, t_start=float(times[start]))


def shown_frame(times, window: SteadyWindow | None, study_time: float) -> int:
    """The frame shown for a flow: the one nearest the study's time within the steady window."""
    times = np.asarray(times)
    lo, hi = (window.start, window.stop) if window is not None else (0, len(times))
    k = lo + int(np.argmin(np.abs(times[lo:hi] - study_time)))
    return k


def windowed(fields: xr.Dataset, window: int, stride: int = 1) -> xr.Dataset | None:
    """Time averages of ``window`` consecutive records (tensors first), a new one every ``stride``."""
    from ..measurement import time_average

    from ..measurement.run import window_groups

    n = fields.sizes["time"]
    if window > n:
        return None
    if window == 1:
        return fields
    records = [fields.isel(time=k) for k in range(n)]
    for r in records:
        r.attrs["time"] = float(r.time)
    averaged = [time_average([records[k] for k in group]) for group in window_groups(range(n), window, stride)]
    return xr.concat(averaged, dim="time", coords="minimal", compat="override", combine_attrs="drop_conflicts")


def without_pusher(fields: xr.Dataset, frozen_below: float, speed: float, arrest_time: float) -> xr.Dataset:
    """The fields with every element that overlaps the push's frozen layer or its moving block blanked
    (NaN): elements whose bottom lies below frozen_below + speed min(t, arrest_time), the block's top at
    that time. The pusher is a boundary, not the granular material the statistics are about."""
    dz = float(fields.z.values[1] - fields.z.values[0]) if fields.sizes["z"] > 1 else 0.0
    top = frozen_below + speed * np.minimum(fields.time.values, arrest_time)
    keep = (fields.z.values[None, :] - dz / 2) >= top[:, None]
    mask = xr.DataArray(keep, dims=("time", "z"), coords={"time": fields.time, "z": fields.z})
    return fields.where(mask)


def _stack(fields: Sequence[xr.Dataset], name: str, n_t: int) -> np.ndarray:
    """(n_t, cells of all flows) of one variable, each flow's first ``n_t`` records."""
    return np.concatenate([_frames(f[name])[:n_t] for f in fields], axis=1)


def mu_I_fit(flows: Sequence[xr.Dataset], min_phi: float = INSIDE_PHI, n_boot: int = 200, seed: int = 0) -> dict:
    """Fit mu(I) = mu_s + (mu_2 - mu_s)/(I_0/I + 1) to mu against I = gamma_dot d sqrt(rho_s/p) over the
    cells inside the packing of every flow (frames resampled jointly in blocks)."""
    n_t = min(f.sizes["time"] for f in flows)
    inside = _stack(flows, "phi", n_t) > min_phi
    inertial = np.where(inside, _stack(flows, "I0_gamma", n_t), np.nan)
    mu = np.where(inside, _stack(flows, "mu", n_t), np.nan)
    data = np.stack([inertial, mu], axis=-1)
    # block_bootstrap draws the same resamples for the same seed: fit each resample once, for all three
    fits: list = []
    calls = [0, 0, 0]

    def parameter(k):
        def stat(rows):
            j = calls[k]
            calls[k] += 1
            if j == len(fits):
                fits.append(fit_mu_of_I(rows[..., 0], rows[..., 1]))
            return fits[j][k]
        return stat

    estimates = {name: block_bootstrap(data, parameter(k), n_boot=n_boot, seed=seed)
                 for k, name in enumerate(("mu_s", "mu_2", "I_0"))}
    params = tuple(estimates[n].value for n in ("mu_s", "mu_2", "I_0"))
    residual = mu - mu_of_I(inertial, *params)
    ok = np.isfinite(residual) & np.isfinite(inertial) & (inertial > 0)
    edges = np.logspace(-5, 0, 11)
    binned = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = ok & (inertial >= a) & (inertial < b)
        binned.append({"I_low": a, "I_high": b, "n": int(sel.sum()),
                       "rms_residual": _num(np.sqrt(np.mean(residual[sel] ** 2))) if sel.any() else None,
                       "mean_residual": _num(np.mean(residual[sel])) if sel.any() else None})
    return {"parameters": {k: estimate_dict(v) for k, v in estimates.items()},
            "rms_residual": _num(np.sqrt(np.mean(residual[ok] ** 2))) if ok.any() else None,
            "n_cells": int(ok.sum()), "by_I": binned,
            "jop_forterre_pouliquen_2006": {k: v.value for k, v in JOP_FORTERRE_POULIQUEN_2006.items()}}


def material_tracers(history: xr.Dataset, arrest_time: float, frozen_below: float | None = None,
                     min_phi: float = INSIDE_PHI) -> xr.Dataset:
    """Tracer histories restricted to the granular material while it flows: up to the arrest, up to the
    tracer's first sample outside the packing (phi <= ``min_phi``: it has left through the slit or
    reached the free surface), and without the tracers seeded in a push's frozen layer or pusher
    (``z_start < frozen_below``). Excluded samples are NaN; excluded tracers are dropped."""
    if frozen_below is not None:
        history = history.isel(tracer=np.flatnonzero(history.z_start.values >= frozen_below))
    phi = history.phi.values
    outside = ~(phi > min_phi)  # NaN counts as outside
    left = np.cumsum(outside, axis=1) > 0
    keep = ~left & (history.time.values < arrest_time - 1e-9)[None, :]
    mask = xr.DataArray(keep, dims=("tracer", "time"))
    return history.where(mask)


def flow_tracers(flow: dict, arrest_time: float) -> xr.Dataset | None:
    """A flow's tracers restricted to its material (:func:`material_tracers`; a push's frozen layer
    left out), or None where no tracer could be seeded."""
    history = flow.get("tracers")
    if history is None or not history.sizes.get("tracer", 0):
        return None
    return material_tracers(history, arrest_time, (flow.get("pusher") or (None,))[0])


def steady_fields(flow: dict, steady: dict | None, arrest_time: float) -> tuple[xr.Dataset, xr.Dataset] | None:
    """A flow's cells and boxes over its steady window (``steady``: the window's record in
    numbers.json, or None), the push's pusher blanked (:func:`without_pusher`): what every statistic
    of a flowing state, and its figure, uses."""
    if not steady:
        return None
    sel = slice(steady["start"], steady["stop"])
    pair = (flow["cells"].isel(time=sel), flow["boxes"].isel(time=sel))
    if flow.get("pusher") is not None:  # (frozen_below, speed): statistics of the material only
        pair = tuple(without_pusher(ds, *flow["pusher"], arrest_time) for ds in pair)
    return pair


def lagrangian(tracers: dict, arrest_time: float) -> dict:
    """Dilation mu of failing elements, and the spread of the phi-|E| collapse across flows, from
    histories already restricted to the material (:func:`material_tracers`)."""
    peaks, per_flow = [], {}
    curves = {}
    edges = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0])
    for key, history in tracers.items():
        t = history.time.values
        before = t < arrest_time - 1e-9
        smooth = lambda name: history[name].rolling(time=3, center=True, min_periods=1).mean().values[:, before]  # noqa: E731
        phi, mu = smooth("phi"), smooth("mu")  # 3-snapshot running means: a fluctuation is not a fall
        flow_peaks = []
        for e in range(phi.shape[0]):
            ok = np.isfinite(phi[e])
            if ok.sum() < 3 or not np.isfinite(phi[e, 0]):
                continue
            fallen = np.flatnonzero(ok & (phi[e] < phi[e, 0] - DILATION_DROP))
            if fallen.size == 0 or fallen[0] < 1:
                continue
            before_fall = mu[e, : fallen[0] + 1]
            if np.isfinite(before_fall).any():
                flow_peaks.append(float(np.nanmax(before_fall)))
        per_flow[key] = {"failing": len(flow_peaks), "tracers": int(phi.shape[0]),
                         "median_dilation_mu": _num(np.median(flow_peaks)) if flow_peaks else None}
        peaks += flow_peaks
        e_norm = history.E_norm.values[:, before].ravel()
        phis = history.phi.values[:, before].ravel()
        ok = np.isfinite(e_norm) & np.isfinite(phis)
        means = []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = ok & (e_norm >= a) & (e_norm < b)
            means.append(float(np.mean(phis[sel])) if sel.sum() >= 5 else np.nan)
        curves[key] = means
    table = np.array(list(curves.values()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bin no flow reaches: NaN, left out below
        spread = np.nanstd(table, axis=0) if table.size else np.array([])
    counted = np.sum(np.isfinite(table), axis=0) >= 2 if table.size else np.array([], bool)
    dilation = None
    if len(peaks) >= 2:
        rng = np.random.default_rng(0)
        boots = [np.median(rng.choice(peaks, len(peaks))) for _ in range(1000)]
        dilation = {"value": float(np.median(peaks)), "low": float(np.quantile(boots, 0.025)),
                    "high": float(np.quantile(boots, 0.975)), "n": len(peaks)}
    return {"dilation_mu": dilation, "per_flow": per_flow,
            "phi_E": {"E_edges": edges.tolist(), "mean_phi": {k: [_num(v) for v in c] for k, c in curves.items()},
                      "spread_across_flows": [_num(s) if c else None for s, c in zip(spread, counted)],
                      "mean_spread": _num(np.nanmean(spread[counted])) if counted.any() else None}}


def lode(fields: Sequence[xr.Dataset], threshold: float, min_phi: float = INSIDE_PHI) -> dict:
    """Median and quartiles of the Lode parameter, flowing (|D0| > ``threshold``) and static cells."""
    out = {}
    for label, v in lode_by_state(fields, threshold, min_phi).items():
        out[label] = {"n": int(v.size), "median": _num(np.median(v)) if v.size else None,
                      "q25": _num(np.quantile(v, 0.25)) if v.size else None,
                      "q75": _num(np.quantile(v, 0.75)) if v.size else None}
    return out


def analyse(flows: dict, plan, sizes: dict | None = None, progress: bool = False) -> dict:
    """Every number of the report.

    ``flows`` maps a flow key to a dict with ``run`` (an open :class:`granel.Run`), ``cells`` and
    ``boxes`` (fields of every frame), ``tracers`` (histories), ``label`` and ``study_time``.
    """
    threshold = plan.coaxiality_threshold
    out: dict = {"size": plan.size, "threshold": threshold, "flows": {}, "study": {}}
    for key, p in STUDY.items():
        out["study"][key] = {"value": p.value, "units": p.units, "source": p.source, "note": p.note}
    steady_cells, steady_boxes, kept_cells = {}, {}, {}
    out["favoured_reading"] = dict(FAVOURED)
    engines = {key: _engine_of(f["run"]) for key, f in flows.items()}
    names = {e["engine"] for e in engines.values() if e.get("engine")}
    out["engine"] = {"name": names.pop() if len(names) == 1 else (", ".join(sorted(names)) or None),
                     "per_flow": engines}

    def say(text):
        if progress:
            print(f"      analysis: {text}", file=sys.stderr, flush=True)

    for key, f in flows.items():
        say(f"{key}: steady window, mu, coaxiality")
        run = f["run"]
        window, series = steady_of(run, FLOW_BY_KEY[key].protocol, plan)
        times = np.asarray(run.times)
        shown = shown_frame(times, window, f["study_time"])
        fill = run.metadata.get("fill", {})
        after = int(np.flatnonzero(times >= plan.arrest_time - 1e-9)[-1]) if times[-1] >= plan.arrest_time else None
        record = {
            "label": f["label"], "n_frames": len(run), "t_end": float(times[-1]),
            "n_particles_start": int(run.particle_counts[0]), "n_particles_end": int(run.particle_counts[-1]),
            "bulk_phi": _num(fill.get("bulk_phi", math.nan)), "settle_time": _num(fill.get("settle_time", math.nan)),
            "steady": None if window is None else {
                "start": window.start, "stop": window.stop, "t_start": window.t_start, "t_stop": window.t_stop,
                "mean_rate": window.mean_rate, "max_deviation": window.max_deviation, "tolerance": window.tolerance},
            "steady_series": series,
            "study_time": f["study_time"], "shown_frame": shown, "shown_time": float(times[shown]),
            "before_frame": 0, "after_frame": after, "arrest_time": plan.arrest_time,
        }
        out["flows"][key] = record
        if window is None:
            continue
        cells, boxes = steady_fields(f, record["steady"], plan.arrest_time)
        if f.get("pusher") is not None:
            record["pusher_excluded"] = {"frozen_below": f["pusher"][0], "speed": f["pusher"][1]}
        steady_cells[key], steady_boxes[key] = cells, boxes
        record["mu_inside"] = {k: estimate_dict(v) for k, v in mu_inside(cells, n_boot=plan.n_boot).items()}
        mu = np.where(cells.phi.values > INSIDE_PHI, cells.mu.values, np.nan)
        near = np.abs(mu - STUDY["dilation_mu"].value) < NEAR_CRITICAL
        record["near_critical_fraction"] = _num(near.sum() / max(np.isfinite(mu).sum(), 1))
        series = _Windows(boxes)
        record["coaxiality"] = _coaxiality(boxes, plan, series)
        say(f"{key}: without the elements near walls, the base and the free surface")
        walls, base = _boundaries(run, f, cells, plan.arrest_time)
        record["away_from_walls"], kept_cells[key] = away_from_walls(cells, boxes, walls, base, plan, windows=series)
        record["away_from_walls"]["base"] = "the top of the frozen layer and moving block" \
            if f.get("pusher") is not None else "z = 0"
    out["steady_flows"] = sorted(steady_cells)
    missing = [k for k in flows if k not in steady_cells]
    out["no_steady_window"] = missing
    if steady_cells:
        say("all flows: phi-|I0| fits, mu(I), Lode parameter")
        pooled = {"cells": steady_cells, "boxes": steady_boxes}
        out["pooled"] = _pooled(pooled, plan, threshold)
        out["pooled"]["away_from_walls"] = _pooled_away(kept_cells, plan)
    material = {k: flow_tracers(f, plan.arrest_time) for k, f in flows.items()}
    tracked = {k: h for k, h in material.items() if h is not None}
    out["no_tracers"] = {k: str(f["tracers"].attrs.get("no_tracers", "no tracers")) for k, f in flows.items()
                         if k not in tracked}
    if tracked:
        say("Lagrangian elements")
        out["lagrangian"] = lagrangian(tracked, plan.arrest_time)
    if sizes is not None:
        out["element_size"] = sizes
    return out


#: what the analysis computes, for the stage digests of granel reproduce (granel.study.stages): raise it when
#: numbers.json changes, so a reproduction made by an older granel recomputes its analysis and figures
#: instead of reusing them (2: every coaxiality reading, the wall test, the size series)
ANALYSIS_VERSION = 2
#: the study's time-averaging window (snapshots)
WINDOW = 20
#: the readings of the coaxiality angle: name -> (window, what is averaged, window placement, plane).
#: "tensors": T and L averaged over the window first, the angle derived after (granel.time_average);
#: "angles": each snapshot's angle averaged over the window. "overlapping": a new window every snapshot;
#: "disjoint": a new window every WINDOW snapshots.
READINGS = {
    "instantaneous_3d": (1, None, None, "3d"),
    "instantaneous_xz": (1, None, None, "xz"),
    "window20_tensors_overlapping_3d": (WINDOW, "tensors", "overlapping", "3d"),
    "window20_tensors_overlapping_xz": (WINDOW, "tensors", "overlapping", "xz"),
    "window20_tensors_disjoint_3d": (WINDOW, "tensors", "disjoint", "3d"),
    "window20_tensors_disjoint_xz": (WINDOW, "tensors", "disjoint", "xz"),
    "window20_angles_overlapping_3d": (WINDOW, "angles", "overlapping", "3d"),
    "window20_angles_overlapping_xz": (WINDOW, "angles", "overlapping", "xz"),
    "window20_angles_disjoint_3d": (WINDOW, "angles", "disjoint", "3d"),
    "window20_angles_disjoint_xz": (WINDOW, "angles", "disjoint", "xz"),
}
#: the reading granel's figures and verdicts at a glance use (docs/reproduce.md, the report's
#: "Which reading"): the angle in the x-z plane, tensors averaged first, overlapping windows
FAVOURED = {"plane": "xz", "averaged": "tensors", "windows": "overlapping"}
#: a principal direction counts as out of the x-z plane when its y component exceeds sin(30 degrees)
OUT_OF_PLANE_DEG = 30.0


def reading_name(window: int, plane: str, averaged: str = "tensors", windows: str = "overlapping") -> str:
    """The key of a reading in :data:`READINGS` (and in numbers.json's ``coaxiality.readings``)."""
    return f"instantaneous_{plane}" if window == 1 else f"window{window}_{averaged}_{windows}_{plane}"


def _block_of(rows: np.ndarray) -> int:
    """The block length :func:`granel.statistics.intervals.block_bootstrap` would choose for ``rows`` (frames
    first): 6 integrated autocorrelation times of the rows' means, plus 1."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a row with no selected element
        means = np.nanmean(rows.reshape(rows.shape[0], -1), axis=1) if rows.ndim > 1 else rows
    finite = means[np.isfinite(means)]
    tau = integrated_autocorrelation_time(finite) if finite.size >= 4 else 0.5
    return int(math.ceil(6.0 * tau)) + 1


def _mean_estimate(rows: np.ndarray, n_boot: int, block_length: int | None = None, seed: int = 0) -> Estimate:
    """The mean of the finite entries of ``rows`` (samples first) with a block-bootstrap interval over
    the samples; no interval (NaN) from fewer than two samples."""
    mean = _over_finite(np.nanmean)
    if rows.shape[0] < 2:
        return Estimate(mean(rows), math.nan, math.nan, 0.95, 1, math.nan)
    return block_bootstrap(rows, mean, n_boot=n_boot, block_length=block_length, seed=seed)


class _Windows:
    """The coaxiality series of one set of boxes: instantaneous, and over windows of :data:`WINDOW`
    snapshots in each way (:data:`READINGS`), as (samples, elements) arrays of the angle in each
    plane and of the |D0| that selects deforming elements; ``keep`` (frames, elements), optional,
    further selects elements per frame (a window keeps an element kept in all its frames)."""

    def __init__(self, boxes: xr.Dataset, keep: np.ndarray | None = None):
        from ..measurement.run import window_groups

        self.n_frames = boxes.sizes["time"]
        inst_keep = np.ones(_frames(boxes["D0_norm"]).shape, bool) if keep is None else keep
        self.series = {(1, None, None): self._of(boxes, inst_keep)}
        self.n_windows, self.groups = {}, {}
        for windows, stride in (("overlapping", 1), ("disjoint", WINDOW)):
            groups = window_groups(range(self.n_frames), WINDOW, stride) if self.n_frames >= WINDOW else []
            self.n_windows[windows], self.groups[windows] = len(groups), groups
            if not groups:
                continue
            keep_w = np.stack([inst_keep[g].all(axis=0) for g in groups])
            averaged = windowed(boxes, WINDOW, stride=stride)
            self.series[(WINDOW, "tensors", windows)] = self._of(averaged, keep_w)
            angle, rate, _ = self.series[(1, None, None)]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # an element never measured in a window
                mean_angle = {p: np.stack([np.nanmean(angle[p][g], axis=0) for g in groups]) for p in angle}
                mean_rate = np.stack([np.nanmean(rate[g], axis=0) for g in groups])
            self.series[(WINDOW, "angles", windows)] = (mean_angle, mean_rate, keep_w)

    def kept(self, keep: np.ndarray) -> "_Windows":
        """The same series with the further selection ``keep`` (frames, elements) instead, without
        averaging the tensors again."""
        from copy import copy

        other = copy(self)
        other.series = {}
        for (window, averaged, windows), (angle, rate, _) in self.series.items():
            k = keep if window == 1 else np.stack([keep[g].all(axis=0) for g in self.groups[windows]])
            other.series[(window, averaged, windows)] = (angle, rate, k)
        return other

    @staticmethod
    def _of(ds: xr.Dataset, keep: np.ndarray):
        return ({"3d": _frames(ds["coaxiality_angle"]), "xz": _frames(ds["coaxiality_angle_xz"])},
                _frames(ds["D0_norm"]), keep)

    def rows(self, reading: str, threshold: float) -> np.ndarray | None:
        """(samples, elements): the angle (degrees) of the deforming elements (|D0| > ``threshold``,
        1/tau), NaN elsewhere; None where the steady window holds no window of this reading."""
        window, averaged, windows, plane = READINGS[reading]
        found = self.series.get((window, averaged, windows))
        if found is None:
            return None
        angle, rate, keep = found
        return np.where((rate > threshold) & keep, angle[plane], np.nan)

    def estimate(self, reading: str, threshold: float, n_boot: int, seed: int = 0) -> tuple[Estimate, int] | None:
        """The mean angle of a reading with its interval, and the number of (element, sample) values.

        Windows overlap and neighbouring windows share snapshots: a block spans at least the
        snapshots that make two windows independent, the window plus the block length of the
        instantaneous series (in windows: (WINDOW + b - 1) / stride), and the number of independent
        samples is at most the one that block length implies. With fewer than two blocks (or
        windows) there is no interval."""
        rows = self.rows(reading, threshold)
        if rows is None:
            return None
        window, _, windows, _ = READINGS[reading]
        n_values = int(np.isfinite(rows).sum())
        if window == 1:
            return _mean_estimate(rows, n_boot, seed=seed), n_values
        stride = 1 if windows == "overlapping" else WINDOW
        base = _block_of(self.rows(f"instantaneous_{READINGS[reading][3]}", threshold))
        floor = int(math.ceil((window + base - 1) / stride))
        block = max(_block_of(rows), floor)
        e = _mean_estimate(rows, n_boot, block_length=min(block, rows.shape[0]), seed=seed)
        if rows.shape[0] >= 2:
            from dataclasses import replace

            n_ind = rows.shape[0] * 3.0 / max(block - 1, 1) if block > 1 else float(rows.shape[0])
            e = replace(e, n_independent=min(e.n_independent, n_ind))
        return e, n_values


def coaxiality_readings(boxes: xr.Dataset, threshold: float, n_boot: int, keep: np.ndarray | None = None,
                        windows: _Windows | None = None) -> dict:
    """Every reading of :data:`READINGS` at one |D0| threshold (1/tau): {name: record} with the
    estimate, the reading's definition, the samples and elements it rests on (None where no window
    fits)."""
    windows = windows or _Windows(boxes, keep)
    out = {}
    for name, (window, averaged, placement, plane) in READINGS.items():
        found = windows.estimate(name, threshold, n_boot)
        n_samples = windows.n_frames if window == 1 else windows.n_windows[placement]
        out[name] = None if found is None else {
            "estimate": estimate_dict(found[0]), "n_values": found[1], "n_samples": n_samples, "plane": plane,
            "window": window, "averaged": averaged, "windows": placement}
    return out


def threshold_verdicts(by_threshold: list[dict]) -> dict:
    """For each reading, the thresholds (1/tau) at which the study's value lies inside granel's interval,
    below it (granel's angle larger), above it, or where there is no interval."""
    out = {}
    for name, (window, *_rest) in READINGS.items():
        study = STUDY["coaxiality_instantaneous" if window == 1 else "coaxiality_window20"].value
        groups = {"study": study, "inside": [], "below": [], "above": [], "no_interval": []}
        for row in by_threshold:
            rec = row.get("readings", {}).get(name)
            e = rec["estimate"] if rec else None
            if not e or e["low"] is None or e["high"] is None:
                groups["no_interval"].append(row["threshold"])
            elif study < e["low"]:
                groups["below"].append(row["threshold"])
            elif study > e["high"]:
                groups["above"].append(row["threshold"])
            else:
                groups["inside"].append(row["threshold"])
        out[name] = groups
    return out


def out_of_plane(fields: xr.Dataset, threshold: float) -> dict:
    """How often the 3D principal directions of T0 and D0 leave the x-z plane (the plane of the flow and
    of the study's fig. 4): over the deforming elements (|D0| > ``threshold``, 1/tau), the fraction whose
    maximal eigenvector's y component exceeds sin(:data:`OUT_OF_PLANE_DEG`) and the median |y| component."""
    rate = _frames(fields["D0_norm"])
    limit = math.sin(math.radians(OUT_OF_PLANE_DEG))
    out = {"limit_deg": OUT_OF_PLANE_DEG}
    for name in ("T0", "D0"):
        y = np.abs(_frames(fields[f"{name}_dir"].sel(i="y")))
        v = y[(rate > threshold) & np.isfinite(y)]
        out[name] = {"n": int(v.size), "fraction": _num(np.mean(v > limit)) if v.size else None,
                     "median_abs_y": _num(np.median(v)) if v.size else None}
    both = np.abs(_frames(fields["T0_dir"].sel(i="y"))), np.abs(_frames(fields["D0_dir"].sel(i="y")))
    ok = (rate > threshold) & np.isfinite(both[0]) & np.isfinite(both[1])
    either = (both[0] > limit) | (both[1] > limit)
    out["either_fraction"] = _num(np.mean(either[ok])) if ok.any() else None
    return out


def _coaxiality(boxes: xr.Dataset, plan, series: _Windows) -> dict:
    from ..measurement import coaxiality

    threshold = plan.coaxiality_threshold
    n = boxes.sizes["time"]
    readings = coaxiality_readings(boxes, threshold, plan.n_boot, windows=series)
    est = lambda name: readings[name]["estimate"] if readings[name] else None  # noqa: E731
    res = {"readings": readings,
           # the keys of earlier reports, kept: the same numbers as their readings
           "instantaneous": est("instantaneous_3d"), "instantaneous_xz": est("instantaneous_xz"),
           "window20": est("window20_tensors_overlapping_3d"), "window20_xz": est("window20_tensors_overlapping_xz"),
           "codirectionality": {k: estimate_dict(v) for k, v in
                                codirectionality(boxes, threshold, n_boot=plan.n_boot).items()},
           "n_steady_frames": n,
           "out_of_plane": {"instantaneous": out_of_plane(boxes, threshold)}}
    w20 = windowed(boxes, WINDOW)
    if w20 is not None:
        res["out_of_plane"]["window20"] = out_of_plane(w20, threshold)
    by_window = []
    for w in plan.windows:
        avg = windowed(boxes, w, stride=max(1, w // 4))
        if avg is None:
            by_window.append({"window": w, "mean": None, "mean_xz": None, "n_windows": 0})
            continue
        stats, stats_xz = coaxiality(avg, threshold), coaxiality(avg, threshold, plane="xz")
        by_window.append({"window": w, "mean": _num(stats.mean), "mean_xz": _num(stats_xz.mean),
                          "n_windows": int(avg.sizes["time"]), "n_elements": stats.n_elements})
    res["by_window"] = by_window
    res["by_threshold"] = []
    for t in THRESHOLDS:
        at = coaxiality_readings(boxes, t, plan.n_boot, windows=series)
        row = {"threshold": t, "readings": at}
        for name, key in (("instantaneous", "instantaneous_3d"), ("window20", "window20_tensors_overlapping_3d"),
                          ("instantaneous_xz", "instantaneous_xz"), ("window20_xz", "window20_tensors_overlapping_xz")):
            row[name] = at[key]["estimate"]["value"] if at[key] else None
            row[f"n_{name}"] = at[key]["n_values"] if at[key] else 0
        res["by_threshold"].append(row)
    res["threshold_verdicts"] = threshold_verdicts(res["by_threshold"])
    return res


#: distances (d) from the side walls, the base and the free surface within which elements are left out
#: in the wall test; the report's headline is EXCLUSION_HEADLINE
EXCLUSION_DISTANCES = (2.5, 5.0, 7.5)
EXCLUSION_HEADLINE = 5.0
#: how the wall test's boundaries are found (the report and numbers.json say it)
EXCLUSION_RULE = ("an element is left out when any part of it lies closer than the distance to a side wall "
                  "(x = the run box's x limits), the base (z = 0; in the push the top of the frozen layer and "
                  "moving block, z = frozen_below + speed min(t, arrest)), or the free surface; the free surface "
                  "of each frame and 2.5d column is the top face of the column's highest cell with phi > 0.5 "
                  "(for a 5d box the lower of its columns' surfaces); a window keeps an element kept in all its "
                  "snapshots")


def _faces(fields: xr.Dataset, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper faces (d) of the elements along ``axis`` ("x" or "z")."""
    c = fields[axis].values
    size = fields.attrs.get("element_size")
    if size is not None:
        half = float(size[0 if axis == "x" else 2]) / 2
    else:
        half = float(c[1] - c[0]) / 2 if c.size > 1 else 0.5
    return c - half, c + half


def free_surface(cells: xr.Dataset, min_phi: float = INSIDE_PHI) -> np.ndarray:
    """(time, x) the free surface (d) of each frame and column of 2.5d cells: the top face of the
    column's highest cell (phi averaged over y) with phi > ``min_phi``; NaN where the column holds none."""
    phi = cells["phi"].mean("y").transpose("time", "x", "z").values if "y" in cells["phi"].dims else \
        cells["phi"].transpose("time", "x", "z").values
    _, top = _faces(cells, "z")
    filled = phi > min_phi
    any_filled = filled.any(axis=2)
    highest = filled.shape[2] - 1 - np.argmax(filled[:, :, ::-1], axis=2)
    return np.where(any_filled, top[highest], np.nan)


def boundary_distance(fields: xr.Dataset, cells: xr.Dataset, walls: tuple[float, float],
                      base) -> xr.DataArray:
    """(time, x, z) the distance (d) from each element of ``fields`` to the nearest boundary of the
    packing: a side wall at x = ``walls``, the base at z = ``base`` (a number, or one per frame), or the
    free surface found on ``cells`` (:func:`free_surface`, the same frames). Measured from the element's
    nearest face, 0 where the element reaches past a boundary; NaN where its columns hold no packing."""
    if fields.sizes["time"] != cells.sizes["time"]:
        raise InputError(f"boundary_distance: {fields.sizes['time']} frames of elements but "
                         f"{cells.sizes['time']} of cells; give the same frames")
    xl, xr_ = _faces(fields, "x")
    zb, zt = _faces(fields, "z")
    surface = free_surface(cells)
    cl, cr = _faces(cells, "x")
    over = (cl[None, :] < xr_[:, None] - 1e-9) & (cr[None, :] > xl[:, None] + 1e-9)  # (element x, cell column)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a box whose columns hold no packing: NaN
        top = np.stack([np.nanmin(np.where(over[k][None, :], surface, np.nan), axis=1) if over[k].any()
                        else np.full(surface.shape[0], np.nan) for k in range(len(xl))], axis=1)  # (time, x)
    base = np.broadcast_to(np.asarray(base, dtype=np.float64), (fields.sizes["time"],))
    side = np.minimum(xl - walls[0], walls[1] - xr_)  # (x,)
    below = zb[None, :] - base[:, None]  # (time, z)
    above = top[:, :, None] - zt[None, None, :]  # (time, x, z)
    d = np.minimum(np.minimum(side[None, :, None], below[:, None, :]), above)
    d = np.where(np.isnan(above), np.nan, np.maximum(d, 0.0))
    return xr.DataArray(d, dims=("time", "x", "z"), coords={"time": fields.time, "x": fields.x, "z": fields.z})


def _keep_frames(distance: xr.DataArray, fields: xr.Dataset, e: float) -> np.ndarray:
    """(frames, elements) True where the element lies at least ``e`` from every boundary, in the
    element order of :func:`granel.study.postulates._frames` on ``fields``."""
    dims = [d for d in fields["D0_norm"].dims if d != "time"]
    keep = (distance >= e).broadcast_like(fields["D0_norm"]).transpose("time", *dims)
    return keep.values.reshape(fields.sizes["time"], -1)


def away_from_walls(cells: xr.Dataset, boxes: xr.Dataset, walls: tuple[float, float], base, plan,
                    distances=EXCLUSION_DISTANCES, windows: _Windows | None = None) -> tuple[dict, dict]:
    """The headline numbers of one flow's steady window without the elements within each distance of
    a side wall, the base or the free surface (:data:`EXCLUSION_RULE`): mu's 5 %, median and 95 %
    (2.5d cells) and every coaxiality reading at the plan's threshold (5d boxes). Returns the record of
    numbers.json and, for the pooled fits, the kept cells at each distance ({distance: Dataset})."""
    cell_distance = boundary_distance(cells, cells, walls, base)
    box_distance = boundary_distance(boxes, cells, walls, base)
    rows, kept_cells = [], {}
    windows = windows or _Windows(boxes)
    inside_all = int(np.sum(cells["phi"].values > INSIDE_PHI))
    for e in distances:
        kept = cells.where(cell_distance >= e)
        kept_cells[e] = kept
        n_cells = int(np.sum(kept["phi"].values > INSIDE_PHI))
        keep = _keep_frames(box_distance, boxes, e)
        n_boxes = int(np.sum(keep & (_frames(boxes["phi"]) > INSIDE_PHI)))
        mu = {k: estimate_dict(v) for k, v in mu_inside(kept, n_boot=plan.n_boot).items()} if n_cells else None
        rows.append({"distance": e, "n_cell_values": n_cells, "fraction_of_cells": _num(n_cells / inside_all)
                     if inside_all else None, "n_box_values": n_boxes, "mu_inside": mu,
                     "coaxiality": {"readings": coaxiality_readings(boxes, plan.coaxiality_threshold, plan.n_boot,
                                                                    windows=windows.kept(keep))}})
    return {"rule": EXCLUSION_RULE, "walls_x": [float(walls[0]), float(walls[1])], "headline": EXCLUSION_HEADLINE,
            "distances": list(distances), "by_distance": rows}, kept_cells


def _engine_of(run) -> dict:
    """The engine that simulated a run, as its metadata records it (name, versions, ranks, device)."""
    meta = run.metadata
    keep = ("engine", "device", "mpi_ranks", "threads", "lammps_wheel", "lammps_version", "numba")
    return {k: meta[k] for k in keep if k in meta and isinstance(meta[k], (str, int, float))}


def _boundaries(run, flow: dict, cells: xr.Dataset, arrest_time: float):
    """The side walls (x of the run box's limits) and the base of a flow's packing, one per frame of
    ``cells``: z = 0, or in the push the top of the frozen layer and moving block."""
    box = run[0].box
    walls = (float(box.lo[0]), float(box.hi[0]))
    if flow.get("pusher") is not None:
        frozen_below, speed = flow["pusher"]
        base = frozen_below + speed * np.minimum(cells.time.values, arrest_time)
    else:
        base = np.zeros(cells.sizes["time"])
    return walls, base


def _pooled_away(kept_cells: dict, plan) -> dict:
    """The phi-|I0| fits (both norms) of the cells of every flow at least each distance from the
    boundaries (:func:`away_from_walls`)."""
    rows = []
    for e in EXCLUSION_DISTANCES:
        cells = [kept[e] for kept in kept_cells.values()]
        row = {"distance": e, "phi_I0": {}}
        for norm in ("frobenius", "gamma_dot"):
            fit = phi_I0_fit(cells, norm=norm, n_boot=plan.n_boot)
            row["phi_I0"][norm] = {"slope": estimate_dict(fit.slope), "intercept": estimate_dict(fit.intercept),
                                   "n_cells": fit.n_cells, "reading": fit.reading}
        rows.append(row)
    return {"rule": EXCLUSION_RULE, "headline": EXCLUSION_HEADLINE, "distances": list(EXCLUSION_DISTANCES),
            "by_distance": rows}


def _pooled(steady: dict, plan, threshold: float) -> dict:
    cells = list(steady["cells"].values())
    boxes = list(steady["boxes"].values())
    out = {"phi_I0": {}}
    for norm in ("frobenius", "gamma_dot"):
        fit = phi_I0_fit(cells, norm=norm, n_boot=plan.n_boot)
        inverse = I0_phi_fit(cells, norm=norm, n_boot=plan.n_boot)
        out["phi_I0"][norm] = {"slope": estimate_dict(fit.slope), "intercept": estimate_dict(fit.intercept),
                               "n_cells": fit.n_cells, "reading": fit.reading,
                               "second_reading": {k: estimate_dict(v) for k, v in inverse.items()},
                               "n_frames_per_flow": min(c.sizes["time"] for c in cells)}
    out["mu_I"] = mu_I_fit(cells, n_boot=min(plan.n_boot, 200))
    out["lode"] = lode(cells, threshold)
    out["lode_boxes"] = lode(boxes, threshold)
    return out


def inside_from(reference: xr.Dataset, fields: xr.Dataset, min_phi: float = INSIDE_PHI) -> np.ndarray:
    """Cells of ``fields`` (one time) whose centre lies in a cell of ``reference`` (the 2.5d cells of
    the same frame) inside the packing: one region for every element size, however noisy phi is in
    small cells. Shape (x, z)."""
    ref = (reference.phi.mean("y") > min_phi).transpose("x", "z").values
    rx, rz = reference.x.values, reference.z.values
    hx, hz = (rx[1] - rx[0]) / 2, (rz[1] - rz[0]) / 2
    ix = np.clip(np.round((fields.x.values - rx[0]) / (2 * hx)).astype(int), 0, len(rx) - 1)
    iz = np.clip(np.round((fields.z.values - rz[0]) / (2 * hz)).astype(int), 0, len(rz) - 1)
    within = ((fields.x.values >= rx[0] - hx) & (fields.x.values <= rx[-1] + hx))[:, None] & \
        ((fields.z.values >= rz[0] - hz) & (fields.z.values <= rz[-1] + hz))[None, :]
    return ref[np.ix_(ix, iz)] & within


def size_statistics(samples: Sequence[tuple[xr.Dataset, np.ndarray]], threshold: float) -> dict:
    """Spread of mu, phi and the coaxiality angle over the cells inside the packing of several
    measurements at one element size (each with its inside mask, (x, z)), and the fraction of those
    cells that are degenerate (no velocity-gradient fit, or no finite mu)."""
    mu, phi, angle, degenerate, n = [], [], [], 0, 0
    for ds, inside in samples:
        sel = np.broadcast_to(inside[:, None, :], (ds.sizes["x"], ds.sizes["y"], ds.sizes["z"]))
        d = lambda name: ds[name].transpose("x", "y", "z").values[sel]  # noqa: E731
        m, valid = d("mu"), d("kinematics_valid").astype(bool)
        n += m.size
        degenerate += int(np.sum(~valid | ~np.isfinite(m)))
        mu.append(m[np.isfinite(m)])
        phi.append(d("phi"))
        a, rate = d("coaxiality_angle"), d("D0_norm")
        angle.append(a[np.isfinite(a) & (rate > threshold)])
    mu, phi, angle = (np.concatenate(v) if v else np.array([]) for v in (mu, phi, angle))

    def spread(v):
        if v.size < 2:
            return {"n": int(v.size), "median": None, "iqr": None, "std": None}
        q25, q50, q75 = np.quantile(v, [0.25, 0.5, 0.75])
        return {"n": int(v.size), "median": float(q50), "iqr": float(q75 - q25), "std": float(np.std(v))}

    return {"n_cells": n, "degenerate_fraction": _num(degenerate / n) if n else None,
            "mu": spread(mu), "phi": spread(phi), "coaxiality_angle": spread(angle)}
