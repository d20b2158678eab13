"""Coaxiality of stress and deformation rate: statistics of the angle between principal axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..errors import InputError

__all__ = ["CoaxialityStats", "coaxiality", "coaxiality_vs_threshold"]


@dataclass(frozen=True)
class CoaxialityStats:
    """Distribution of the T0-D0 principal-axis angle over the selected elements.

    Angles in degrees, in [0, 90]. ``histogram`` counts elements in the bins
    ``bin_edges``; ``n_elements`` is the number selected (all times pooled).
    """

    threshold: float
    plane: str
    n_elements: int
    mean: float
    median: float
    std: float
    histogram: np.ndarray
    bin_edges: np.ndarray

    def __str__(self):
        return (
            f"coaxiality ({self.plane}, D0_norm > {self.threshold:g} /tau): "
            f"{self.n_elements} elements, mean {self.mean:.2f} deg, median {self.median:.2f} deg, std {self.std:.2f} deg"
        )


def coaxiality(ds: xr.Dataset, threshold: float = 0.0, plane: str = "3d", bins=18, where=None) -> CoaxialityStats:
    """Statistics of the angle between the principal directions of T0 and D0.

    Parameters
    ----------
    ds : Dataset from :func:`granel.measure` or :func:`granel.time_average`,
        optionally with a ``time`` dimension (all times pooled).
    threshold : float
        Only elements with ``D0_norm > threshold`` (1/tau) count, as the
        principal axes of a nearly rigid element are noise.
    plane : "3d" or "xz"
        The 3D angle (``coaxiality_angle``) or the angle in the x-z plane
        (``coaxiality_angle_xz``).
    bins : int or array of edges in degrees, for the histogram over [0, 90].
    where : boolean DataArray, optional
        A further selection (e.g. ``ds.p > 0.5`` or a region away from walls).
    """
    if plane not in ("3d", "xz"):
        raise InputError(f"plane must be '3d' or 'xz', got {plane!r}")
    if not np.isfinite(threshold) or threshold < 0:
        raise InputError(f"threshold on D0_norm must be a non-negative rate in 1/tau, got {threshold}")
    angle = ds["coaxiality_angle" if plane == "3d" else "coaxiality_angle_xz"]
    mask = (ds["D0_norm"] > threshold) & np.isfinite(angle)
    if where is not None:
        mask = mask & where
    values = angle.values[mask.values]
    hist, edges = np.histogram(values, bins=bins, range=(0.0, 90.0))
    if values.size == 0:
        mean = median = std = float("nan")
    else:
        mean, median, std = float(values.mean()), float(np.median(values)), float(values.std())
    return CoaxialityStats(float(threshold), plane, int(values.size), mean, median, std, hist, edges)


def coaxiality_vs_threshold(ds: xr.Dataset, thresholds, plane: str = "3d", where=None) -> list[CoaxialityStats]:
    """:func:`coaxiality` for each threshold: how the mean angle depends on the cut."""
    return [coaxiality(ds, float(t), plane=plane, where=where) for t in thresholds]
