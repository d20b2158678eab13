"""time_average(): fields of consecutive frames combined into one window's, each by its registry row's rule."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import xarray as xr

from .datasets import fields_dataset
from .principal import derive
from .registry import FIELD, PRIMARY

from ..errors import InputError

__all__ = ["time_average"]


def time_average(datasets: Sequence[xr.Dataset]) -> xr.Dataset:
    """Average consecutive measurements: tensors first, derived quantities after.

    Each measured field is combined by its registry row's window rule
    (:mod:`granel.measurement.registry`): phi, n_particles and T are averaged over the frames,
    T_kinetic, v0, L and the granular temperature over the frames in which they were measured, the
    fluctuations dv and dw as root mean squares over those frames; p, mu, D0, principal directions,
    angles and I0 are then derived from the averaged tensors, never averaged themselves.
    ``kinematics_valid`` holds 1 where L was measured in at least one frame; ``n_kinematic_frames``
    counts them.
    """
    datasets = list(datasets)
    if not datasets:
        raise InputError("time_average: no datasets given")
    first = datasets[0]
    for k, ds in enumerate(datasets[1:], start=1):
        if ds.sizes != first.sizes or not all(np.array_equal(ds[c].values, first[c].values) for c in ("x", "y", "z")):
            raise InputError(f"time_average: dataset {k} is on a different grid from dataset 0")
    stack = {name: np.stack([ds[name].values for ds in datasets]) for name in PRIMARY}
    with np.errstate(invalid="ignore"):
        n_kin = np.sum(stack["kinematics_valid"] > 0, axis=0)
        averaged = {name: COMBINE[FIELD[name].window](stack[name]) for name in PRIMARY}
    diameter, rho_s = first.attrs["diameter"], first.attrs["rho_s"]
    arrays = {**averaged, **derive(averaged["T"], averaged["L"], diameter, rho_s)}
    times = [float(ds.attrs["time"]) for ds in datasets]
    attrs = dict(first.attrs)
    attrs.update(time=float(np.mean(times)), time_first=times[0], time_last=times[-1], n_frames_averaged=len(datasets))
    out = fields_dataset(arrays, (first.x.values, first.y.values, first.z.values), attrs)
    out["n_particles"].attrs["long_name"] = "mean number of particles whose centres lie in the element"
    out["n_kinematic_frames"] = xr.Variable(("x", "y", "z"), n_kin.astype(np.int32), attrs={"units": "1", "long_name": "frames of the window in which L was measured"})
    return out


def _measured_in_any(a, axis: int = 0):
    return np.sum(a > 0, axis=axis) > 0


def _nanmean(a, axis: int = 0):
    """Mean over ``axis`` ignoring NaN; NaN where every entry is NaN (no warning)."""
    finite = np.isfinite(a)
    n = finite.sum(axis=axis)
    total = np.where(finite, a, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, total / np.where(n > 0, n, 1), np.nan)


#: how a window combines each measured field over the frames on ``axis`` (0: a stack of frames), by the
#: registry's rule (granel.measurement.registry); granel.study.windows combines many windows at once with it
COMBINE = {
    "mean": lambda a, axis=0: np.mean(a, axis=axis),
    "mean where measured": _nanmean,
    "measured in any": _measured_in_any,
    "rms where measured": lambda a, axis=0: np.sqrt(_nanmean(a * a, axis)),
}
