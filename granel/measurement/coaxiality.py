"""Coaxiality of stress and deformation rate: statistics of the angle between principal axes.

The angle is read in one of two planes (:class:`CoaxialityPlane`): in 3D (the principal directions of
T0 and D0, ``coaxiality_angle``), or in the x-z plane of the flow (the major axes of the tensors' x-z
blocks, ``coaxiality_angle_xz``). Everything that names a plane (the study's readings, figures and
report) takes the typed value; its ``value`` ("3d", "xz") is what numbers.json's keys and file names
carry.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..errors import InputError

__all__ = ["CoaxialityPlane", "CoaxialityStats", "coaxiality", "coaxiality_vs_threshold"]


class CoaxialityPlane(enum.StrEnum):
    """The plane in which the T0-D0 principal-direction angle is read. A ``str`` (its value, "3d" or
    "xz"), so that it keys numbers.json and names files as the strings did."""

    THREE_D = "3d"
    XZ = "xz"

    @classmethod
    def of(cls, plane) -> CoaxialityPlane:
        """The plane ``plane`` names (a :class:`CoaxialityPlane` or its value); an :class:`InputError`
        for anything else."""
        try:
            return cls(plane)
        except ValueError:
            raise InputError(f"plane must be '3d' or 'xz', got {plane!r}") from None

    @property
    def components(self) -> tuple[int, ...]:
        """The tensor components the angle uses: all three axes, or x and z (the x-z block)."""
        return (0, 1, 2) if self is CoaxialityPlane.THREE_D else (0, 2)

    @property
    def field(self) -> str:
        """The measured field that holds the angle in this plane."""
        return "coaxiality_angle" if self is CoaxialityPlane.THREE_D else "coaxiality_angle_xz"

    @property
    def label(self) -> str:
        """How a title or an axis says the plane: "3D" or "x-z plane"."""
        return "3D" if self is CoaxialityPlane.THREE_D else "x-z plane"

    @property
    def short(self) -> str:
        """The plane in a legend: "3D" or "x-z"."""
        return "3D" if self is CoaxialityPlane.THREE_D else "x-z"

    @property
    def where(self) -> str:
        """The plane after "in": "in 3D" or "in the x-z plane"."""
        return "in 3D" if self is CoaxialityPlane.THREE_D else "in the x-z plane"

    @property
    def other(self) -> CoaxialityPlane:
        """The other plane."""
        return CoaxialityPlane.XZ if self is CoaxialityPlane.THREE_D else CoaxialityPlane.THREE_D


@dataclass(frozen=True)
class CoaxialityStats:
    """Distribution of the T0-D0 principal-axis angle over the selected elements.

    Angles in degrees, in [0, 90]. ``histogram`` counts elements in the bins
    ``bin_edges``; ``n_elements`` is the number selected (all times pooled).
    """

    threshold: float
    plane: CoaxialityPlane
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


def coaxiality(ds: xr.Dataset, threshold: float = 0.0, plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D,
               bins=18, where=None) -> CoaxialityStats:
    """Statistics of the angle between the principal directions of T0 and D0.

    Parameters
    ----------
    ds : Dataset from :func:`granel.measure` or :func:`granel.time_average`,
        optionally with a ``time`` dimension (all times pooled).
    threshold : float
        Only elements with ``D0_norm > threshold`` (1/tau) count, as the
        principal axes of a nearly rigid element are noise.
    plane : :class:`CoaxialityPlane` (or "3d", "xz")
        The 3D angle (``coaxiality_angle``) or the angle in the x-z plane
        (``coaxiality_angle_xz``).
    bins : int or array of edges in degrees, for the histogram over [0, 90].
    where : boolean DataArray, optional
        A further selection (e.g. ``ds.p > 0.5`` or a region away from walls).
    """
    plane = CoaxialityPlane.of(plane)
    if not np.isfinite(threshold) or threshold < 0:
        raise InputError(f"threshold on D0_norm must be a non-negative rate in 1/tau, got {threshold}")
    angle = ds[plane.field]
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


def coaxiality_vs_threshold(ds: xr.Dataset, thresholds, plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D,
                            where=None) -> list[CoaxialityStats]:
    """:func:`coaxiality` for each threshold: how the mean angle depends on the cut."""
    return [coaxiality(ds, float(t), plane=plane, where=where) for t in thresholds]
