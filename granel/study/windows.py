"""Time windows of stored fields: the 20-snapshot windows of the coaxiality readings, tensors averaged first."""

from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = ["windowed"]


def windowed(fields: xr.Dataset, window: int, stride: int = 1) -> xr.Dataset | None:
    """Time averages of ``window`` consecutive records (tensors first), a new one every ``stride``: each
    measured field combined by its registry rule (:func:`granel.measurement.time_average`'s), the derived
    fields derived again from the averaged T and L; every window at once. None where the fields hold fewer
    than ``window`` records; the fields themselves for a window of 1."""
    from ..measurement.averaging import COMBINE
    from ..measurement.datasets import fields_dataset
    from ..measurement.principal import derive
    from ..measurement.registry import FIELD, PRIMARY
    from ..measurement.run import window_groups

    n = fields.sizes["time"]
    if window > n:
        return None
    if window == 1:
        return fields
    starts = np.array([group[0] for group in window_groups(range(n), window, stride)])
    frames = starts[:, None] + np.arange(window)[None, :]  # (windows, frames of each)
    averaged = {}
    with np.errstate(invalid="ignore"):
        for name in PRIMARY:
            values = fields[name].transpose("time", "x", "y", "z", ...).values
            averaged[name] = COMBINE[FIELD[name].window](values[frames], axis=1)
        n_kin = np.sum(fields["kinematics_valid"].transpose("time", "x", "y", "z").values[frames] > 0, axis=1)
    arrays = {**averaged, **derive(averaged["T"], averaged["L"], fields.attrs["diameter"], fields.attrs["rho_s"])}
    attrs = {k: v for k, v in fields.attrs.items() if k not in ("time", "time_first", "time_last")}
    attrs["n_frames_averaged"] = window
    first = fields_dataset({k: v[0] for k, v in arrays.items()}, (fields.x.values, fields.y.values, fields.z.values),
                           attrs)
    out = xr.Dataset({name: (("time",) + first[name].dims, arrays[name].astype(first[name].dtype), first[name].attrs)
                      for name in first.data_vars}, coords=first.coords, attrs=attrs)
    out["n_kinematic_frames"] = xr.Variable(("time", "x", "y", "z"), n_kin.astype(np.int32),
                                            attrs={"units": "1", "long_name": "frames of the window in which L was measured"})
    out["n_particles"].attrs["long_name"] = "mean number of particles whose centres lie in the element"
    return out
