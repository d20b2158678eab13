"""The study's tests of continuum postulates, as numbers with honest intervals, from measured fields.

Each function takes fields (from :func:`granel.measure` over a run's frames, with a ``time``
dimension) restricted to the frames to use (a steady window, :mod:`granel.statistics.steady`), and returns
:class:`~granel.statistics.intervals.Estimate` values whose intervals come from a block bootstrap over time
(:func:`~granel.statistics.intervals.block_bootstrap`): frames and neighbouring cells are correlated, so whole
frames are resampled, in blocks longer than the correlation time.

* :func:`mu_inside` — is mu constant inside the packing (incipient yield everywhere)? Its median and
  5-95 % range (study: 0.2 to 0.6).
* :func:`mean_coaxiality` — the mean T0-D0 principal-direction angle above a |D0| threshold
  (study: about 12 degrees instantaneous, 6.7 with a 20-snapshot window, on 5d boxes).
* :func:`codirectionality` — the angle between T0 and D0 as tensors, arccos(T0:D0/(|T0||D0|)).
* :func:`phi_I0_fit` — phi against |I0| across flows: slope and intercept of phi = a + b |I0|, for a
  chosen norm of D0, and which reading of the study's printed fit the slope supports;
  :func:`I0_phi_fit` fits the other reading, |I0| = k (phi_0 - phi), as it is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import xarray as xr

from ..errors import InputError
from ..measurement.coaxiality import CoaxialityPlane
from ..statistics.intervals import (Estimate, block_bootstrap, block_bootstrap_line, block_bootstrap_mean,
                                   block_bootstrap_quantiles, tensor_angle)
from .published import STUDY

__all__ = ["mu_inside", "deformation_inside", "has_stress", "mean_coaxiality", "codirectionality", "PhiI0Fit", "phi_I0_fit", "I0_phi_fit",
           "inside_rows", "lode_by_state"]

#: cells count as inside the packing above this packing fraction
INSIDE_PHI = 0.5


def _frames(values: xr.DataArray) -> np.ndarray:
    """(n_time, n_cells) array of a field, time first."""
    if "time" not in values.dims:
        raise InputError("findings: expected fields with a time dimension (several frames)")
    other = [d for d in values.dims if d != "time"]
    return values.transpose("time", *other).values.reshape(values.sizes["time"], -1)


def _over_finite(reduce):
    """``reduce`` of the finite values of some frames' rows, NaN where there is none."""
    return lambda rows: float(reduce(rows)) if np.isfinite(rows).any() else np.nan


def _inside(fields: xr.Dataset, min_phi: float) -> np.ndarray:
    return _frames(fields["phi"]) > min_phi


def mu_inside(fields: xr.Dataset, min_phi: float = INSIDE_PHI, n_boot: int = 1000, seed: int = 0) -> dict:
    """Median and 5 %, 95 % quantiles of mu over the cells inside the packing (phi > ``min_phi``), all
    frames pooled, each with a block-bootstrap interval."""
    mu = np.where(_inside(fields, min_phi), _frames(fields["mu"]), np.nan)

    names = ("q05", "median", "q95")
    return dict(zip(names, block_bootstrap_quantiles(mu, (0.05, 0.5, 0.95), n_boot=n_boot, seed=seed)))


def deformation_inside(fields: xr.Dataset, threshold: float, min_phi: float = INSIDE_PHI, n_boot: int = 1000,
                       seed: int = 0) -> dict:
    """The kinematic statistics, which need no contact forces: the median |D0| (1/tau) over the cells
    inside the packing with a measured velocity gradient, and the fraction of them deforming (|D0| >
    ``threshold``), all frames pooled, each with a block-bootstrap interval."""
    d0 = np.where(_inside(fields, min_phi), _frames(fields["D0_norm"]), np.nan)

    with np.errstate(invalid="ignore"):
        deforming = np.where(np.isfinite(d0), (d0 > threshold).astype(np.float64), np.nan)
    (median,) = block_bootstrap_quantiles(d0, (0.5,), n_boot=n_boot, seed=seed)
    return {"D0_median": median,
            "deforming_fraction": block_bootstrap_mean(d0, deforming, n_boot=n_boot, seed=seed),
            "n_cell_values": int(np.isfinite(d0).sum())}


def has_stress(fields: xr.Dataset) -> bool:
    """Whether the fields hold a contact stress anywhere (a run without contacts measures T = 0, so no
    pressure, mu or T0)."""
    p = fields["p"].values
    return bool(np.any(np.isfinite(p) & (p != 0)))


def mean_coaxiality(fields: xr.Dataset, threshold: float, plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D,
                    n_boot: int = 1000, seed: int = 0) -> Estimate:
    """Mean T0-D0 principal-direction angle (degrees) over the elements with |D0| > ``threshold`` (1/tau),
    in the ``plane`` (a :class:`~granel.measurement.coaxiality.CoaxialityPlane` or its value)."""
    name = CoaxialityPlane.of(plane).field
    angle = np.where(_frames(fields["D0_norm"]) > threshold, _frames(fields[name]), np.nan)
    return block_bootstrap_mean(angle, n_boot=n_boot, seed=seed)


def codirectionality(fields: xr.Dataset, threshold: float, n_boot: int = 1000, seed: int = 0) -> dict:
    """Mean and standard deviation of arccos(T0:D0 / (|T0| |D0|)) (degrees, 0 to 180) over the elements
    with |D0| > ``threshold``, with block-bootstrap intervals."""
    t0 = fields["T0"].transpose("time", ..., "i", "j").values
    d0 = fields["D0"].transpose("time", ..., "i", "j").values
    angle = tensor_angle(t0, d0).reshape(fields.sizes["time"], -1)
    angle = np.where(_frames(fields["D0_norm"]) > threshold, angle, np.nan)

    return {"mean": block_bootstrap_mean(angle, n_boot=n_boot, seed=seed),
            "std": block_bootstrap(angle, _over_finite(np.nanstd), n_boot=n_boot, seed=seed)}


@dataclass(frozen=True)
class PhiI0Fit:
    """phi = intercept + slope |I0| over the cells inside the packing of several flows.

    ``norm``: "frobenius" (|I0| from |D0|) or "gamma_dot" (from sqrt(2 D0:D0)). ``reading``: which
    reading of the study's printed fit, |I0| = 0.123 (phi - 0.635), the slope is closer to (in log
    ratio): "phi = 0.635 - 0.123 |I0|" (slope -0.123) or "|I0| = 0.123 (0.635 - phi)" (slope
    -1/0.123 = -8.13).
    """

    norm: str
    slope: Estimate
    intercept: Estimate
    n_cells: int
    reading: str


def inside_rows(flows: Sequence[xr.Dataset], fields: Sequence[str], min_phi: float) -> np.ndarray:
    """(frames, cells of every flow, len(fields)): the ``fields`` of the cells inside the packing (phi >
    ``min_phi``; NaN elsewhere), the flows' first common frames, the flows' cells side by side."""
    n_t = min(f.sizes["time"] for f in flows)
    inside = [_inside(f, min_phi)[:n_t] for f in flows]
    return np.stack([np.concatenate([np.where(keep, _frames(f[name])[:n_t], np.nan) for f, keep in zip(flows, inside)],
                                    axis=1) for name in fields], axis=-1)


def _phi_I0_rows(flows: Sequence[xr.Dataset], norm: str, min_phi: float) -> np.ndarray:
    """(frames, cells of every flow, 2): phi and |I0| of the cells inside the packing (NaN elsewhere)."""
    if norm not in ("frobenius", "gamma_dot"):
        raise InputError(f"norm must be 'frobenius' or 'gamma_dot', got {norm!r}")
    if not flows:
        raise InputError("phi_I0_fit: no flows given")
    return inside_rows(flows, ("phi", "I0" if norm == "frobenius" else "I0_gamma"), min_phi)


def phi_I0_fit(flows: Sequence[xr.Dataset], norm: str = "frobenius", min_phi: float = INSIDE_PHI,
               n_boot: int = 1000, seed: int = 0) -> PhiI0Fit:
    """Fit phi against |I0| over the cells inside the packing of all ``flows`` together (fields of the
    same number of frames each, e.g. their steady windows); frames are resampled jointly across flows."""
    stacked = _phi_I0_rows(flows, norm, min_phi)
    b, a = block_bootstrap_line(stacked, stacked[..., 1], stacked[..., 0], n_boot=n_boot, seed=seed)
    printed = STUDY["phi_I0_slope"].value
    readings = {"phi = 0.635 - 0.123 |I0|": -printed, "|I0| = 0.123 (0.635 - phi)": -1.0 / printed}
    if np.isfinite(b.value) and b.value < 0:
        reading = min(readings, key=lambda r: abs(np.log(b.value / readings[r])))
    else:
        reading = "neither (the fitted slope is not negative)"
    n_cells = int(np.isfinite(stacked[..., 0] + stacked[..., 1]).sum())
    return PhiI0Fit(norm, b, a, n_cells, reading)


def I0_phi_fit(flows: Sequence[xr.Dataset], norm: str = "frobenius", min_phi: float = INSIDE_PHI,
               n_boot: int = 1000, seed: int = 0) -> dict:
    """The second reading of the study's fit as a regression of its own: |I0| = k (phi_0 - phi), |I0|
    regressed on phi over the same cells as :func:`phi_I0_fit`. Returns ``k`` and ``phi_0`` with
    block-bootstrap intervals (the two regressions differ where the data scatter: each reading is
    fitted the way it is written)."""
    stacked = _phi_I0_rows(flows, norm, min_phi)

    def k_and_phi_0(slope, intercept):
        with np.errstate(invalid="ignore", divide="ignore"):
            return -slope, np.where(slope != 0, -intercept / np.where(slope != 0, slope, 1.0), np.nan)

    k, phi_0 = block_bootstrap_line(stacked, stacked[..., 0], stacked[..., 1], k_and_phi_0, n_boot=n_boot, seed=seed)
    return {"k": k, "phi_0": phi_0}


def lode_by_state(fields, threshold: float, min_phi: float = INSIDE_PHI) -> dict[str, np.ndarray]:
    """The finite Lode parameters b of the stress (:func:`granel.statistics.intervals.lode_parameter` of -sym(T))
    in the elements inside the packing of one Dataset or several pooled, split into "flowing"
    (|D0| > ``threshold``, 1/tau) and "static"."""
    from ..statistics.intervals import lode_parameter

    parts = [fields] if isinstance(fields, xr.Dataset) else list(fields)
    b, inside, rate = [], [], []
    for ds in parts:
        dims = ds["T"].dims[:-2]
        b.append(lode_parameter(-ds["T"].transpose(..., "i", "j").values).ravel())
        inside.append((ds["phi"] > min_phi).transpose(*dims).values.ravel())
        rate.append(ds["D0_norm"].transpose(*dims).values.ravel())
    b, inside, rate = (np.concatenate(v) for v in (b, inside, rate))
    inside &= np.isfinite(b)
    return {"flowing": b[inside & (rate > threshold)], "static": b[inside & (rate <= threshold)]}
