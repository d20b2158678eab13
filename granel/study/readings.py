"""The readings of the study's open coaxiality definition: the angle between the tensile or the
compressive axes in 3D, between the compressive axes projected on x-z, or in the x-z plane,
instantaneous or over a 20-snapshot window (tensors or angles averaged, windows overlapping or
disjoint), each with its block-bootstrap interval, the |D0| thresholds a verdict holds for, and how
far the 3D directions leave the plane."""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

from ..measurement.coaxiality import CoaxialityPlane
from .postulates import _frames, _over_finite, codirectionality
from ..statistics.intervals import Estimate, block_bootstrap_mean, integrated_autocorrelation_time
from .published import STUDY
from .records import estimate_dict, finite_or_none
from .windows import windowed


__all__ = ["CoaxialityPlane", "THRESHOLDS", "WINDOW", "READINGS", "FAVOURED", "OUT_OF_PLANE_DEG", "reading_name", "Windows", "coaxiality_readings", "threshold_verdicts", "out_of_plane", "coaxiality_of_flow",
           "pooled_readings"]

#: |D0| thresholds (1/tau) of the coaxiality's dependence on the threshold
THRESHOLDS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
#: the study's time-averaging window (snapshots)
WINDOW = 20


#: the readings of the coaxiality angle: name -> (window, what is averaged, window placement, plane).
#: "tensors": T and L averaged over the window first, the angle derived after (granel.time_average);
#: "angles": each snapshot's angle averaged over the window. "overlapping": a new window every snapshot;
#: "disjoint": a new window every WINDOW snapshots.
THREE_D, XZ = CoaxialityPlane.THREE_D, CoaxialityPlane.XZ
COMPRESSIVE, PROJECTED = CoaxialityPlane.COMPRESSIVE, CoaxialityPlane.PROJECTED
READINGS = {}
for _plane in CoaxialityPlane:  # every pair of axes (CoaxialityPlane), instantaneous and in each window
    READINGS[f"instantaneous_{_plane}"] = (1, None, None, _plane)
    for _averaged in ("tensors", "angles"):
        for _windows in ("overlapping", "disjoint"):
            READINGS[f"window{WINDOW}_{_averaged}_{_windows}_{_plane}"] = (WINDOW, _averaged, _windows, _plane)
del _plane, _averaged, _windows


#: the reading granel's figures and verdicts at a glance use (docs/reproduce.md, the report's
#: "Which reading"): the most compressive axes of T0 and D0 in 3D (the study's "maximal" eigenvectors,
#: compression counted positive as in its mu), tensors averaged first, overlapping windows
FAVOURED = {"plane": COMPRESSIVE, "averaged": "tensors", "windows": "overlapping"}


#: a principal direction counts as out of the x-z plane when its y component exceeds sin(30 degrees)
OUT_OF_PLANE_DEG = 30.0


def reading_name(window: int, plane: CoaxialityPlane, averaged: str = "tensors", windows: str = "overlapping") -> str:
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
    if rows.shape[0] < 2:
        return Estimate(_over_finite(np.nanmean)(rows), math.nan, math.nan, 0.95, 1, math.nan)
    return block_bootstrap_mean(rows, n_boot=n_boot, block_length=block_length, seed=seed)


class Windows:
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

    def kept(self, keep: np.ndarray) -> "Windows":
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
        # a reading whose field the boxes lack (measured by an earlier granel) has no series
        return ({plane: _frames(ds[plane.field]) for plane in CoaxialityPlane if plane.field in ds},
                _frames(ds["D0_norm"]), keep)

    def rows(self, reading: str, threshold: float) -> np.ndarray | None:
        """(samples, elements): the angle (degrees) of the deforming elements (|D0| > ``threshold``,
        1/tau), NaN elsewhere; None where the steady window holds no window of this reading."""
        window, averaged, windows, plane = READINGS[reading]
        found = self.series.get((window, averaged, windows))
        if found is None:
            return None
        angle, rate, keep = found
        if plane not in angle:
            return None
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
                        windows: Windows | None = None) -> dict:
    """Every reading of :data:`READINGS` at one |D0| threshold (1/tau): {name: record} with the
    estimate, the reading's definition, the samples and elements it rests on (None where no window
    fits)."""
    windows = windows or Windows(boxes, keep)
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
    axis' y component exceeds sin(:data:`OUT_OF_PLANE_DEG`) and the median |y| component, for the most
    tensile axes ("T0", "D0", and "either" of the pair) and the most compressive ones ("T0_compressive",
    "D0_compressive", "either_compressive")."""
    rate = _frames(fields["D0_norm"])
    limit = math.sin(math.radians(OUT_OF_PLANE_DEG))
    out = {"limit_deg": OUT_OF_PLANE_DEG}
    for suffix in ("", "_compressive"):
        if f"T0_dir{suffix}" not in fields:
            continue
        ys = {}
        for name in ("T0", "D0"):
            y = ys[name] = np.abs(_frames(fields[f"{name}_dir{suffix}"].sel(i="y")))
            v = y[(rate > threshold) & np.isfinite(y)]
            out[f"{name}{suffix}"] = {"n": int(v.size), "fraction": finite_or_none(np.mean(v > limit)) if v.size else None,
                                      "median_abs_y": finite_or_none(np.median(v)) if v.size else None}
        ok = (rate > threshold) & np.isfinite(ys["T0"]) & np.isfinite(ys["D0"])
        either = (ys["T0"] > limit) | (ys["D0"] > limit)
        out[f"either{suffix}_fraction"] = finite_or_none(np.mean(either[ok])) if ok.any() else None
    return out


def coaxiality_of_flow(boxes: xr.Dataset, plan, series: Windows) -> dict:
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
            by_window.append({"window": w, "mean": None, "mean_xz": None, "means": {str(p): None for p in CoaxialityPlane},
                              "n_windows": 0})
            continue
        stats = {p: coaxiality(avg, threshold, plane=p) for p in CoaxialityPlane if p.field in avg}
        means = {str(p): finite_or_none(stats[p].mean) if p in stats else None for p in CoaxialityPlane}
        by_window.append({"window": w, "mean": means[str(THREE_D)], "mean_xz": means[str(XZ)], "means": means,
                          "n_windows": int(avg.sizes["time"]), "n_elements": stats[THREE_D].n_elements})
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


def pooled_readings(coaxiality_by_flow: dict) -> dict:
    """Every reading pooled over the flows (``coaxiality_by_flow``: flow -> its :func:`coaxiality_of_flow`
    record), at the flows' threshold and at each of :data:`THRESHOLDS`: the mean angle over all the
    flows' values (each flow weighted by its number of values), with an interval combined from the
    flows' independent intervals (each side's half-widths added in quadrature with the same weights),
    over the flows that have an interval (the others named in ``left_out``; all flows, without an
    interval, where none has one). None where no flow has the reading."""

    def pool(records: list[tuple[str, dict | None]]) -> dict | None:
        found = [(k, r) for k, r in records if r and r["estimate"]["value"] is not None and r["n_values"]]
        # a flow without an interval (too few independent samples) cannot lend the pool one: it is left
        # out and named, so that the pooled interval rests on the flows that have theirs
        with_interval = [(k, r) for k, r in found if r["estimate"]["low"] is not None and r["estimate"]["high"] is not None]
        left_out = [k for k, _ in found if k not in dict(with_interval)]
        used = with_interval or found
        if not used:
            return None
        n = np.array([r["n_values"] for _, r in used], float)
        w = n / n.sum()
        e = [r["estimate"] for _, r in used]
        value = float(np.sum(w * [x["value"] for x in e]))
        if not with_interval:
            low = high = None
        else:
            low = value - float(np.sqrt(np.sum((w * [x["value"] - x["low"] for x in e]) ** 2)))
            high = value + float(np.sqrt(np.sum((w * [x["high"] - x["value"] for x in e]) ** 2)))
        n_ind = [x.get("n_independent") for x in e]
        return {"estimate": {"value": value, "low": low, "high": high, "level": e[0]["level"], "block_length": None,
                             "n_independent": float(sum(n_ind)) if all(v is not None for v in n_ind) else None},
                "n_values": int(n.sum()), "flows": len(used), "left_out": left_out if with_interval else []}

    flows = coaxiality_by_flow
    out = {"readings": {name: pool([(k, (f.get("readings") or {}).get(name)) for k, f in flows.items()])
                        for name in READINGS}, "by_threshold": []}
    for t in THRESHOLDS:
        rows = {k: next((r for r in f.get("by_threshold", []) if r["threshold"] == t), {}) for k, f in flows.items()}
        out["by_threshold"].append({"threshold": t, "readings": {
            name: pool([(k, (r.get("readings") or {}).get(name)) for k, r in rows.items()]) for name in READINGS}})
    out["threshold_verdicts"] = threshold_verdicts(out["by_threshold"])
    return out
