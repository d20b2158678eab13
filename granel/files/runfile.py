"""The granel run file: a sequence of frames plus metadata in one HDF5 file.

A run is written frame by frame with :class:`RunWriter` and read lazily with
:func:`load`, which returns a :class:`Run` (a sequence of
:class:`granel.Frame`). The schema, the precision of each field and the
crash-safety protocol are documented in ``docs/runfile.md``; in short:

* particle rows of all frames are concatenated in ``particles/*``, contact
  rows in ``contacts/*``, and ``frames/*`` holds one index row per frame
  (time, row offsets and counts, box);
* each append writes the particle and contact rows, flushes, then extends
  the index and flushes again; a reader counts only index rows that are
  present in every index dataset and consistent with the data, so a frame
  being written is invisible;
* the writer holds the file in HDF5 SWMR mode (single writer, multiple
  readers), under which HDF5 orders its metadata writes so that the file on
  disk is readable at every instant: a writer killed with SIGKILL leaves
  every completed frame readable, and readers may follow a run as it grows.

Units are granel's (docs/physics.md): lengths in d, masses in m, times in tau.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import math
import os
import secrets
import uuid
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone

import h5py
import numpy as np

from ..model.frame import Box, Contacts, Frame

from .hdf5_safety import check_length, limit_read_attempts
from .publish import publish
from ..errors import BusyError, GranelError, InputError, MissingInputError, OutputExistsError, RunFileError

__all__ = ["FORMAT", "FORMAT_VERSION", "Run", "RunView", "RunWriter", "load"]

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


class _Lock:
    """An advisory ``flock`` on a run file, separate from HDF5's own.

    HDF5 drops its file lock once a file is in SWMR-write mode (so that
    readers can open it), and a killed writer leaves the file marked "open
    for write". This lock tells the two apart: a live writer holds it
    shared for its whole life (readers' HDF5 locks are shared too, so they
    are not blocked), and the process recovering a file takes it
    exclusively, which succeeds only when no writer or reader has the file
    open. The kernel releases it when the holder dies, even by SIGKILL.
    On file systems without ``flock`` the lock is a no-op.
    """

    def __init__(self, path: str):
        self._fd = os.open(path, os.O_RDONLY)

    def acquire(self, exclusive: bool) -> bool:
        """Take the lock without waiting; False if another process holds it."""
        try:
            fcntl.flock(self._fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                return False
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                raise
        return True

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


# ---------------------------------------------------------------------------
# The per-frame index
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Index:
    """The complete frames of a run, as read from ``frames/*``.

    ``rows[name]`` holds the index dataset ``name`` for the ``n`` intact
    frames; ``particle_end`` and ``contact_end`` are the first particle and
    contact rows after the last of them. ``damage`` describes index rows
    that are damaged (not the unfinished last row of an interrupted append,
    which is simply not a frame yet); ``n_rows`` counts the rows looked at.
    """

    n: int
    rows: dict[str, np.ndarray]
    particle_end: int
    contact_end: int
    damage: tuple[str, ...] = ()
    n_rows: int = 0


#: above this many index rows a damaged index is resolved greedily rather
#: than by the longest consistent chain (quadratic in the rows)
_CHAIN_MAX_ROWS = 20000


def _row_problems(rows: dict[str, np.ndarray], n_particle_rows: int, n_contact_rows: int) -> list[str | None]:
    """For every index row on its own: None if it is a possible frame, else what is wrong with it."""
    n = len(rows["time"])
    problems: list[str | None] = [None] * n
    checks = [
        (~np.isfinite(rows["time"]), "its time is not a finite number"),
        (~np.all(np.isfinite(rows["box_lo"]) & np.isfinite(rows["box_hi"]), axis=1), "its box is not finite"),
        (np.any(rows["box_hi"] <= rows["box_lo"], axis=1), "its box has hi <= lo"),
    ]
    for kind, n_data in (("particle", n_particle_rows), ("contact", n_contact_rows)):
        offset, count = rows[f"{kind}_offset"], rows[f"{kind}_count"]
        checks.append(((offset < 0) | (count < 0), f"its {kind} offset or count is negative (unwritten)"))
        checks.append(((offset >= 0) & (count >= 0) & (offset + count > n_data),
                       f"its {kind} rows end past the {n_data} stored {kind} rows"))
    for bad, why in checks:
        for k in np.flatnonzero(bad):
            if problems[k] is None:
                problems[k] = why
    return problems


def _has_fill(rows: dict[str, np.ndarray], k: int) -> bool:
    """Whether index row ``k`` still holds a fill value somewhere (its append was cut short)."""
    return any(np.any(np.isnan(v[k])) if v.dtype.kind == "f" else np.any(v[k] == np.iinfo(v.dtype).min)
               for v in rows.values())


def _consistent_chain(rows: dict[str, np.ndarray], usable: np.ndarray) -> np.ndarray:
    """The longest run of usable rows, in file order, whose times increase and
    whose particle and contact row ranges come one after the other."""
    time = rows["time"]
    p_off, c_off = rows["particle_offset"], rows["contact_offset"]
    p_end, c_end = p_off + rows["particle_count"], c_off + rows["contact_count"]
    n = len(time)
    if n > _CHAIN_MAX_ROWS:  # greedy: keep a row when it follows the last one kept
        kept, last = [], None
        for k in np.flatnonzero(usable):
            if last is None or (time[last] < time[k] and p_end[last] <= p_off[k] and c_end[last] <= c_off[k]):
                kept.append(k)
                last = k
        return np.asarray(kept, dtype=np.int64)
    length = np.zeros(n, dtype=np.int64)
    before = np.full(n, -1, dtype=np.int64)
    for k in np.flatnonzero(usable):
        fits = usable[:k] & (time[:k] < time[k]) & (p_end[:k] <= p_off[k]) & (c_end[:k] <= c_off[k])
        if fits.any():
            candidates = np.where(fits, length[:k], 0)
            j = int(np.argmax(candidates))
            length[k], before[k] = length[j] + 1, j
        else:
            length[k] = 1
    if not length.any():
        return np.zeros(0, dtype=np.int64)
    chain = [int(np.argmax(length))]
    while before[chain[-1]] >= 0:
        chain.append(int(before[chain[-1]]))
    return np.asarray(chain[::-1], dtype=np.int64)


def _ranges(numbers) -> str:
    """'0-4, 6, 8-10' for [0, 1, 2, 3, 4, 6, 8, 9, 10]."""
    numbers = [int(k) for k in numbers]
    parts, start = [], None
    for a, b in zip(numbers, numbers[1:] + [None]):
        start = a if start is None else start
        if b != a + 1:
            parts.append(str(start) if start == a else f"{start}-{a}")
            start = None
    return ", ".join(parts) if parts else "none"


def _scan_index(f: h5py.File) -> _Index:
    """Find the complete frames and any damage in the index.

    A frame is an index row that every index dataset holds, with no fill
    value, whose particle and contact rows exist, and which follows the
    previous frame (later time, later rows). The last row may be an append
    cut short (a fill value left in it, or not yet in every dataset): that is
    not a frame and not damage. Any other row that fails is damage: the
    frames are then the longest consistent sequence of rows, and the others
    are described in ``damage``.
    """
    frames = f["frames"]
    n = min(frames[fld.name].shape[0] for fld in _INDEX)
    rows = {fld.name: frames[fld.name][:n] for fld in _INDEX}
    n_particle_rows = min(ds.shape[0] for ds in f["particles"].values())
    n_contact_rows = min(ds.shape[0] for ds in f["contacts"].values())
    problems = _row_problems(rows, n_particle_rows, n_contact_rows)
    if n and problems[-1] is not None and _has_fill(rows, n - 1):
        n -= 1  # the last append was cut short
        rows = {name: value[:n] for name, value in rows.items()}
        problems = problems[:n]
    usable = np.array([p is None for p in problems], dtype=bool)
    p_end = rows["particle_offset"] + rows["particle_count"]
    c_end = rows["contact_offset"] + rows["contact_count"]
    in_order = np.ones(n, dtype=bool)
    in_order[1:] = ((rows["time"][1:] > rows["time"][:-1]) & (rows["particle_offset"][1:] >= p_end[:-1])
                    & (rows["contact_offset"][1:] >= c_end[:-1]))
    damage: tuple[str, ...] = ()
    if usable.all() and in_order.all():
        keep = np.arange(n)
    else:
        keep = _consistent_chain(rows, usable)
        dropped = np.setdiff1d(np.arange(n), keep)
        reasons: dict[str, list[int]] = {}
        for k in dropped:
            why = problems[k] or "its time or row ranges are out of order with the frames around it"
            reasons.setdefault(why, []).append(int(k))
        damage = tuple(f"index rows {_ranges(ks)}: {why}" for why, ks in reasons.items())
    rows = {name: np.ascontiguousarray(value[keep]) for name, value in rows.items()}
    for value in rows.values():
        value.flags.writeable = False
    n_frames = len(keep)
    if n_frames == 0:
        return _Index(0, rows, 0, 0, damage, n)
    return _Index(
        n_frames,
        rows,
        int(np.max(rows["particle_offset"] + rows["particle_count"])),
        int(np.max(rows["contact_offset"] + rows["contact_count"])),
        damage,
        n,
    )


def _salvage_advice(path: str) -> str:
    return f"`granel check {path} --salvage NEW.h5` copies the frames that can still be read into a new run file"


def _damage_report(path: str, index: _Index) -> str:
    return (f"{path} is damaged: {'; '.join(index.damage)}. {index.n} of its {index.n_rows} frames are intact "
            f"(granel.load(path, damaged='skip') reads them; `granel check {path} --salvage NEW.h5` copies "
            "them into a new run file)")


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"metadata: a {type(obj).__name__} is not JSON-serialisable")


def _encode_metadata(metadata) -> str:
    if metadata is None:
        return "{}"
    if not isinstance(metadata, Mapping):
        raise TypeError(f"metadata: expected a dict, got {type(metadata).__name__}")
    return json.dumps(dict(metadata), default=_json_default)


def _to_float32(name: str, value: np.ndarray) -> np.ndarray:
    if value.size and np.abs(value).max() > _F32_MAX:
        raise RunFileError(
            f"{name}: magnitude {np.abs(value).max():g} overflows float32 storage; "
            "write the run with precision='double'"
        )
    return value.astype(np.float32)


class RunWriter:
    """Append frames to a run file, safely against crashes.

    Parameters
    ----------
    path : str or path-like
        The run file.
    metadata : dict, optional
        Stored as JSON in the root attribute ``metadata`` (e.g. the scenario
        config). numpy scalars and arrays are converted to numbers and lists.
    scenario_toml : str, optional
        Stored verbatim in the root attribute ``scenario_toml``.
    precision : {"mixed", "double"}, optional
        ``"mixed"`` (the default for a new file): positions, radii, masses,
        times and boxes in float64; velocities, angular velocities, contact
        forces and contact points (as float32 offsets from particle i's
        centre) in float32, see ``docs/runfile.md`` for the tolerances.
        ``"double"``: everything in float64, bitwise round trip. With
        ``mode="a"`` the existing file's precision is kept; naming another
        is an error.
    overwrite : bool
        With ``mode="w"``, replace an existing file. The old file stays in
        place until the first frame (or :meth:`close`) replaces it whole.
    mode : {"w", "a"}
        ``"w"`` starts a new run. ``"a"`` continues an existing run after its
        last complete frame (or starts one if there is no file); a file left
        by a killed writer, which HDF5 will not open for writing again, is
        rebuilt from its complete frames first, with a warning. ``metadata``
        and ``scenario_toml``, where given, must match the stored ones.

    The file is created at the first :meth:`append`, because the run's
    periodicity (root attribute ``periodic``) comes from the first frame's
    box; every later frame must have the same. Closing a writer that has
    appended nothing writes an empty run whose ``periodic`` is the
    :class:`granel.Box` default, except when the ``with`` block raised:
    then no file is written (and an old one is not overwritten).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path, metadata=None, scenario_toml=None, precision=None, overwrite=False, mode="w"):
        self.path = os.fspath(path)
        if mode not in ("w", "a"):
            raise RunFileError(f"mode: expected 'w' (new run) or 'a' (append to a run), got {mode!r}")
        if precision is not None and precision not in PRECISIONS:
            raise RunFileError(f"precision: expected one of {PRECISIONS}, got {precision!r}")
        if scenario_toml is not None and not isinstance(scenario_toml, str):
            raise TypeError(f"scenario_toml: expected a str, got {type(scenario_toml).__name__}")
        self._metadata_json = _encode_metadata(metadata)
        self._metadata_given = metadata is not None
        self._overwrite = overwrite
        self._scenario_toml = scenario_toml
        self._file: h5py.File | None = None
        self._datasets: dict[str, dict[str, h5py.Dataset]] = {}
        self._lock: _Lock | None = None
        self._closed = False
        self._n = 0
        self._particle_end = 0
        self._contact_end = 0
        self._last_time = -math.inf
        self._periodic: np.ndarray | None = None
        #: names this run in the files made from it (fields, tracers, checkpoints); a run
        #: continued with mode="a" keeps its own (None for runs written before granel stored one)
        self.run_id: str | None = uuid.uuid4().hex
        directory = os.path.dirname(os.path.abspath(self.path))
        if not os.path.isdir(directory):
            raise MissingInputError(f"{self.path}: directory {directory} does not exist")
        if os.path.isdir(self.path):
            raise InputError(f"{self.path}: is a directory; give a file name for the run (e.g. {self.path}/run.h5)")
        if mode == "a" and os.path.exists(self.path):
            self._open_existing(precision)
        else:
            if mode == "w" and os.path.exists(self.path) and not overwrite:
                raise OutputExistsError(
                    f"{self.path} already exists; pass overwrite=True to replace it, "
                    "or mode='a' to append to it"
                )
            if mode == "w" and os.path.exists(self.path):
                check_replaceable(self.path)
            self.precision = precision or "mixed"

    # -- opening -----------------------------------------------------------

    def _open_existing(self, precision: str | None) -> None:
        """Open an existing run for appending, recovering it if a killed
        writer left it unopenable.

        The file is first read as a reader would (``Run``): a damaged file is
        refused before it is opened for writing, which HDF5 would mark in its
        superblock.
        """
        try:
            Run(self.path).close()
        except RunFileError as exc:
            raise RunFileError(f"cannot append: {exc}. The run is left as it is: appending to a damaged run "
                               "could drop the frames that follow the damage") from None
        try:
            f = _open_swmr_write(self.path)
        except OSError as exc:
            f = self._recover(exc)
        try:  # format, schema and index were checked by the read above
            self.precision = str(f.attrs["precision"])
            if precision is not None and precision != self.precision:
                raise RunFileError(
                    f"{self.path}: the run is stored with precision={self.precision!r}; "
                    f"cannot append with precision={precision!r}"
                )
            if self._metadata_given and json.loads(str(f.attrs["metadata"])) != json.loads(self._metadata_json):
                raise RunFileError(f"{self.path}: metadata differs from the metadata the run was started with")
            stored_toml = f.attrs.get("scenario_toml")
            if self._scenario_toml is not None and self._scenario_toml != stored_toml:
                raise RunFileError(f"{self.path}: scenario_toml differs from the one the run was started with")
            index = _scan_index(f)
            run_id = f.attrs.get("run_id")
            self.run_id = None if run_id is None else str(run_id)
        except GranelError:
            f.close()
            raise
        except (KeyError, OSError, ValueError, TypeError) as exc:
            f.close()
            raise RunFileError(f"{self.path}: cannot append, the run cannot be read ({exc}); "
                               f"{_salvage_advice(self.path)}") from None
        except BaseException:
            f.close()
            raise
        self._attach(f)
        self._n = index.n
        self._particle_end = index.particle_end
        self._contact_end = index.contact_end
        if index.n:
            self._last_time = float(index.rows["time"][-1])

    def _recover(self, open_error: OSError) -> h5py.File:
        """Rebuild a run that HDF5 will not open for writing from its
        complete frames, and open the rebuilt file."""
        lock = _Lock(self.path)
        try:
            if not lock.acquire(exclusive=True):
                raise BusyError(
                    f"{self.path}: cannot append, the file is open (by a writer or a reader, "
                    f"in this process or another); close it first ({open_error})"
                )
            # No other process has the file open, so its writer is dead.
            # Downgrade, so that HDF5's own shared lock below is granted.
            lock.acquire(exclusive=False)
            with _open_read(self.path) as src:  # checked by _open_existing's read: a granel run, intact
                index = _scan_index(src)
                attrs = dict(src.attrs)
                attrs["recovered"] = (
                    f"{datetime.now(timezone.utc).isoformat(timespec='seconds')}: "
                    f"rebuilt from {index.n} complete frames after the writer was killed"
                )
                tmp = _create_file(self.path, attrs, str(attrs["precision"]))
                try:
                    with h5py.File(tmp, "r+") as dst:
                        for group, end in (("particles", index.particle_end), ("contacts", index.contact_end)):
                            for name, ds in src[group].items():
                                _copy_rows(ds, dst[group][name], end)
                        for name, ds in src["frames"].items():
                            _copy_rows(ds, dst["frames"][name], index.n)
                    os.replace(tmp, self.path)
                except OSError as exc:
                    os.unlink(tmp)
                    raise RunFileError(f"{self.path}: cannot rebuild the run after its writer was killed "
                                       f"({exc}); {_salvage_advice(self.path)}") from None
                except BaseException:
                    os.unlink(tmp)
                    raise
        finally:
            lock.release()
        warnings.warn(
            f"{self.path}: the file was left open by a writer that did not close it (killed?) and "
            f"HDF5 will not reopen it for writing; rebuilt it from its {index.n} complete frames",
            RuntimeWarning,
            stacklevel=4,
        )
        return _open_swmr_write(self.path)

    def _create(self, periodic: np.ndarray) -> None:
        from .. import __version__  # here, not at the top: granel/__init__ imports this module

        if os.path.exists(self.path) and not self._overwrite:
            raise OutputExistsError(f"{self.path} was created by another writer after this one started; not replacing it")
        attrs = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "granel_version": __version__,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "precision": self.precision,
            "periodic": np.asarray(periodic, dtype=bool),
            "metadata": self._metadata_json,
            "run_id": self.run_id,
        }
        if self._scenario_toml is not None:
            attrs["scenario_toml"] = self._scenario_toml
        tmp = _create_file(self.path, attrs, self.precision)
        try:
            publish(tmp, self.path, self._overwrite)
        except OutputExistsError:
            os.unlink(tmp)
            raise OutputExistsError(f"{self.path} was created by another writer after this one started; "
                                    "not replacing it") from None
        self._attach(_open_swmr_write(self.path))

    def _attach(self, f: h5py.File) -> None:
        """Take ``f``, open in SWMR-write mode, as the file to append to."""
        self._file = f
        self._datasets = {group: dict(f[group].items()) for group in ("particles", "contacts", "frames")}
        self._periodic = np.asarray(f.attrs["periodic"], dtype=bool)
        self._lock = _Lock(self.path)
        if not self._lock.acquire(exclusive=False):
            self._lock.release()
            f.close()
            raise BusyError(f"{self.path}: another process is rebuilding this run")

    # -- writing -----------------------------------------------------------

    @property
    def n_frames(self) -> int:
        """Number of complete frames in the run."""
        return self._n

    @property
    def last_time(self) -> float | None:
        """Time of the last complete frame (tau), None for an empty run."""
        return self._last_time if self._n else None

    def append(self, frame: Frame) -> None:
        """Add ``frame`` at the end of the run.

        When this returns, the frame is on disk (in the operating system's
        cache) and readable by :func:`load`, also if the writing process is
        killed right after. A frame interrupted half-way is not seen.
        """
        if self._closed:
            raise RunFileError(f"{self.path}: the RunWriter is closed")
        if not isinstance(frame, Frame):
            raise TypeError(f"RunWriter.append: expected a granel.Frame, got {type(frame).__name__}")
        if not frame.time > self._last_time:
            raise RunFileError(
                f"frame time {frame.time!r} is not after the previous frame's time {self._last_time!r}; "
                "the times of a run must be strictly increasing"
            )
        if self._periodic is not None and not np.array_equal(frame.box.periodic, self._periodic):
            raise RunFileError(
                f"frame box periodic={frame.box.periodic.tolist()} differs from the run's "
                f"periodic={self._periodic.tolist()}"
            )
        if len(frame) >= 2**31:
            raise RunFileError(f"a frame of {len(frame)} particles is too large (contact rows are int32)")
        data = self._rows(frame)
        try:
            self._append_rows(frame, data)
        except GranelError:
            raise
        except (OSError, RuntimeError) as exc:
            if getattr(exc, "errno", None) is not None:
                raise  # the operating system's (no space, no permission): its own message says it
            raise RunFileError(
                f"{self.path}: cannot write the frame at t = {frame.time:g} tau ({exc}); the frames before it are "
                f"as they were. If the file is damaged, {_salvage_advice(self.path)}"
            ) from None

    def _append_rows(self, frame: Frame, data: dict) -> None:
        if self._file is None:
            self._create(frame.box.periodic)
        n_p, n_c = len(frame), len(frame.contacts)
        p0, c0 = self._chunk_start("particles", self._particle_end), self._chunk_start("contacts", self._contact_end)
        for group, start, count in (("particles", p0, n_p), ("contacts", c0, n_c)):
            for name, value in data[group].items():
                _write_rows(self._datasets[group][name], start, count, value)
        self._file.flush()
        k = self._n
        index = {
            "time": frame.time,
            "particle_offset": p0,
            "particle_count": n_p,
            "contact_offset": c0,
            "contact_count": n_c,
            "box_lo": frame.box.lo,
            "box_hi": frame.box.hi,
        }
        for name, value in index.items():
            ds = self._datasets["frames"][name]
            ds.resize(k + 1, axis=0)
            ds[k] = value
        self._file.flush()
        self._n += 1
        self._particle_end = p0 + n_p
        self._contact_end = c0 + n_c
        self._last_time = frame.time

    def _chunk_start(self, group: str, row: int) -> int:
        """The first chunk boundary of ``group``'s datasets at or after ``row``.

        Each frame starts a new chunk, so that the chunks of complete frames
        are written once and never again: rewriting a compressed chunk moves
        it, HDF5 does not reuse the space it leaves (a run of small frames
        would grow several times larger than its data), and a chunk that is
        never rewritten cannot be damaged by a later crash. The unused rows
        before a boundary hold the fill value and compress to almost nothing.
        """
        chunk = self._datasets[group]["id" if group == "particles" else "i"].chunks[0]
        return -(-row // chunk) * chunk

    def _rows(self, frame: Frame) -> dict[str, dict[str, np.ndarray]]:
        """The frame's rows, converted to the stored dtypes, by group."""
        c = frame.contacts
        if self.precision == "double":
            v, omega, force, where = frame.v, frame.omega, c.force, {"point": c.point}
        else:
            v = _to_float32("v", frame.v)
            omega = _to_float32("omega", frame.omega)
            force = _to_float32("contacts.force", c.force)
            where = {"arm": _to_float32("contacts.point", c.point - frame.x[c.i])}
        return {
            "particles": {
                "id": frame.ids,
                "x": frame.x,
                "v": v,
                "omega": omega,
                "radius": frame.radius,
                "mass": frame.mass,
            },
            "contacts": {"i": c.i.astype(np.int32), "j": c.j.astype(np.int32), **where, "force": force},
        }

    def close(self) -> None:
        """Finish the run and close the file (an empty run if nothing was
        appended). Closing twice is harmless."""
        if self._closed:
            return
        try:
            if self._file is None:
                self._create(Box(lo=np.zeros(3), hi=np.ones(3)).periodic)  # granel.Box's default
            self._file.close()
        finally:
            if self._lock is not None:
                self._lock.release()
            self._closed = True

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self._file is None:
            # Failed before the first frame: leave no (or the old) file.
            self._closed = True
        else:
            self.close()

    def __repr__(self):
        state = "closed" if self._closed else "open"
        return f"RunWriter({self.path!r}, {self._n} frames, precision={self.precision!r}, {state})"


def _write_rows(ds: h5py.Dataset, start: int, count: int, value: np.ndarray) -> None:
    """Make ``ds`` end with ``count`` rows from ``start`` on, set to ``value``.

    The dataset is cut or grown to ``start + count`` rows: any rows after
    the last complete frame are left-overs of an interrupted append.
    """
    ds.resize(start + count, axis=0)
    if count:
        ds[start : start + count] = value


def _copy_rows(src: h5py.Dataset, dst: h5py.Dataset, n: int, block: int = 8 * CHUNK_ROWS) -> None:
    """Copy the first ``n`` rows of ``src`` into ``dst``, ``block`` at a time."""
    dst.resize(n, axis=0)
    for start in range(0, n, block):
        stop = min(n, start + block)
        dst[start:stop] = src[start:stop]


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------


class _Frames(Sequence):
    """Shared sequence behaviour of :class:`Run` and :class:`RunView`:
    frames are addressed through ``_positions``, a range of frame numbers."""

    _run: "Run"
    _positions: range

    def __len__(self) -> int:
        return len(self._positions)

    def __getitem__(self, key):
        if isinstance(key, slice):
            return RunView(self._run, self._positions[key])
        try:
            k = self._positions[key]
        except IndexError:
            raise IndexError(f"frame {key} out of range for {len(self)} frames") from None
        except TypeError:
            raise TypeError(f"frames are indexed by int or slice, not {type(key).__name__}") from None
        return self._run._read(k)

    def __iter__(self) -> Iterator[Frame]:
        for k in self._positions:
            yield self._run._read(k)

    def _index_column(self, name: str) -> np.ndarray:
        pos = self._positions
        column = self._run._index.rows[name][np.arange(pos.start, pos.stop, pos.step)]
        column.flags.writeable = False
        return column

    @property
    def times(self) -> np.ndarray:
        """(n_frames,) float64: the frames' times, in tau."""
        return self._index_column("time")

    @property
    def particle_counts(self) -> np.ndarray:
        """(n_frames,) int64: the frames' particle counts, from the index (no frame is read)."""
        return self._index_column("particle_count")


class Run(_Frames):
    """A run file opened for reading: a lazy sequence of :class:`granel.Frame`.

    ``run[k]`` reads frame ``k`` (negative ``k`` counts from the end) and only
    its rows; ``run[a:b:c]`` is a :class:`RunView` of the same frames without
    reading any; iteration reads one frame at a time.

    Attributes
    ----------
    path : str
    times : (n_frames,) float64
        Frame times, in tau.
    metadata : dict
        The JSON metadata given to the writer (a fresh copy per access).
    scenario_toml : str or None
    periodic : (3,) bool
        Periodicity of the box along x, y, z, the same for every frame.
    precision : str
        ``"mixed"`` or ``"double"``, see :class:`RunWriter`.
    granel_version, created : str
        The writer's granel version and the file's creation time (UTC, ISO 8601).

    A run being written by another process (or left by a killed writer)
    shows the frames complete when it was opened; :meth:`refresh` looks for
    newer ones.
    """

    def __init__(self, path, damaged: str = "raise"):
        if damaged not in ("raise", "skip"):
            raise InputError(f"damaged: expected 'raise' or 'skip', got {damaged!r}")
        self.path = os.fspath(path)
        self._damaged = damaged
        self._file = _open_read(self.path, tolerate_truncation=damaged == "skip")
        try:
            _check_format(self._file, self.path)
            attrs = self._file.attrs
            self.precision = str(attrs["precision"])
            if self.precision not in PRECISIONS:
                raise RunFileError(f"{self.path}: root attribute precision is {self.precision!r}, not one of {PRECISIONS}")
            self.periodic = np.asarray(attrs["periodic"], dtype=bool).reshape(-1)
            if self.periodic.shape != (3,):
                raise RunFileError(f"{self.path}: root attribute periodic holds {self.periodic.size} flags, not 3")
            self.periodic.flags.writeable = False
            self._metadata_json = str(attrs["metadata"])
            json.loads(self._metadata_json)
            toml = attrs.get("scenario_toml")
            self.scenario_toml = None if toml is None else str(toml)
            self.granel_version = str(attrs["granel_version"])
            self.created = str(attrs["created"])
            run_id = attrs.get("run_id")
            self.run_id = None if run_id is None else str(run_id)
            _check_schema(self._file, self.path, self.precision)
            self._datasets = {group: dict(self._file[group].items()) for group in ("particles", "contacts", "frames")}
            self._index = _scan_index(self._file)
        except GranelError:
            self._file.close()
            raise
        except (KeyError, OSError, ValueError, TypeError) as exc:
            self._file.close()
            raise RunFileError(f"{self.path}: the run's header cannot be read ({type(exc).__name__}: {exc}); "
                               "the file is damaged") from None
        except BaseException:
            self._file.close()
            raise
        if self._index.damage:
            if damaged == "raise":
                self._file.close()
                raise RunFileError(_damage_report(self.path, self._index))
            warnings.warn(_damage_report(self.path, self._index), RuntimeWarning, stacklevel=3)

    @property
    def damage(self) -> tuple[str, ...]:
        """What is damaged in the index (empty for an intact run); only a run
        opened with ``damaged='skip'`` can have any."""
        return self._index.damage

    @property
    def _run(self) -> "Run":
        return self

    @property
    def _positions(self) -> range:
        return range(self._index.n)

    @property
    def metadata(self) -> dict:
        return json.loads(self._metadata_json)

    def index_digest(self, frames=None) -> str:
        """SHA-256 (hex) of the index rows of ``frames`` (default all): their times,
        particle and contact counts and boxes. Files made from a run store it, so
        that they can be checked against the run they are given with."""
        rows = self._index.rows
        frames = np.arange(self._index.n) if frames is None else np.asarray(frames, dtype=np.int64)
        digest = hashlib.sha256()
        for name in ("time", "particle_count", "contact_count", "box_lo", "box_hi"):
            digest.update(np.ascontiguousarray(rows[name][frames]).tobytes())
        return digest.hexdigest()

    def refresh(self) -> int:
        """Pick up frames completed since the run was opened (or last
        refreshed) by a writer in another process; returns the new length."""
        if self._file.swmr_mode:
            for group in self._datasets.values():
                for ds in group.values():
                    ds.refresh()
        index = _scan_index(self._file)
        if index.damage and self._damaged == "raise":
            raise RunFileError(_damage_report(self.path, index))
        self._index = index
        return self._index.n

    def _read(self, k: int) -> Frame:
        """Frame number ``k`` (0 <= k < len), read from the file."""
        if not self._file:
            raise RunFileError(f"{self.path}: the run is closed")
        try:
            return self._read_rows(k)
        except GranelError as exc:
            reason = f"holds invalid data ({exc})"
        except (OSError, KeyError, ValueError, TypeError, IndexError) as exc:
            reason = f"cannot be read ({exc})"
        error = RunFileError(f"{self.path}: frame {k} {reason}; the file is damaged: "
                             f"{_salvage_advice(self.path)} (`granel check` alone lists them)")
        error.reason = reason  # for granel check's report
        raise error

    def _read_rows(self, k: int) -> Frame:
        rows = self._index.rows
        p = slice(int(rows["particle_offset"][k]), int(rows["particle_offset"][k] + rows["particle_count"][k]))
        c = slice(int(rows["contact_offset"][k]), int(rows["contact_offset"][k] + rows["contact_count"][k]))
        part, cont = self._datasets["particles"], self._datasets["contacts"]
        x = part["x"][p]
        i = cont["i"][c].astype(np.int64)
        if "point" in cont:
            point = cont["point"][c]
        else:
            point = x[i] + cont["arm"][c].astype(np.float64)
        return Frame(
            time=rows["time"][k],
            ids=part["id"][p],
            x=x,
            v=part["v"][p],
            omega=part["omega"][p],
            radius=part["radius"][p],
            mass=part["mass"][p],
            box=Box(rows["box_lo"][k], rows["box_hi"][k], self.periodic),
            contacts=Contacts(i, cont["j"][c], point, cont["force"][c]),
        )

    def close(self) -> None:
        """Close the file; frames already read stay valid."""
        self._file.close()

    def __enter__(self) -> "Run":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self):
        span = f", t={self.times[0]:g}..{self.times[-1]:g}" if len(self) else ""
        return f"Run({self.path!r}, {len(self)} frames{span}, precision={self.precision!r})"


class RunView(_Frames):
    """Some frames of a :class:`Run` (``run[a:b:c]``), read lazily like the
    run itself, valid while the run is open.

    Attributes
    ----------
    run : Run
        The run the frames come from.
    positions : range
        The frames' numbers in ``run``.
    times : (n,) float64
    """

    def __init__(self, run: Run, positions: range):
        self._run = run
        self._positions = positions

    @property
    def run(self) -> Run:
        return self._run

    @property
    def positions(self) -> range:
        return self._positions

    def __repr__(self):
        return f"RunView({self._run.path!r}, frames {self._positions})"


def load(path, damaged: str = "raise") -> Run:
    """Open the run file ``path`` for reading (see :class:`Run`).

    Raises :class:`~granel.errors.MissingInputError` (a FileNotFoundError) if
    there is no such file, and :class:`~granel.errors.RunFileError` (a
    ValueError) if it is not HDF5, not a granel run, or damaged. With
    ``damaged="skip"`` a damaged run (a damaged index, a truncated file) opens
    with its intact frames only and a warning; ``run.damage`` says what was
    left out. A frame whose data is damaged raises RunFileError when read.
    """
    return Run(path, damaged=damaged)
