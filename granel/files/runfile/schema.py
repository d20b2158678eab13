"""The run file's format: its datasets, their precision and filters; opening, checking and creating files."""

from __future__ import annotations

import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass

import h5py
import numpy as np


from ..hdf5_safety import check_length, limit_read_attempts
from ...errors import InputError, MissingInputError, OutputExistsError, RunFileError


FORMAT = "granel-run"
FORMAT_VERSION = 1

#: Rows per chunk of the particle and contact datasets: a 100,000-particle
#: frame spans 4 chunks of each particle dataset and 8-9 of each contact
#: dataset (2.5 contacts per particle); 65,536 rows compresses no better.
CHUNK_ROWS = 32768
#: Rows per chunk of the (small, uncompressed) per-frame index datasets.
INDEX_CHUNK_ROWS = 1024
#: Raw-data chunk cache per dataset, large enough for one chunk of ``x``.
_CHUNK_CACHE_BYTES = 4 * 2**20
#: gzip (deflate) is in every HDF5 build, so any HDF5 reader can decode the
#: file; shuffle makes the float bytes compress ~10 % better; fletcher32
#: turns a damaged chunk into a read error instead of silent garbage.
_FILTERS = dict(compression="gzip", compression_opts=4, shuffle=True, fletcher32=True)

PRECISIONS = ("mixed", "double")
_F32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class _Field:
    """One dataset of the schema: rows are particles, contacts or frames."""

    name: str
    dtype: str
    tail: tuple[int, ...]
    units: str
    description: str


def _data_schema(precision: str) -> dict[str, tuple[_Field, ...]]:
    """The particle and contact datasets for ``precision``, by group."""
    low = "<f4" if precision == "mixed" else "<f8"
    if precision == "mixed":
        where = _Field("arm", "<f4", (3,), "d", "contact point minus the centre of particle i")
    else:
        where = _Field("point", "<f8", (3,), "d", "contact point")
    return {
        "particles": (
            _Field("id", "<i8", (), "1", "particle id, stable across frames"),
            _Field("x", "<f8", (3,), "d", "centre position"),
            _Field("v", low, (3,), "d/tau", "velocity"),
            _Field("omega", low, (3,), "1/tau", "angular velocity"),
            _Field("radius", "<f8", (), "d", "radius"),
            _Field("mass", "<f8", (), "m", "mass"),
        ),
        "contacts": (
            _Field("i", "<i4", (), "1", "row of the first particle within its frame"),
            _Field("j", "<i4", (), "1", "row of the second particle within its frame, -1 for a wall"),
            where,
            _Field("force", low, (3,), "m g", "force of the contact on particle i"),
        ),
    }


_INDEX = (
    _Field("time", "<f8", (), "tau", "simulated time of the frame"),
    _Field("particle_offset", "<i8", (), "1", "first row of the frame in particles/*"),
    _Field("particle_count", "<i8", (), "1", "number of particle rows of the frame"),
    _Field("contact_offset", "<i8", (), "1", "first row of the frame in contacts/*"),
    _Field("contact_count", "<i8", (), "1", "number of contact rows of the frame"),
    _Field("box_lo", "<f8", (3,), "d", "lower corner of the box"),
    _Field("box_hi", "<f8", (3,), "d", "upper corner of the box"),
)


def _fill(dtype: str):
    """Fill value of a dataset: NaN or the most negative integer, which no
    complete frame holds, so unwritten rows are recognisable."""
    return np.nan if dtype.startswith("<f") else np.iinfo(dtype).min


# ---------------------------------------------------------------------------
# Opening, creating and locking files
# ---------------------------------------------------------------------------


def _fapl() -> h5py.h5p.PropFAID:
    plist = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    plist.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    mdc, nslots, _, w0 = plist.get_cache()
    plist.set_cache(mdc, nslots, _CHUNK_CACHE_BYTES, w0)
    limit_read_attempts(plist)  # an SWMR writer retries damaged metadata as a reader does
    return plist


def _open_swmr_write(path: str) -> h5py.File:
    """Open an existing run for appending, directly in SWMR-write mode.

    Opening with ``ACC_SWMR_WRITE`` (rather than ``r+`` then
    ``swmr_mode = True``) leaves no instant at which the file is open for
    writing without SWMR ordering.
    """
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE, fapl=_fapl())
    return h5py.File(fid)


def _read_fapl() -> h5py.h5p.PropFAID:
    plist = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    mdc, nslots, _, w0 = plist.get_cache()
    plist.set_cache(mdc, nslots, _CHUNK_CACHE_BYTES, w0)
    limit_read_attempts(plist)
    return plist


def _open_read(path: str, tolerate_truncation: bool = False) -> h5py.File:
    """Open ``path`` read-only, as an SWMR reader where the file allows it.

    SWMR read mode is what makes a file whose writer is still running, or
    was killed, readable: HDF5 refuses a plain open of such a file ("file is
    already open for write"). Files without SWMR support (not granel runs)
    open the plain way so that the format check can say what they are.
    A truncated file is refused before HDF5 sees it (an SWMR reader would
    not notice, see :mod:`granel.files.hdf5_safety`), unless ``tolerate_truncation``
    (salvaging what can still be read).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MissingInputError(f"{path}: no such run file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a run file; give the run file (.h5) itself")
    try:
        is_hdf5 = h5py.is_hdf5(path)
        short = check_length(path)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not is_hdf5:
        raise RunFileError(
            f"{path}: not an HDF5 file; a granel run file is HDF5 written by granel.files.runfile.RunWriter"
        )
    if short and not tolerate_truncation:
        raise RunFileError(f"{path}: {short}; copy it again from its source, or copy the frames that can "
                           f"still be read into a new file with `granel check {path} --salvage NEW.h5`")
    try:
        fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=_read_fapl())
        return h5py.File(fid)
    except OSError as swmr_error:
        try:
            return h5py.File(path, "r", rdcc_nbytes=_CHUNK_CACHE_BYTES)
        except OSError as plain_error:
            raise RunFileError(
                f"{path}: cannot open the HDF5 file, it is damaged or not a granel run ({swmr_error}; "
                f"plain open: {plain_error})"
            ) from None


def _check_schema(f: h5py.File, path: str, precision: str) -> None:
    """Every dataset of the schema is there with its dtype and row shape."""
    groups = dict(_data_schema(precision), frames=_INDEX)
    for group, fields in groups.items():
        for fld in fields:
            where = f"{group}/{fld.name}"
            try:
                ds = f.get(where)
            except (KeyError, OSError, ValueError) as exc:
                raise RunFileError(f"{path}: dataset {where} cannot be opened ({exc}); the file is damaged") from None
            if not isinstance(ds, h5py.Dataset):
                raise RunFileError(
                    f"{path}: dataset {where} is missing; the file is damaged or was edited by hand "
                    f"(a granel run holds {', '.join(group + '/' + x.name for x in fields)})"
                )
            shape = ds.shape
            if shape is None or len(shape) != 1 + len(fld.tail) or tuple(shape[1:]) != fld.tail \
                    or ds.dtype != np.dtype(fld.dtype):
                raise RunFileError(
                    f"{path}: dataset {where} has shape {shape} and dtype {ds.dtype}, expected (N,)+{fld.tail} "
                    f"{np.dtype(fld.dtype)}; the file is damaged or was edited by hand"
                )


def _check_format(f: h5py.File, path: str) -> None:
    found = f.attrs.get("format")
    if found != FORMAT:
        raise RunFileError(
            f"{path}: an HDF5 file but not a granel run (root attribute 'format' is {found!r}, "
            f"expected {FORMAT!r}; run files are written by granel.files.runfile.RunWriter)"
        )
    version = int(f.attrs.get("format_version", -1))
    if version > FORMAT_VERSION:
        raise RunFileError(
            f"{path}: granel run format_version {version} is newer than this granel reads "
            f"({FORMAT_VERSION}); upgrade granel"
        )
    if version < 1:
        raise RunFileError(f"{path}: invalid granel run format_version {version}")


def _create_file(path: str, attrs: Mapping, precision: str) -> str:
    """Write an empty run with root ``attrs`` to a temporary file beside ``path``.

    Returns the temporary file's path; the caller fills it (or not) and moves
    it over ``path`` with :func:`os.replace`, so ``path`` never holds a
    half-created file. All datasets are created here because no object or
    attribute can be added once the file is in SWMR mode.
    """
    directory, name = os.path.split(os.path.abspath(path))
    tmp = os.path.join(directory, f".{name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    try:
        with h5py.File(tmp, "x", libver="latest") as f:
            for key, value in attrs.items():
                f.attrs[key] = value
            groups = dict(_data_schema(precision), frames=_INDEX)
            for group, fields in groups.items():
                g = f.create_group(group)
                for fld in fields:
                    if group == "frames":
                        opts = dict(chunks=(INDEX_CHUNK_ROWS,) + fld.tail)
                    else:
                        opts = dict(chunks=(CHUNK_ROWS,) + fld.tail, **_FILTERS)
                    ds = g.create_dataset(
                        fld.name,
                        shape=(0,) + fld.tail,
                        maxshape=(None,) + fld.tail,
                        dtype=fld.dtype,
                        fillvalue=_fill(fld.dtype),
                        **opts,
                    )
                    ds.attrs["units"] = fld.units
                    ds.attrs["description"] = fld.description
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return tmp


def check_replaceable(path: str) -> None:
    """Overwriting replaces run files only: refuse a file that is readable and something else."""
    try:
        is_hdf5 = h5py.is_hdf5(path)
    except OSError:
        is_hdf5 = False
    if not is_hdf5:
        raise OutputExistsError(f"{path} exists and is not a granel run file; overwrite replaces only run "
                                "files, so choose another name")
    try:
        with h5py.File(path, "r", locking=False) as f:
            found = f.attrs.get("format")
    except (OSError, KeyError):
        return  # an HDF5 file that cannot be read: a damaged run, which may be replaced
    if found != FORMAT:
        raise OutputExistsError(f"{path} exists and is an HDF5 file but not a granel run (a fields file?); "
                                "overwrite replaces only run files, so choose another name")
