"""The study's claims that it draws or states without a number, each tested:

* **recompaction** (:func:`recompaction`): "dilated elements at low mu recompact slightly": after a
  failing tracer's lowest phi, how much phi comes back, for the tracers whose mean mu after that
  minimum lies below and above the failing tracers' median;
* **strain against rate** (:func:`strain_and_rate`): "strain must be instrumental in the process by
  which the material dilates, but deformation rate sets the final packing fraction": the partial
  rank correlations of the tracers' phi with |E| given |I0| and with |I0| given |E|, on every sample and
  on the samples past a strain of :data:`DEVELOPED_STRAIN` (the "final" packing);
* **deforming boxes against the window** (:func:`deforming_by_window`): averaging over a window lowers
  |D0|'s noise, so fewer boxes pass the threshold: the fraction of box values above it at each window;
* **incipient yield on averaged mu** (:func:`mu_windowed`): the study blames part of mu's spread on
  noise in "a ratio between two computed quantities": mu's quantiles on 20-snapshot averages
  (tensors averaged first) beside the instantaneous ones.

Intervals: bootstrap over tracers (the tracers' samples are correlated in time, a tracer is resampled
whole) or the block bootstrap over frames.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from .dilation import DILATION_DROP, PHI_SMOOTHING, failure_index, running_mean
from .records import estimate_dict, finite_or_none

__all__ = ["recompaction", "strain_and_rate", "deforming_by_window", "mu_windowed", "partial_rank_correlation",
           "DEVELOPED_STRAIN", "RECOMPACTED"]

#: |E| past which a tracer's phi counts as its developed ("final") packing
DEVELOPED_STRAIN = 0.2
#: a tracer recompacts when its phi comes back at least this far above its lowest value
RECOMPACTED = 0.005


def _interval(values: np.ndarray, stat, n_boot: int, seed: int = 0) -> dict:
    """``stat`` of ``values`` (tracers first) with a percentile-bootstrap 95 % interval over them."""
    values = np.asarray(values)
    value = stat(values)
    if values.shape[0] < 3 or not np.isfinite(value):
        return {"value": finite_or_none(value), "low": None, "high": None, "n": int(values.shape[0])}
    rng = np.random.default_rng(seed)
    boots = np.array([stat(values[rng.integers(0, values.shape[0], values.shape[0])]) for _ in range(n_boot)])
    boots = boots[np.isfinite(boots)]
    return {"value": float(value), "low": float(np.quantile(boots, 0.025)) if boots.size else None,
            "high": float(np.quantile(boots, 0.975)) if boots.size else None, "n": int(values.shape[0])}


def recompaction(histories: dict, arrest_time: float, n_boot: int = 1000) -> dict:
    """Recompaction of the failing tracers (the headline reading: phi over 3 snapshots 0.01 below its
    start) of every flow pooled: per tracer, phi's rise from its lowest value (after the fall) to the
    end of its history (3-snapshot means), and its mean mu over that part; the rise of the tracers at
    low mu (below the median of those means) against those at high mu, the difference with its
    interval, and the fraction that recompact by :data:`RECOMPACTED` or more."""
    rise, mu_after = [], []
    for h in histories.values():
        keep = h.time.values < arrest_time - 1e-9
        phi = running_mean(h.phi.values[:, keep], PHI_SMOOTHING)
        mu = running_mean(h.mu.values[:, keep], PHI_SMOOTHING)
        fall = failure_index(phi, DILATION_DROP, "start")
        for e in np.flatnonzero(fall >= 0):
            after = phi[e, fall[e]:]
            ok = np.isfinite(after)
            if ok.sum() < 3:
                continue
            low = int(np.nanargmin(after))
            tail_phi, tail_mu = after[low:], mu[e, fall[e] + low:]
            if np.isfinite(tail_phi).sum() < 2 or not np.isfinite(tail_mu).any():
                continue
            last = tail_phi[np.isfinite(tail_phi)][-1]
            rise.append(float(last - after[low]))
            mu_after.append(float(np.nanmean(tail_mu)))
    rise, mu_after = np.array(rise), np.array(mu_after)
    out = {"n_failing": int(rise.size), "recompacted": RECOMPACTED}
    if rise.size < 4:
        return {**out, "low_mu": None, "high_mu": None, "difference": None, "fraction_recompacting": None}
    split = float(np.median(mu_after))
    pairs = np.stack([rise, mu_after], axis=1)

    def group_median(rows, low: bool):
        sel = rows[:, 1] < split if low else rows[:, 1] >= split
        return float(np.median(rows[sel, 0])) if sel.any() else math.nan

    out.update(mu_split=split,
               low_mu=_interval(pairs, lambda r: group_median(r, True), n_boot),
               high_mu=_interval(pairs, lambda r: group_median(r, False), n_boot),
               difference=_interval(pairs, lambda r: group_median(r, True) - group_median(r, False), n_boot),
               fraction_recompacting=_interval(rise, lambda r: float(np.mean(r >= RECOMPACTED)), n_boot))
    return out


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    r = np.empty(x.size)
    r[order] = np.arange(x.size)
    return r


def partial_rank_correlation(y: np.ndarray, x: np.ndarray, z: np.ndarray) -> float:
    """Spearman's partial correlation of ``y`` with ``x`` given ``z``: the Pearson correlation of the
    ranks' residuals after a linear fit on the ranks of ``z``; NaN with fewer than 5 samples."""
    if y.size < 5:
        return math.nan
    ry, rx, rz = _ranks(y), _ranks(x), _ranks(z)
    A = np.stack([np.ones_like(rz), rz], axis=1)
    res_y = ry - A @ np.linalg.lstsq(A, ry, rcond=None)[0]
    res_x = rx - A @ np.linalg.lstsq(A, rx, rcond=None)[0]
    denom = math.sqrt(float(np.sum(res_y ** 2) * np.sum(res_x ** 2)))
    return float(np.sum(res_y * res_x) / denom) if denom > 0 else math.nan


def strain_and_rate(histories: dict, arrest_time: float, n_boot: int = 500) -> dict:
    """Partial rank correlations of the tracers' phi with |E| (given |I0|) and with |I0| (given |E|),
    every flow's tracers pooled, on all their samples before the arrest and on those past
    :data:`DEVELOPED_STRAIN`; intervals by resampling whole tracers."""
    per_tracer = []
    for h in histories.values():
        keep = h.time.values < arrest_time - 1e-9
        phi, e, i0 = (h[name].values[:, keep] for name in ("phi", "E_norm", "I0"))
        for k in range(phi.shape[0]):
            ok = np.isfinite(phi[k]) & np.isfinite(e[k]) & np.isfinite(i0[k])
            if ok.sum() >= 2:
                per_tracer.append(np.stack([phi[k, ok], e[k, ok], i0[k, ok]], axis=1))
    out = {"developed_strain": DEVELOPED_STRAIN, "n_tracers": len(per_tracer)}
    for name, lo in (("all", -math.inf), ("developed", DEVELOPED_STRAIN)):
        chosen = [s[s[:, 1] > lo] for s in per_tracer]
        chosen = [s for s in chosen if len(s)]
        if len(chosen) < 3 or sum(len(s) for s in chosen) < 10:
            out[name] = None
            continue
        index = np.arange(len(chosen))

        def pooled(idx, which):
            rows = np.concatenate([chosen[int(i)] for i in idx])
            if which == "strain":
                return partial_rank_correlation(rows[:, 0], rows[:, 1], rows[:, 2])
            return partial_rank_correlation(rows[:, 0], rows[:, 2], rows[:, 1])

        out[name] = {"phi_E_given_I0": _interval(index, lambda idx: pooled(idx, "strain"), n_boot),
                     "phi_I0_given_E": _interval(index, lambda idx: pooled(idx, "rate"), n_boot, seed=1),
                     # how much more phi follows the rate than the strain: |r(phi, I0 | E)| - |r(phi, E | I0)|
                     "rate_over_strain": _interval(index, lambda idx: abs(pooled(idx, "rate")) -
                                                   abs(pooled(idx, "strain")), n_boot, seed=2),
                     "n_samples": int(sum(len(s) for s in chosen))}
    return out


def deforming_by_window(boxes: xr.Dataset, threshold: float, windows, stride_of=lambda w: max(1, w // 4)) -> list:
    """The fraction of the box values (boxes with a measured |D0|, all frames or windows) whose |D0|
    exceeds ``threshold`` (1/tau), instantaneous and averaged over each window length of ``windows``."""
    from .windows import windowed

    rows = []
    for w in windows:
        avg = windowed(boxes, w, stride=stride_of(w))
        if avg is None:
            rows.append({"window": int(w), "fraction": None, "n_values": 0})
            continue
        d0 = avg["D0_norm"].values
        measured = np.isfinite(d0)
        rows.append({"window": int(w), "fraction": finite_or_none(np.mean(d0[measured] > threshold))
                     if measured.any() else None, "n_values": int(measured.sum()),
                     "n_deforming": int(np.sum(d0[measured] > threshold))})
    return rows


def mu_windowed(cells: xr.Dataset, window: int, n_boot: int) -> dict | None:
    """mu's 5 %, median and 95 % over the cells inside the packing on ``window``-snapshot averages
    (tensors averaged, then mu; disjoint windows, so that the block bootstrap sees independent ones),
    each with its interval; None where the steady window holds fewer than two windows."""
    from .postulates import mu_inside
    from .windows import windowed

    avg = windowed(cells, window, stride=window)
    if avg is None or avg.sizes["time"] < 2:
        avg = windowed(cells, window, stride=max(1, window // 4))
        if avg is None or avg.sizes["time"] < 2:
            return None
        placement = "overlapping (a new one every quarter window)"
    else:
        placement = "disjoint"
    return {"window": int(window), "windows": placement, "n_windows": int(avg.sizes["time"]),
            **{k: estimate_dict(v) for k, v in mu_inside(avg, n_boot=n_boot).items()}}
