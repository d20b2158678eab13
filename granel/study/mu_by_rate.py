"""Mean mu binned by the deformation rate (issue 35, item 5): is mu highest at intermediate rates?

The study describes higher mu at the interface between the plug and the converging flow, where the rate
is intermediate, without a number. Here, over the 2.5d cells inside the packing of every flow's steady
window, pooled: the cells in :data:`N_BINS` bins of equal count in |D0| (Frobenius), the mean mu of each
bin with a block-bootstrap interval (frames of the flows resampled together), and the peak test: the
bin of the largest mean is interior and its mean exceeds that of both end bins, each difference's
interval above 0.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import xarray as xr

from ..statistics.intervals import block_bootstrap_sums
from .postulates import INSIDE_PHI, inside_rows
from .records import estimate_dict

__all__ = ["mu_by_rate", "N_BINS"]

N_BINS = 8


def _bin_sums(mu: np.ndarray, rate: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(frames, bins, 2): each frame's count and sum of mu over its cells with both finite whose rate lies in
    each bin [edges[k], edges[k + 1]] (closed at both ends, so a rate on an edge counts in both bins)."""
    ok = np.isfinite(mu) & np.isfinite(rate)
    n = mu.shape[0]
    out = np.zeros((n, len(edges) - 1, 2))
    for k in range(len(edges) - 1):
        with np.errstate(invalid="ignore"):
            sel = (ok & (rate >= edges[k]) & (rate <= edges[k + 1])).reshape(n, -1)
        out[:, k, 0] = sel.sum(axis=1)
        out[:, k, 1] = np.where(sel, mu.reshape(n, -1), 0.0).sum(axis=1)
    return out


def _means(totals):
    """The bins' mean mu from their (count, sum) totals (..., bins, 2); NaN in an empty bin."""
    count, total = totals[..., 0], totals[..., 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.where(count > 0, count, 1.0), np.nan)


def mu_by_rate(cells_by_flow: Mapping[str, xr.Dataset], min_phi: float = INSIDE_PHI, n_boot: int = 400,
               seed: int = 0) -> dict | None:
    """The binned means and the peak test (module docstring), as JSON; None without cells."""
    if not cells_by_flow:
        return None
    rows = inside_rows(list(cells_by_flow.values()), ("mu", "D0_norm"), min_phi)
    mu, rate = rows[..., 0], rows[..., 1]
    ok = np.isfinite(mu) & np.isfinite(rate)
    if ok.sum() < 10 * N_BINS:
        return None
    edges = np.quantile(rate[ok], np.linspace(0.0, 1.0, N_BINS + 1))
    sums = _bin_sums(mu, rate, edges)
    estimates = block_bootstrap_sums(rows, sums, lambda t: tuple(np.moveaxis(_means(t), -1, 0)), n_boot=n_boot,
                                     seed=seed)
    values = np.array([e.value for e in estimates])
    peak = int(np.nanargmax(values))
    out = {"bins": N_BINS, "edges": [float(e) for e in edges], "mean_mu": [estimate_dict(e) for e in estimates],
           "peak_bin": peak, "interior_peak": None, "n_cells": int(ok.sum())}
    if 0 < peak < N_BINS - 1:
        above = block_bootstrap_sums(rows, sums, lambda t: (_means(t)[..., peak] - _means(t)[..., 0],
                                                            _means(t)[..., peak] - _means(t)[..., -1]),
                                     n_boot=n_boot, seed=seed)
        out["peak_minus_ends"] = [estimate_dict(e) for e in above]
        if all(np.isfinite(e.low) for e in above):
            out["interior_peak"] = bool(all(e.low > 0 for e in above))
    else:
        out["interior_peak"] = False
    return out
