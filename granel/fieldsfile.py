"""Measured fields on disk: netCDF-4, one record per measured time, written as it goes.

The file is written under a temporary name (``PATH.part``) and synced after
every record, and renamed to ``PATH`` only when complete, so an interrupted
measurement never replaces or damages an existing file; the ``.part`` file
it leaves holds every record written before the interruption and opens
with xarray like any other.
"""

from __future__ import annotations

import os
from pathlib import Path

import netCDF4
import numpy as np
import xarray as xr

from .errors import InputError, MissingInputError, OutputExistsError

__all__ = ["FieldsWriter", "load_fields"]


class FieldsWriter:
    """Append measured Datasets (one time each) to a netCDF-4 file with an unlimited ``time`` dimension.

    Parameters
    ----------
    path : output file (``.nc``).
    attrs : global attributes (e.g. the run file, grid and window settings).
    overwrite : replace an existing ``path`` when the new file is complete.
    """

    def __init__(self, path, attrs=None, overwrite=False):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise OutputExistsError(f"{self.path} exists; choose another output file or overwrite it")
        if not self.path.parent.exists():
            raise MissingInputError(f"the folder of {self.path} does not exist; create it first")
        self.part = self.path.with_name(self.path.name + ".part")
        self._attrs = {k: _attr_value(v) for k, v in (attrs or {}).items()}
        self._nc = None
        self.n_records = 0

    def _create(self, ds: xr.Dataset):
        nc = netCDF4.Dataset(self.part, "w", format="NETCDF4")
        # the measurement's own settings (element size after fitting to the period, d and rho_s of I0, ...)
        measured = {k: _attr_value(v) for k, v in ds.attrs.items() if k not in ("time", "time_first", "time_last")}
        nc.setncatts({**measured, **self._attrs, "Conventions": "CF-1.8", "source": "granel measure"})
        nc.createDimension("time", None)
        for dim in ("x", "y", "z"):
            nc.createDimension(dim, ds.sizes[dim])
            var = nc.createVariable(dim, "f8", (dim,))
            var[:] = ds[dim].values
            var.setncatts(ds[dim].attrs)
        for dim in ("i", "j"):
            nc.createDimension(dim, 3)
            var = nc.createVariable(dim, str, (dim,))
            for k, name in enumerate(("x", "y", "z")):
                var[k] = name
        t = nc.createVariable("time", "f8", ("time",))
        t.setncatts({"units": "tau", "long_name": "simulated time (mean over the window when averaged)"})
        for name in ("time_first", "time_last"):
            v = nc.createVariable(name, "f8", ("time",))
            v.setncatts({"units": "tau", "long_name": f"{name.replace('_', ' ')} frame of the window"})
        for name, da in ds.data_vars.items():
            dtype = "f8" if np.issubdtype(da.dtype, np.floating) else ("i4" if da.dtype.itemsize >= 4 else "i1")
            var = nc.createVariable(
                name, dtype, ("time",) + da.dims, zlib=True, complevel=4, shuffle=True,
                fill_value=np.nan if dtype == "f8" else None,
            )
            var.setncatts(da.attrs)
        self._nc = nc
        self._names = list(ds.data_vars)

    def append(self, ds: xr.Dataset) -> None:
        """Write one measured time; the record is on disk when this returns."""
        if self._nc is None:
            self._create(ds)
        elif list(ds.data_vars) != self._names:
            raise InputError("FieldsWriter.append: this dataset's variables differ from the first one's")
        k = self.n_records
        nc = self._nc
        nc["time"][k] = float(ds.attrs["time"])
        nc["time_first"][k] = float(ds.attrs.get("time_first", ds.attrs["time"]))
        nc["time_last"][k] = float(ds.attrs.get("time_last", ds.attrs["time"]))
        for name in self._names:
            nc[name][k] = ds[name].values
        nc.sync()
        self.n_records += 1

    def close(self) -> Path:
        """Finish the file and move it to its final name; returns the path."""
        if self._nc is None:
            raise InputError(f"no fields were written to {self.path}: the frame selection was empty")
        self._nc.close()
        self._nc = None
        os.replace(self.part, self.path)
        return self.path

    def abort(self) -> None:
        """Close without renaming: the ``.part`` file keeps the records written so far."""
        if self._nc is not None:
            self._nc.close()
            self._nc = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def _attr_value(v):
    if isinstance(v, (list, tuple)):
        return np.asarray(v)
    if isinstance(v, bool):
        return int(v)
    if v is None:
        return ""
    return v


def load_fields(path) -> xr.Dataset:
    """Open a fields file written by ``granel measure`` (lazily, with xarray)."""
    path = Path(path)
    if not path.exists():
        raise MissingInputError(f"{path}: no such fields file (measure a run into it first: granel.pipeline.measure_run and granel.fieldsfile.FieldsWriter, or the measure command)")
    return xr.open_dataset(path)
