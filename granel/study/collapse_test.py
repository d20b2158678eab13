"""Is phi against |I0| one line across flows? The study's collapse tested as a collapse (issue 35, item 3).

The study fits one line through the phi-|I0| cells of its three flows and calls it a collapse. A
pooled fit always gives a line; whether the flows share it is a test of its own. Here, over the cells
inside the packing of each flow's steady window (the cells :func:`.postulates.phi_I0_fit` pools):

* **one fit per flow**: slope, and the fitted phi at the pooled median |I0| (``at_reference``: where
  the data are, unlike the intercept at |I0| = 0, an extrapolation);
* **the shared-line test**: for every pair of flows, the difference of their slopes and of their fitted
  phi at the reference, each with a block-bootstrap interval (frames resampled jointly: the flows are
  independent runs). The flows share one line when every interval holds 0; the intervals are at
  1 - 0.05 / m for m comparisons (Bonferroni), so that the test as a whole is at 95 %;
* **the fixed-intercept reading**: the slope of phi - 0.635 = b |I0| (the study's intercept imposed);
* **|I0| cutoffs**: the pooled slope over the cells with |I0| >= each of :data:`CUTOFFS`;
* **a binned fit**: the pooled cells in :data:`N_BINS` bins of equal count in |I0|, the line through the
  bins' mean phi (each bin one point: the many slow cells no longer outweigh the few fast ones).
"""

from __future__ import annotations

import itertools
from typing import Mapping

import numpy as np
import xarray as xr

from ..statistics.intervals import Estimate, block_bootstrap_sums, line_of, pair_sums
from .postulates import INSIDE_PHI, _phi_I0_rows
from .published import STUDY

__all__ = ["collapse_test", "collapse_record", "shared_line_verdict", "CUTOFFS", "N_BINS"]

CUTOFFS = (0.0, 0.01, 0.05)
N_BINS = 8
#: the test as a whole: its comparisons' intervals at 1 - (1 - LEVEL) / m
LEVEL = 0.95


def _pairs(rows: np.ndarray, keep=None) -> np.ndarray:
    """(n_frames, 5) :func:`pair_sums` of |I0| (x) and phi (y) of ``rows`` (frames, cells, 2: phi, |I0|),
    the pairs where ``keep`` (frames, cells) holds."""
    phi, i0 = rows[..., 0], rows[..., 1]
    if keep is not None:
        phi, i0 = np.where(keep, phi, np.nan), np.where(keep, i0, np.nan)
    return pair_sums(i0, phi)


def _line_and_reference(reference: float):
    """statistic(totals of one group's pair sums): the slope and the line's phi at |I0| = ``reference``."""
    def statistic(totals):
        slope, intercept = line_of(totals)
        return slope, slope * reference + intercept
    return statistic


def _difference(a: np.ndarray, b: np.ndarray, reference: float, n_boot: int, level: float, seed: int) -> list:
    """The slope and the phi at ``reference`` of flow a's line minus flow b's (:class:`Estimate` each), frames of
    the two flows resampled together (their first common frames)."""
    n_t = min(a.shape[0], b.shape[0])
    stacked = np.concatenate([a[:n_t], b[:n_t]], axis=1)
    sums = np.stack([_pairs(a[:n_t]), _pairs(b[:n_t])], axis=1)  # (frames, 2 flows, 5)

    def statistic(totals):
        (slope_a, at_a), (slope_b, at_b) = (_line_and_reference(reference)(totals[:, k]) for k in (0, 1))
        return slope_a - slope_b, at_a - at_b

    return block_bootstrap_sums(stacked, sums, statistic, n_boot=n_boot, level=level, seed=seed)


def _fixed_intercept_slope(phi0: float):
    """statistic(pair-sum totals): the slope of phi - ``phi0`` = slope |I0| (a line through (0, phi0))."""
    def statistic(totals):
        count, sx, sy, sxx, sxy = np.moveaxis(totals, -1, 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (np.where(sxx > 0, (sxy - phi0 * sx) / np.where(sxx > 0, sxx, 1.0), np.nan),)
    return statistic


def _bin_means_slope(totals):
    """statistic(pair-sum totals of each |I0| bin, (k, bins, 5)): the slope of the line through the bins'
    mean (|I0|, phi), the bins that hold a pair counted once each; NaN with fewer than 2."""
    count, sx, sy = totals[..., 0], totals[..., 1], totals[..., 2]
    full = count > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = np.where(full, sx / np.where(full, count, 1.0), 0.0), np.where(full, sy / np.where(full, count, 1.0), 0.0)
    f = full.astype(np.float64)
    means = np.stack([f.sum(-1), (f * mx).sum(-1), (f * my).sum(-1), (f * mx * mx).sum(-1), (f * mx * my).sum(-1)],
                     axis=-1)
    return (line_of(means)[0],)


def _holds_zero(e: Estimate) -> bool | None:
    if not (np.isfinite(e.low) and np.isfinite(e.high)):
        return None
    return bool(e.low <= 0.0 <= e.high)


def collapse_test(cells_by_flow: Mapping[str, xr.Dataset], norm: str = "frobenius", min_phi: float = INSIDE_PHI,
                  n_boot: int = 1000, seed: int = 0) -> dict:
    """The collapse of phi against |I0| across ``cells_by_flow`` (flow label: its steady window's cell
    fields), tested as the module says. Returns Estimates (and, per pair, whether each interval holds 0;
    ``shared``: True where every one does, False where one does not, None where one has no interval)."""
    rows = {k: _phi_I0_rows([ds], norm, min_phi) for k, ds in cells_by_flow.items()}
    pooled = _phi_I0_rows(list(cells_by_flow.values()), norm, min_phi)
    i0 = pooled[..., 1][np.isfinite(pooled[..., 0]) & np.isfinite(pooled[..., 1])]
    reference = float(np.median(i0)) if i0.size else np.nan
    out = {"norm": norm, "reference_I0": reference, "per_flow": {}, "pairs": []}
    for k, r in rows.items():
        slope, at = block_bootstrap_sums(r, _pairs(r), _line_and_reference(reference), n_boot=n_boot, seed=seed)
        out["per_flow"][k] = {"slope": slope, "at_reference": at, "n_cells": int(np.isfinite(r[..., 0] + r[..., 1]).sum())}
    pairs = list(itertools.combinations(rows, 2))
    level = 1.0 - (1.0 - LEVEL) / max(2 * len(pairs), 1)
    verdicts = []
    for a, b in pairs:
        entry = {"flows": (a, b), "level": level}
        for name, e in zip(("slope", "at_reference"), _difference(rows[a], rows[b], reference, n_boot, level, seed)):
            entry[name] = e
            entry[f"{name}_holds_zero"] = _holds_zero(e)
            verdicts.append(entry[f"{name}_holds_zero"])
        out["pairs"].append(entry)
    out["shared"] = None if (not pairs or None in verdicts) else all(verdicts)
    phi0 = STUDY["phi_I0_intercept"].value
    whole = _pairs(pooled)
    (fixed,) = block_bootstrap_sums(pooled, whole, _fixed_intercept_slope(phi0), n_boot=n_boot, seed=seed)
    out["fixed_intercept"] = {"phi0": phi0, "slope": fixed}
    out["cutoffs"] = {}
    for c in CUTOFFS:
        with np.errstate(invalid="ignore"):
            keep = pooled[..., 1] >= c
        (slope,) = block_bootstrap_sums(pooled, _pairs(pooled, keep), lambda t: (line_of(t)[0],), n_boot=n_boot,
                                        seed=seed)
        out["cutoffs"][c] = {"slope": slope, "n_cells": int(keep.sum())}
    edges = np.quantile(i0, np.linspace(0.0, 1.0, N_BINS + 1)) if i0.size else np.zeros(N_BINS + 1)
    with np.errstate(invalid="ignore"):
        which = np.clip(np.searchsorted(edges, np.nan_to_num(pooled[..., 1], nan=-np.inf), side="right") - 1, 0, N_BINS - 1)
    bins = np.stack([_pairs(pooled, which == k) for k in range(N_BINS)], axis=1)  # (frames, bins, 5)
    (binned,) = block_bootstrap_sums(pooled, bins, _bin_means_slope, n_boot=n_boot, seed=seed)
    out["binned"] = {"bins": N_BINS, "slope": binned}
    return out


def collapse_record(test: dict) -> dict:
    """:func:`collapse_test`'s result as plain JSON (Estimates as :func:`.records.estimate_dict`)."""
    from .records import estimate_dict  # noqa: PLC0415

    return {"norm": test["norm"], "reference_I0": test["reference_I0"], "shared": test["shared"],
            "per_flow": {k: {"slope": estimate_dict(v["slope"]), "at_reference": estimate_dict(v["at_reference"]),
                             "n_cells": v["n_cells"]} for k, v in test["per_flow"].items()},
            "pairs": [{"flows": list(p["flows"]), "level": p["level"],
                       **{k: estimate_dict(p[k]) for k in ("slope", "at_reference")},
                       **{f"{k}_holds_zero": p[f"{k}_holds_zero"] for k in ("slope", "at_reference")}}
                      for p in test["pairs"]],
            "fixed_intercept": {"phi0": test["fixed_intercept"]["phi0"],
                                "slope": estimate_dict(test["fixed_intercept"]["slope"])},
            "cutoffs": {f"{c:g}": {"slope": estimate_dict(v["slope"]), "n_cells": v["n_cells"]}
                        for c, v in test["cutoffs"].items()},
            "binned": {"bins": test["binned"]["bins"], "slope": estimate_dict(test["binned"]["slope"])}}


def shared_line_verdict(record: dict, label=lambda k: k) -> tuple[str, str]:
    """(verdict, table verdict) of :func:`collapse_record`'s test. A flow whose own slope's interval is
    wider than the slope (:func:`.reasons.is_wide`: its cells span too little |I0| to fix a line) agrees
    with any other flow, so it is named apart and left out of the test: the verdict is about the flows
    that fix their lines. The verdict starts with "holds", "fails" or "cannot tell"."""
    from .reasons import is_wide  # noqa: PLC0415

    loose = [k for k, v in record["per_flow"].items() if v["slope"]["value"] is None or is_wide(v["slope"])]
    firm = [k for k in record["per_flow"] if k not in loose]
    pairs = [p for p in record["pairs"] if p["flows"][0] in firm and p["flows"][1] in firm]
    apart = (f"; {', '.join(label(k) for k in loose)}: cannot tell (its slope's interval is wider than the slope)"
             if loose else "")
    if len(firm) < 2:
        text = (f"cannot tell at this size: fewer than two flows fix their line (the slope's interval narrower "
                f"than the slope){apart}")
        return text, text
    differing = [f"{label(p['flows'][0])} - {label(p['flows'][1])} {'slope' if name == 'slope' else 'level'}"
                 for p in pairs for name in ("slope", "at_reference") if p[f"{name}_holds_zero"] is False]
    unknown = any(p[f"{name}_holds_zero"] is None for p in pairs for name in ("slope", "at_reference"))
    names = ", ".join(label(k) for k in firm)
    if differing:
        text = "fails: " + "; ".join(differing) + " differ" + apart
        return text, "the flows do not share one line (next row)" + apart
    if unknown:
        text = "cannot tell at this size (a comparison without an interval)" + apart
        return text, text
    return (f"holds for {names}: every pair agrees in slope and in phi at the median |I0|{apart}",
            f"{names} share one line{apart}")
