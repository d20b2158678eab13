"""Fields as an xarray Dataset: the registry's variables in its order, with their units, long names and
tensor dimensions, on the elements' centres (what :func:`~granel.measurement.fields.measure` and
:func:`~granel.measurement.averaging.time_average` return)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from .registry import FIELDS, VARIABLES

__all__ = ["fields_dataset"]

#: the tensor dimensions of each field beyond (x, y, z), from the registry
_DIMS = {f.name: f.dims for f in FIELDS if f.dims}


def _dataset(arrays: dict, centres, attrs: dict) -> xr.Dataset:
    x, y, z = centres
    data_vars = {}
    for name, values in arrays.items():
        dims = ("x", "y", "z") + _DIMS.get(name, ())
        units, description = VARIABLES[name]
        if values.dtype == bool:
            values = values.astype(np.int8)
        data_vars[name] = xr.Variable(dims, values, attrs={"units": units, "long_name": description})
    coords = {
        "x": ("x", x, {"units": "d", "long_name": "element centre x"}),
        "y": ("y", y, {"units": "d", "long_name": "element centre y"}),
        "z": ("z", z, {"units": "d", "long_name": "element centre z"}),
        "i": ("i", np.array(["x", "y", "z"])),
        "j": ("j", np.array(["x", "y", "z"])),
    }
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def _order(arrays: dict) -> dict:
    return {name: arrays[name] for name in VARIABLES if name in arrays}


def fields_dataset(arrays: dict, centres, attrs: dict) -> xr.Dataset:
    """The Dataset of ``arrays`` (field name -> values on the elements) in the registry's order, on the
    element ``centres`` (x, y, z), with ``attrs``."""
    return _dataset(_order(arrays), centres, attrs)
