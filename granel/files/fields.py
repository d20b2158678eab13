"""Measured fields on disk: netCDF-4, one record per measured time, written as it goes.

The file is written under a temporary name of its own (``PATH.<pid>-<random>.part``,
see :mod:`granel.files.publish`) and synced after every record, and moved to
``PATH`` only when complete (marked by the global attribute ``complete = 1``),
so an interrupted measurement never replaces or damages an existing file, and
two measurements writing the same ``PATH`` never share a temporary file. The
``.part`` file an interruption leaves holds every record written before it and
opens with xarray like any other, but :func:`load_fields` refuses it as input.

Provenance (global attributes, see :func:`provenance`): the run file, its
``run_id``, the run frames measured (``run_frames``) and a SHA-256 of their
index rows (``run_index_sha256``), with the window settings, so that a command
given a fields file and a run can check that they belong together.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import netCDF4
import numpy as np
import xarray as xr

from ..errors import InputError, MissingInputError, OutputExistsError, RunFileError
from .publish import publish, temporary_beside

__all__ = ["FieldsWriter", "load_fields", "provenance", "particles_digest", "check_fields_match_run",
           "check_replaceable_netcdf"]

SOURCE = "granel measure"


def particles_digest(frame) -> str:
    """SHA-256 of a frame's particles: their ids and positions (which particles, and where), so that a run
    whose index agrees (times, counts, boxes) but whose particles differ is told apart."""
    h = hashlib.sha256()
    order = np.argsort(frame.ids, kind="stable")
    h.update(np.ascontiguousarray(frame.ids[order], dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(frame.x[order], dtype=np.float64).tobytes())
    return h.hexdigest()


def provenance(run, frames) -> dict:
    """Global attributes naming the run and the frames a fields file was measured from (in the order of its
    records), with a digest of the first frame's particles (:func:`particles_digest`)."""
    frames = np.asarray(frames, dtype=np.int64)
    return {
        "run_file": os.path.abspath(run.path),
        "run_id": run.run_id or "",
        "run_frames": frames,
        "run_index_sha256": run.index_digest(frames),
        "run_particles_sha256": particles_digest(run[int(frames[0])]) if frames.size else "",
    }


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
        if self.path.is_dir():
            raise InputError(f"{self.path} is a directory; give a file name for the fields (e.g. {self.path}/fields.nc)")
        if self.path.exists() and not overwrite:
            raise OutputExistsError(f"{self.path} exists; choose another output file or overwrite it")
        check_replaceable_netcdf(self.path, SOURCE)
        if not self.path.parent.exists():
            raise MissingInputError(f"the folder of {self.path} does not exist; create it first")
        self._overwrite = overwrite
        self.part: Path | None = None
        self._attrs = {k: _attr_value(v) for k, v in (attrs or {}).items()}
        self._nc = None
        self.n_records = 0

    def _create(self, ds: xr.Dataset):
        self.part = temporary_beside(self.path)
        nc = netCDF4.Dataset(self.part, "w", format="NETCDF4")
        # the measurement's own settings (element size after fitting to the period, d and rho_s of I0, ...)
        measured = {k: _attr_value(v) for k, v in ds.attrs.items() if k not in ("time", "time_first", "time_last")}
        nc.setncatts({**measured, **self._attrs, "Conventions": "CF-1.8", "source": SOURCE, "complete": 0})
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
        self._nc.setncattr("complete", 1)
        self._nc.close()
        self._nc = None
        publish(self.part, self.path, self._overwrite)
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


def netcdf_source(path) -> str | None:
    """The global ``source`` attribute of the netCDF file ``path`` ("granel measure", "granel tracers"),
    or None for a file that is not netCDF or has none."""
    try:
        with netCDF4.Dataset(path, "r") as nc:
            return getattr(nc, "source", None)
    except OSError:
        return None


def check_replaceable_netcdf(path, source: str) -> None:
    """Overwriting replaces only files of the same kind: refuse an existing ``path`` not written by ``source``."""
    if Path(path).exists() and netcdf_source(path) != source:
        raise OutputExistsError(f"{path} exists and is not a file written by {source}; overwrite replaces only "
                                "such files, so choose another output file")


#: what netCDF4 and HDF5 raise on a damaged file (a flipped byte in an attribute is an AttributeError)
NETCDF_ERRORS = (OSError, ValueError, RuntimeError, KeyError, AttributeError, IndexError, TypeError)


def read_netcdf(path, what: str, fix: str) -> xr.Dataset:
    """The netCDF file ``path`` read whole into memory; RunFileError naming it (``what``) and the fix
    when it cannot be read."""
    try:
        with xr.open_dataset(path, engine="netcdf4") as lazy:
            return lazy.load()
    except NETCDF_ERRORS as exc:
        raise RunFileError(f"{path}: cannot read it as a netCDF {what} ({type(exc).__name__}: {exc}); "
                           f"it is damaged or not a {what}; {fix}") from None


def load_fields(path) -> xr.Dataset:
    """Read a fields file written by ``granel measure`` (into memory, with xarray).

    Raises MissingInputError for no such file, and RunFileError for a file
    that is not netCDF, is damaged, or is the partial file of an interrupted
    measurement.
    """
    path = Path(path)
    if not path.exists():
        raise MissingInputError(f"{path}: no such fields file (measure a run into it first: granel.measurement.measure_run and granel.files.fields.FieldsWriter, or the measure command)")
    if path.is_dir():
        raise InputError(f"{path} is a directory, not a fields file; give the .nc file itself")
    with open(path, "rb") as f:
        magic = f.read(8)
    if not (magic.startswith(b"CDF") or magic == b"\x89HDF\r\n\x1a\n"):
        raise RunFileError(f"{path}: not a netCDF file, so not a fields file (granel measure writes them)")
    ds = read_netcdf(path, "fields file", "measure the run again")
    if ds.attrs.get("source") == SOURCE and int(ds.attrs.get("complete", 1)) != 1:
        raise RunFileError(f"{path} is the partial file of an interrupted measurement ({ds.sizes.get('time', 0)} "
                           "records); measure the run again, or open it with xarray directly to look at them")
    if "time" not in ds.dims:
        raise RunFileError(f"{path}: has no time dimension, so it is not a fields file written by granel measure")
    return ds


def check_fields_match_run(fields: xr.Dataset, run, what: str = "fields") -> np.ndarray:
    """The run frames that the records of ``fields`` were measured from, after checking they belong to ``run``.

    A fields file with provenance (written by ``granel measure`` from a run
    file) must name this run (its ``run_id``, where both have one) and the
    index rows of the frames it names must be the run's own (same times,
    particle and contact counts, boxes). Fields without provenance (built in
    memory) are matched to frames by time. Raises RunFileError otherwise.
    """
    where = fields.encoding.get("source", what)
    if "run_frames" in fields.attrs:
        frames = np.atleast_1d(np.asarray(fields.attrs["run_frames"], dtype=np.int64))
        stored_id = str(fields.attrs.get("run_id", ""))
        if stored_id and run.run_id and stored_id != run.run_id:
            raise RunFileError(f"{where} was measured from another run (run_id {stored_id}, from "
                               f"{fields.attrs.get('run_file', '?')}), not {run.path} (run_id {run.run_id}); "
                               "measure this run")
        if frames.size and (frames.min() < 0 or frames.max() >= len(run)):
            raise RunFileError(f"{where} names frames up to {int(frames.max())}, but {run.path} has {len(run)}; "
                               "it was measured from another run")
        if run.index_digest(frames) != str(fields.attrs.get("run_index_sha256", "")):
            raise RunFileError(f"{where} was measured from a run whose frames differ from those of {run.path} "
                               f"(times, particle counts or boxes); it comes from another run "
                               f"({fields.attrs.get('run_file', '?')}): measure this run")
        particles = str(fields.attrs.get("run_particles_sha256", ""))
        if particles and frames.size and particles_digest(run[int(frames[0])]) != particles:
            raise RunFileError(f"{where} was measured from a run with other particles than {run.path} (its frames' "
                               f"times, counts and boxes agree, its particles' ids or positions do not): it comes "
                               f"from another run ({fields.attrs.get('run_file', '?')}): measure this run")
        return frames
    times = np.asarray(run.times)
    idx = []
    for t in np.asarray(fields.time.values, dtype=np.float64):
        k = int(np.argmin(np.abs(times - t))) if len(times) else -1
        if k < 0 or abs(times[k] - t) > 1e-6 * max(1.0, abs(t)):
            raise RunFileError(f"{where} has a record at t = {t:g} tau with no frame of {run.path} at that time; "
                               "it was measured from another run, or with a time window")
        idx.append(k)
    return np.asarray(idx, dtype=np.int64)
