"""The split-bottom cell's shear zone measured on a run: slab by slab, the time-averaged sliding velocity
across the split and its error-function centre and width, each with a block-bootstrap interval over the
frames (:mod:`granel.validation.shear_zone` holds the kernels).

    from granel.validation import shear_zone_of_run
    with granel.load("split.h5") as run:
        zone = shear_zone_of_run(run)      # the scenario the run was simulated with gives V and the layers
    surface_width(zone)                    # the zone's width at the top slab: an Estimate (d)

The window defaults to the second half of the flow (the zone forms over a shear of a few); the record
also fits each half of the window alone, so that a zone still widening shows as two halves that differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..statistics.intervals import Estimate, block_bootstrap_sums
from .records import estimate_record, scenario_of_run
from .shear_zone import fit_erf, profile_edges, profile_sums

__all__ = ["ZoneRecord", "shear_zone_of_run", "surface_width", "SURFACE_QUANTILE"]

#: the free surface's height is read as this quantile of the mobile particles' heights, less a radius
SURFACE_QUANTILE = 0.99
N_BOOT = 1000


@dataclass
class ZoneRecord:
    """The shear zone of a split-bottom run over ``window`` (tau): per slab (centres ``z``, d) the
    error-function ``centre`` and ``width`` (d; Estimates) and the fit's rms residual in v_y / V; the
    time-averaged profile ``profile`` (n_slabs, n_bins: v_y / V, NaN in an empty bin) at ``x`` (d); the
    sliding ``speed`` (d/tau), the layer's ``height`` (d, its free surface above z = 0), ``halves``: the
    width of every slab fitted on each half of the window alone (two lists of values, d), and ``base``."""

    z: np.ndarray
    x: np.ndarray
    centre: list
    width: list
    rms: np.ndarray
    profile: np.ndarray
    speed: float
    height: float
    window: tuple[float, float]
    n_frames: int
    halves: tuple = field(default=((), ()))
    base: float = 0.0  #: d: the top of the held base (``geometry.rough_layer``): the sheared layer is height - base

    @property
    def sheared_depth(self) -> float:
        """The depth of the layer above the held base (d): the free surface's height less the base's."""
        return self.height - self.base

    def to_dict(self) -> dict:
        est = estimate_record
        return {"z": self.z.tolist(), "centre": [est(e) for e in self.centre], "width": [est(e) for e in self.width],
                "rms": self.rms.tolist(), "speed": self.speed, "height": self.height, "window": list(self.window),
                "n_frames": self.n_frames, "width_halves": [list(h) for h in self.halves], "base": self.base}


def _surface(run, picked, g) -> float:
    """The free surface's height (d): over up to 5 frames spread across the window, the median of the
    :data:`SURFACE_QUANTILE` quantile of the mobile grains' heights (not the held base's or walls'), less a
    radius."""
    tops = []
    for k in np.unique(np.linspace(0, len(picked) - 1, min(5, len(picked))).round().astype(int)):
        f = run[int(picked[k])]
        held = (f.x[:, 2] <= g.rough_layer) | (np.abs(f.x[:, 0]) >= 0.5 * g.width - g.rough_layer)
        tops.append(float(np.quantile(f.x[~held, 2], SURFACE_QUANTILE)) - float(np.median(f.radius)))
    return float(np.median(tops))


def _drive_of(run, scenario):
    return scenario_of_run(run, scenario, "split-bottom", "shear zone", "sliding speed and held layers",
                           "shear_zone_of_run", "split-bottom")


def shear_zone_of_run(run, scenario=None, window: tuple[float, float] | None = None, *, dx: float | None = None,
                      dz: float | None = None, n_boot: int = N_BOOT, level: float = 0.95) -> ZoneRecord:
    """The shear zone of ``run`` (a split-bottom run granel simulated, or any run with ``scenario``) over
    ``window`` (tau; default the second half of the flow's frames)."""
    from . import shear_zone as sz

    scenario = _drive_of(run, scenario)
    g = scenario.geometry
    times = np.asarray(run.times if hasattr(run, "times") else [f.time for f in run], dtype=float)
    flowing = times >= 0
    arrest = float(scenario.flow_protocol().arrest_at(scenario))
    sliding = flowing & (times <= arrest + 1e-9)  # the base slides from t = 0 until the arrest
    if sliding.sum() < 4:
        raise InputError(f"shear zone: the run has {int(sliding.sum())} frames with the base sliding; at least 4 "
                         "are needed")
    if window is None:
        t_end = float(times[sliding].max())
        window = (0.5 * t_end, t_end)
    elif window[0] < -1e-9 or window[1] > arrest + 1e-9:
        raise InputError(f"shear zone: the window {window[0]:g}-{window[1]:g} tau reaches beyond the sliding, 0 to "
                         f"{min(arrest, float(times.max())):g} tau (before t = 0 the layer settles; after the arrest "
                         "the base stands still)")
    picked = np.flatnonzero(sliding & (times >= window[0] - 1e-9) & (times <= window[1] + 1e-9))
    if len(picked) < 4:
        raise InputError(f"shear zone: {len(picked)} frames in the window {window[0]:g}-{window[1]:g} tau; at least "
                         "4 are needed (a longer window or more frequent snapshots)")
    height = _surface(run, picked, g)
    x_edges, z_edges = profile_edges(0.5 * g.width, g.rough_layer, height, dx or sz.PROFILE_DX, dz or sz.SLAB_DZ)
    sums = np.stack([profile_sums(f.x, f.v, x_edges, z_edges) for f in (run[int(k)] for k in picked)])
    x_centres = 0.5 * (x_edges[1:] + x_edges[:-1])
    speed = float(g.split_speed)
    n_slabs = sums.shape[1]

    def statistic(totals):  # (k, n_slabs, n_bins, 2) -> centres and widths of every slab
        centre, width, _ = fit_erf(totals, x_centres, speed)
        return tuple(centre[:, s] for s in range(n_slabs)) + tuple(width[:, s] for s in range(n_slabs))

    # the resamples' blocks are chosen on the series of each frame's mean sliding velocity in the zone
    # (|x| < 4 d): the slowest-decorrelating reading of the profile
    central = np.abs(x_centres) < 4.0
    series = sums[:, :, central, 1].sum(axis=(1, 2)) / np.maximum(sums[:, :, central, 0].sum(axis=(1, 2)), 1.0)
    estimates = block_bootstrap_sums(series, sums, statistic, n_boot=n_boot, level=level)
    total = sums.sum(axis=0)
    _, _, rms = fit_erf(total, x_centres, speed)
    with np.errstate(invalid="ignore", divide="ignore"):
        profile = np.where(total[..., 0] > 0, total[..., 1] / total[..., 0] / speed, np.nan)
    half = len(picked) // 2
    halves = tuple(tuple(float(v) for v in fit_erf(part.sum(axis=0), x_centres, speed)[1])
                   for part in (sums[:half], sums[half:]))
    return ZoneRecord(z=0.5 * (z_edges[1:] + z_edges[:-1]), x=x_centres, centre=estimates[:n_slabs],
                      width=estimates[n_slabs:], rms=np.asarray(rms), profile=profile, speed=speed, height=height,
                      window=(float(times[picked[0]]), float(times[picked[-1]])), n_frames=len(picked), halves=halves,
                      base=float(g.rough_layer))


def surface_width(zone: ZoneRecord) -> Estimate:
    """The zone's width at the top slab wholly inside the layer (its centre at least a slab below the
    surface): what Fenistein & van Hecke measure at the free surface."""
    ok = [k for k, z in enumerate(zone.z) if z <= zone.height - 1.0 and math.isfinite(zone.width[k].value)]
    if not ok:
        raise InputError("shear zone: no slab below the surface has a fitted width")
    return zone.width[ok[-1]]
