"""Writing a run frame by frame (:class:`RunWriter`), crash-safe under HDF5 SWMR."""

from __future__ import annotations

import json
import math
import os
import uuid
import warnings
from collections.abc import Mapping
from datetime import datetime, timezone

import h5py
import numpy as np

from ...model.frame import Box, Frame
from ..publish import forget_temporary, kept_path, publish, temporary_beside
from ...errors import BusyError, GranelError, InputError, MissingInputError, OutputExistsError, RunFileError
from .index import _salvage_advice, _scan_index
from .lock import _Lock
from .reader import Run
from .schema import (CHUNK_ROWS, FORMAT, FORMAT_VERSION, PRECISIONS, _F32_MAX, _create_file, _open_read, _open_swmr_write,
                     check_replaceable)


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
    staged : bool
        With ``mode="w"``, write the run under an exclusive temporary name
        beside ``path`` (``PATH.<pid>-<token>.part``) and move it to ``path``
        only when the writer closes normally: an interrupted writer (killed,
        or an error in what it was given) never leaves a file at ``path``
        that looks whole, and an old file replaced with ``overwrite`` stays
        until the new one is finished. After an error the frames written
        before it are moved to ``path`` (marked incomplete) where no file is
        there, else kept at the temporary name; a warning says which. For
        imports and salvage; a simulation writes in place (``mode="a"``
        continues it).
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

    The root attribute ``complete`` is 0 while the run is written and 1 once
    the writer closed normally (``Run.complete``); a writer killed, or whose
    ``with`` block raised, leaves 0, and appending (``mode="a"``) sets it to 0
    again until it closes.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path, metadata=None, scenario_toml=None, precision=None, overwrite=False, mode="w",
                 staged=False):
        self.path = os.fspath(path)
        self._final: str | None = None  # a staged writer's destination (self.path is then its temporary)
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
        if staged:
            if mode != "w":
                raise RunFileError("staged=True writes a new run (mode='w'); appending (mode='a') continues a run "
                                   "in place")
            self._final, self.path = self.path, os.fspath(temporary_beside(self.path))  # exclusive, reserved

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
        self._mark_complete(False)  # being extended: not finished until this writer closes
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
        from ...code_version import code_version  # here, not at the top: granel/__init__ imports this module

        replace = self._overwrite or self._final is not None  # a staged writer replaces its own placeholder
        if os.path.exists(self.path) and not replace:
            raise OutputExistsError(f"{self.path} was created by another writer after this one started; not replacing it")
        attrs = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "granel_version": code_version(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "precision": self.precision,
            "periodic": np.asarray(periodic, dtype=bool),
            "metadata": self._metadata_json,
            "run_id": self.run_id,
            "complete": np.int8(0),
        }
        if self._scenario_toml is not None:
            attrs["scenario_toml"] = self._scenario_toml
        tmp = _create_file(self.path, attrs, self.precision)
        try:
            publish(tmp, self.path, replace, keep=False)  # an empty run: removed, not kept, when refused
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
        """Finish the run, mark it complete and close the file (an empty run
        if nothing was appended); a staged writer then moves it to its name.
        Closing twice is harmless."""
        self._finish(complete=True)

    def _mark_complete(self, complete: bool) -> None:
        if "complete" in self._file.attrs:  # runs written before granel marked them have no such attribute
            self._file.attrs.modify("complete", np.int8(complete))
            self._file.flush()

    def _finish(self, complete: bool) -> None:
        """Close the writer; ``complete`` False after an error: the run is left marked unfinished."""
        if self._closed:
            return
        self._closed = True
        if self._file is None and not complete:  # failed before the first frame: no (or the old) file
            if self._final is not None:
                os.unlink(self.path)
                forget_temporary(self.path)
            return
        try:
            if self._file is None:
                self._create(Box(lo=np.zeros(3), hi=np.ones(3)).periodic)  # granel.Box's default
            if complete:
                self._mark_complete(True)
            self._file.close()
        finally:
            if self._lock is not None:
                self._lock.release()
        if self._final is not None:
            self._publish_staged(complete)

    def _publish_staged(self, complete: bool) -> None:
        tmp, final = self.path, self._final
        if complete:
            try:
                publish(tmp, final, self._overwrite)  # refused (tmp kept, and named) if final appeared meanwhile
            except OutputExistsError:
                if os.path.exists(kept_path(tmp)):
                    self.path = kept_path(tmp)
                raise
            self.path = final
            return
        if not os.path.exists(final):  # an error mid-way: the frames before it, at the name, marked unfinished
            try:
                publish(tmp, final, False)
                self.path = final
            except OutputExistsError:  # publish kept them, renamed
                pass
        else:  # kept beside, for the user, under a name no later writer takes for a killed writer's
            try:
                os.rename(tmp, kept_path(tmp))
            except OSError:
                pass
            forget_temporary(tmp)
        if self.path != final and not os.path.exists(tmp) and os.path.exists(kept_path(tmp)):
            self.path = tmp = kept_path(tmp)
        where = (f"in {final}, marked incomplete" if self.path == final else
                 f"in {tmp}, marked incomplete; {final} is left as it was")
        warnings.warn(f"{final}: the writer stopped before finishing; the {self._n} frames written are {where}",
                      RuntimeWarning, stacklevel=3)

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._finish(complete=exc_type is None)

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
