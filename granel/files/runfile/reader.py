"""Reading a run lazily (:func:`load`, :class:`Run`, :class:`RunView`)."""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Iterator, Sequence

import numpy as np

from ...model.frame import Box, Contacts, Frame

from ...errors import GranelError, InputError, RunFileError
from .index import _damage_report, _salvage_advice, _scan_index
from .schema import PRECISIONS, _check_format, _check_schema, _open_read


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

    @property
    def contact_counts(self) -> np.ndarray:
        """(n_frames,) int64: the frames' contact counts (walls included), from the index."""
        return self._index_column("contact_count")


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
    complete : bool or None
        Whether the writer finished and closed the run normally: False while it
        is written, and for a run whose writer was killed or stopped by an error
        (its frames are whole, but more were to follow); None for runs written
        before granel marked them.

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
            complete = attrs.get("complete")
            self.complete = None if complete is None else bool(complete)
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
