"""Time windows of stored fields: the 20-snapshot windows of the coaxiality readings, tensors averaged first."""

from __future__ import annotations

import xarray as xr



__all__ = ["windowed"]

def windowed(fields: xr.Dataset, window: int, stride: int = 1) -> xr.Dataset | None:
    """Time averages of ``window`` consecutive records (tensors first), a new one every ``stride``."""
    from ..measurement import time_average

    from ..measurement.run import window_groups

    n = fields.sizes["time"]
    if window > n:
        return None
    if window == 1:
        return fields
    records = [fields.isel(time=k) for k in range(n)]
    for r in records:
        r.attrs["time"] = float(r.time)
    averaged = [time_average([records[k] for k in group]) for group in window_groups(range(n), window, stride)]
    return xr.concat(averaged, dim="time", coords="minimal", compat="override", combine_attrs="drop_conflicts")
