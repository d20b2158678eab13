"""Coaxiality of stress and deformation rate: statistics of the angle between principal axes.

The study leaves open which axes it compares, so the angle is read four ways
(:class:`CoaxialityPlane`): the most tensile axis of T0 against D0's most extensional one in 3D
(``coaxiality_angle``); the most compressive axes of both in 3D (``coaxiality_angle_compressive``:
the study's "maximal" eigenvectors, compression counted positive as in its mu); those compressive 3D
axes projected on the x-z plane (``coaxiality_angle_projected``: the angle a drawing of the 3D axes
in the plane of the flow shows, as the study's fig. 4); and the major axes of the tensors' x-z blocks
(``coaxiality_angle_xz``). In 3D the tensile and the compressive pairs differ (where the intermediate
eigenvalue is near one end, its axis and that end's mix); in the x-z block they are one pair.
Everything that names a reading (the study's readings, figures and report) takes the typed value; its
``value`` ("3d", "3d_compressive", "projected", "xz") is what numbers.json's keys and file names carry.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import xarray as xr

from ..errors import InputError

__all__ = ["CoaxialityPlane", "CoaxialityStats", "coaxiality", "coaxiality_vs_threshold"]

#: reading -> (field, title label, legend label, "in ..." phrase)
_READING_WORDS = {
    "3d": ("coaxiality_angle", "3D, tensile axes", "3D tensile", "in 3D (tensile axes)"),
    "3d_compressive": ("coaxiality_angle_compressive", "3D, compressive axes", "3D compressive",
                       "in 3D (compressive axes)"),
    "projected": ("coaxiality_angle_projected", "compressive axes projected on x-z", "projected",
                  "between the compressive 3D axes projected on the x-z plane"),
    "xz": ("coaxiality_angle_xz", "x-z plane", "x-z", "in the x-z plane"),
}


class CoaxialityPlane(enum.StrEnum):
    """Which axes the T0-D0 principal-direction angle compares, and in which plane. A ``str`` (its
    value), so that it keys numbers.json and names files as strings did. The name is kept from when
    there were two readings (3D and x-z)."""

    THREE_D = "3d"  #: the most tensile T0 axis against the most extensional D0 axis, in 3D
    COMPRESSIVE = "3d_compressive"  #: the most compressive axes of T0 and D0, in 3D
    PROJECTED = "projected"  #: the most compressive 3D axes, projected on the x-z plane
    XZ = "xz"  #: the major axes of the tensors' x-z blocks

    @classmethod
    def of(cls, plane) -> CoaxialityPlane:
        """The reading ``plane`` names (a :class:`CoaxialityPlane` or its value); an :class:`InputError`
        for anything else."""
        try:
            return cls(plane)
        except ValueError:
            raise InputError(f"plane must be one of {', '.join(repr(p.value) for p in cls)}, got {plane!r}") from None

    @property
    def components(self) -> tuple[int, ...]:
        """The tensor components the angle uses: all three axes, or x and z."""
        return (0, 2) if self in (CoaxialityPlane.XZ, CoaxialityPlane.PROJECTED) else (0, 1, 2)

    @property
    def field(self) -> str:
        """The measured field that holds the angle in this reading."""
        return _READING_WORDS[self.value][0]

    @property
    def label(self) -> str:
        """How a title or an axis says the reading, e.g. "3D, tensile axes" or "x-z plane"."""
        return _READING_WORDS[self.value][1]

    @property
    def short(self) -> str:
        """The reading in a legend, e.g. "3D tensile" or "x-z"."""
        return _READING_WORDS[self.value][2]

    @property
    def where(self) -> str:
        """The reading after "the angle": "in 3D (tensile axes)", "in the x-z plane", ..."""
        return _READING_WORDS[self.value][3]

    @property
    def others(self) -> tuple[CoaxialityPlane, ...]:
        """The other readings, in their order."""
        return tuple(p for p in CoaxialityPlane if p is not self)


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
    plane : :class:`CoaxialityPlane` (or its value: "3d", "3d_compressive", "projected", "xz")
        Which axes the angle compares (the field :attr:`CoaxialityPlane.field` holds it).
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
