"""measure(): one frame on a grid of granular elements -> xarray.Dataset; :class:`Measurement`: every element
size of a frame from one pass, and of a run's frames window by window (through the one loop,
:func:`granel.measurement.run.measure_windows`), of which :func:`measure_run` is the face at one size."""

from __future__ import annotations

import copy
import dataclasses
from typing import Iterator, Sequence

import numpy as np
import xarray as xr

from ..model.frame import Frame
from .datasets import fields_dataset
from .elements import block_sums, cell_sums, intensive_fields
from .grid import DEFAULT_CELL, CellGrid
from .packing import cell_volumes
from .principal import derive
from .run import measure_windows, window_groups

from ..errors import InputError

__all__ = ["measure", "measure_run", "Measurement"]


def _material_scales(frame: Frame, diameter, rho_s):
    if diameter is None:
        diameter = 2.0 * float(np.mean(frame.radius)) if len(frame) else 1.0
    if rho_s is None:
        r = frame.radius
        rho_s = float(np.mean(frame.mass / (r * r * r))) * 3.0 / (4.0 * np.pi) if len(frame) else 6.0 / np.pi
    if not (np.isfinite(diameter) and diameter > 0):
        raise InputError(f"diameter must be a positive number of d, got {diameter}")
    if not (np.isfinite(rho_s) and rho_s > 0):
        raise InputError(f"rho_s must be a positive density in m/d^3, got {rho_s}")
    return float(diameter), float(rho_s)


def measure(
    frame: Frame,
    grid: CellGrid,
    *,
    block=None,
    block_stride=None,
    diameter: float | None = None,
    rho_s: float | None = None,
    min_particles: int = 4,
    threads: int | None = None,
) -> xr.Dataset:
    """Measure the granular elements of one frame.

    Parameters
    ----------
    frame : Frame
    grid : CellGrid
        The cells (default element 2.5d x 8d x 2.5d).
    block : 3 ints, optional
        Measure larger elements made of ``block`` cells, e.g. ``(2, 1, 2)``
        for the study's 5d x 8d x 5d boxes: stress and packing fraction are
        the volume-weighted means over the block's cells, the velocity
        gradient is refitted on all the block's particles.
    block_stride : 3 ints, optional
        Step between blocks in cells (default: ``block``, non-overlapping;
        ``(1, 1, 1)`` for overlapping blocks on every interior cell vertex).
    diameter, rho_s : float, optional
        Particle diameter (d) and solid density (m/d^3) used in I0;
        default: the frame's mean diameter and mean particle density.
    min_particles : int
        Fewest particles for a velocity-gradient fit (at least 4).
    threads : int, optional
        Threads for the per-cell sums (default: every core this process may use). The result is
        bitwise the same for any number.

    Returns
    -------
    xarray.Dataset with dims (x, y, z) for the element centres and (i, j)
    for tensor components; the variables of ``VARIABLES``, each with
    ``units`` and ``long_name`` attributes.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"measure: expected a granel.Frame, got {type(frame).__name__}")
    return Measurement(grid, (block,), block_stride=block_stride, diameter=diameter, rho_s=rho_s,
                       min_particles=min_particles, threads=threads).compute(frame)[0]


class Measurement:
    """Cells, and blocks of cells, of frames: every element size from one pass over the particles.

    ``blocks`` lists the element sizes, each ``None`` (the grid's cells) or 3 ints (blocks of that many
    cells, as :func:`measure`'s ``block``, with ``block_stride``); the cells' sums over particles and
    contacts are computed once per frame and every block is made from them, so the fields are bitwise
    those of one :func:`measure` call per size. ``container``
    (:class:`granel.model.container.Container`) puts the walls' planes in place of each frame's box (a
    run imported with one has them already). The other options are :func:`measure`'s.

    >>> cells, boxes = Measurement(grid, blocks=(None, (2, 1, 2))).compute(frame)
    >>> cells, boxes = Measurement(grid, blocks=(None, (2, 1, 2))).run(run)       # along ``time``
    >>> cells, boxes = Measurement(grid, blocks=(None, (2, 1, 2))).run(run, frames=range(10, 50), workers=2)
    >>> for cells, boxes in Measurement(grid, blocks=(None, (2, 1, 2))).stream(run, window=20):
    ...     ...                                                                   # one window at a time
    """

    def __init__(self, grid: CellGrid, blocks=(None,), *, block_stride=None, diameter: float | None = None,
                 rho_s: float | None = None, min_particles: int = 4, threads: int | None = None,
                 container=None):
        if not isinstance(grid, CellGrid):
            raise TypeError(f"measure: expected a granel.CellGrid, got {type(grid).__name__}")
        self.grid = grid
        #: a granel.model.container.Container applied to every frame before it is measured (None: the box)
        self.container = container
        self.blocks = tuple(blocks)
        if not self.blocks:
            raise InputError("Measurement: give at least one element size in blocks (None for the cells)")
        self.block_stride = block_stride
        self.diameter, self.rho_s = diameter, rho_s
        self.min_particles = min_particles
        self.threads = threads

    def compute(self, frame: Frame) -> tuple[xr.Dataset, ...]:
        """The fields of one frame, one Dataset per entry of ``blocks``."""
        if not isinstance(frame, Frame):
            raise TypeError(f"measure: expected a granel.Frame, got {type(frame).__name__}")
        if self.container is not None:
            frame = self.container.apply(frame)
        diameter, rho_s = _material_scales(frame, self.diameter, self.rho_s)
        sums = cell_sums(frame, self.grid, threads=self.threads)
        if getattr(self.container, "walls", ()):  # cells cut by inclined walls: only the space outside them
            sums = dataclasses.replace(sums, volume=cell_volumes(self.grid, frame.box, self.container))
        out = []
        for block in self.blocks:
            these = sums if block is None else block_sums(sums, block, self.block_stride)
            primary = intensive_fields(these, min_particles=self.min_particles)
            arrays = {**primary, **derive(primary["T"], primary["L"], diameter, rho_s)}
            attrs = {
                "time": frame.time,
                "element_size": these.size.tolist(),
                "diameter": diameter,
                "rho_s": rho_s,
                "min_particles": int(self.min_particles),
                "n_frames_averaged": 1,
            }
            out.append(fields_dataset(arrays, these.centres, attrs))
        return tuple(out)

    def with_threads(self, threads: int | None) -> Measurement:
        """The same measurement on ``threads`` threads (the fields are bitwise the same for any number)."""
        other = copy.copy(self)
        other.threads = threads
        return other

    def stream(self, run, *, frames=None, window: int = 1, window_stride: int | None = None,
               progress: bool = False, workers: int = 1, scheduler=None) -> Iterator[tuple[xr.Dataset, ...]]:
        """The fields of ``run`` (a run, or any sequence of Frames) window by window: for each window of
        ``window`` consecutive selected ``frames`` (a new one every ``window_stride``, default
        ``window``), one Dataset per element size, averaged over its frames. ``workers`` processes or a
        Dask ``scheduler`` measure the windows in parallel, the results in order and bitwise those of one
        process (:func:`granel.measurement.run.measure_windows`)."""
        indices = list(range(len(run))) if frames is None else [int(k) for k in frames]
        yield from measure_windows(self, run, window_groups(indices, window, window_stride), progress=progress,
                                   workers=workers, scheduler=scheduler)

    def run(self, run, *, frames=None, progress: bool = False, workers: int = 1,
            scheduler=None) -> tuple[xr.Dataset, ...]:
        """The fields of every selected frame of ``run`` (a run, or any sequence of Frames), each element
        size as one Dataset along ``time`` (the frames' times), measured in ``workers`` processes or on a
        Dask ``scheduler`` as :meth:`stream`. All of them are held in memory; to stream a long run, use
        :meth:`stream`."""
        measured = list(self.stream(run, frames=frames, progress=progress, workers=workers, scheduler=scheduler))
        if not measured:
            raise InputError("Measurement.run: no frames given")
        times = [m[0].attrs["time"] for m in measured]
        return tuple(xr.concat([m[k] for m in measured], dim="time").assign_coords(time=times)
                     for k in range(len(self.blocks)))


def measure_run(
    run,
    grid: CellGrid | None = None,
    *,
    cell=DEFAULT_CELL,
    frames: Sequence[int] | None = None,
    window: int = 1,
    window_stride: int | None = None,
    progress: bool = False,
    workers: int = 1,
    scheduler=None,
    security=None,
    **measure_kwargs,
) -> Iterator[xr.Dataset]:
    """Measure frames of ``run`` (a sequence of Frames) at one element size, yielding one Dataset per
    window (:func:`~granel.measurement.run.measure_windows` with a :class:`Measurement` of one size).

    Parameters
    ----------
    run : a :class:`granel.files.runfile.Run` or any sequence of Frames.
    grid : the cells; default ``CellGrid.for_box(box of the first selected frame, cell)``.
    frames : indices to measure (default: all).
    window, window_stride : average ``window`` consecutive selected frames,
        a new window every ``window_stride`` frames (default: no overlap).
    progress : show a progress bar (simulated time, frames per second, ETA) on stderr.
    workers, scheduler, security : as :func:`~granel.measurement.run.measure_windows`.
    measure_kwargs : passed to :func:`granel.measure` (block, block_stride, diameter, rho_s, min_particles,
        threads) and to :class:`Measurement` (container). With several workers,
        ``threads`` defaults to the cores shared out among them.
    """
    indices = list(range(len(run))) if frames is None else [int(k) for k in frames]
    groups = window_groups(indices, window, window_stride)
    if not groups:
        return
    container = measure_kwargs.get("container")
    if grid is None:
        box = run[groups[0][0]].box
        grid = CellGrid.for_box(box if container is None else container.box(box), cell)
    block = measure_kwargs.pop("block", None)
    measurement = Measurement(grid, (block,), **measure_kwargs)
    for fields in measure_windows(measurement, run, groups, progress=progress, workers=workers, scheduler=scheduler,
                                  security=security):
        yield fields[0]
