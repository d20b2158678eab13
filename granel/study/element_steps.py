"""The per-flow stages that work on a run's particles: measuring every frame on cells and boxes, and
following Lagrangian tracers. They run library code only (measurement, lagrangian, files, model), so
their stages' digests cover that code alone (:data:`MEASURE_CODE`): an edit to the study's analysis,
figures or report never makes a kept measurement stale. :mod:`granel.study.steps` holds the other
stages."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..model.container import Container, ContainedRun

__all__ = ["StudyGrid", "STUDY_GRID", "BOX_BLOCK", "FlowFiles", "measure_stage", "tracers_stage", "MEASURE_CODE", "SIMULATION_CODE"]

#: the modules a simulation stage runs (``granel run`` in a subprocess: the command line, the driver, the
#: engines, the model); their import closure is the simulation stages' code (:func:`granel.code_version.code_sha256`)
SIMULATION_CODE = ("granel.cli", "granel.commands.run", "granel.simulation", "granel.model")
#: the modules the measure and tracers stages run: this one and what it imports
MEASURE_CODE = ("granel.study.element_steps",)

@dataclass(frozen=True)
class StudyGrid:
    """The study's elements, in one place: cells of ``cell`` (d), its larger elements of ``box_block``
    cells, and the spacing of its Lagrangian tracers' lattice (d)."""

    cell: tuple[float, float, float] = (2.5, 8.0, 2.5)
    box_block: tuple[int, int, int] = (2, 1, 2)
    tracer_spacing: float = 5.0

    def measure_inputs(self) -> dict:
        """What a measure stage's digest records of the grid."""
        return {"cell": list(self.cell), "block": self.box_block}


#: the study's grid: 2.5d x 8d x 2.5d cells, 5d x 8d x 5d boxes (2 x 1 x 2 cells), tracers 5d apart
STUDY_GRID = StudyGrid()
#: the study's larger elements: 2 x 1 x 2 cells of 2.5d x 8d x 2.5d
BOX_BLOCK = STUDY_GRID.box_block


@dataclass(frozen=True)
class FlowFiles:
    """One flow's run file as the per-flow stages read it: the run, the flow protocol whose steady
    signal finds its steady window (a name or a :class:`granel.model.flows.FlowProtocol`), a steady window
    given instead (t_start, t_stop in tau), and a container applied to its frames (None: the run's)."""

    run: Path
    protocol: object
    steady_times: tuple[float, float] | None = None
    container: Container | None = None

    def open(self):
        """The run, seen through the container where there is one (:class:`ContainedRun`)."""
        from ..files.runfile import load

        run = load(self.run)
        return run if self.container is None else ContainedRun(run, self.container)


def measure_stage(flow: FlowFiles, progress: bool = True, threads: int | None = None):
    """Measure every frame of a run on 2.5d cells and on 5d boxes (instantaneous), in one pass
    (``threads``: the measurement's, default every core; the fields are the same for any number)."""
    run_path = flow.run

    def compute(folder: Path, resume: bool) -> list[str]:
        from tqdm.auto import tqdm

        from ..files.fields import FieldsWriter, provenance
        from ..measurement import CellGrid, Measurement

        with flow.open() as run:
            frames = list(range(len(run)))
            grid = CellGrid.for_box(run[0].box, STUDY_GRID.cell)
            attrs = {**provenance(run, frames), "cell": list(STUDY_GRID.cell), "window": 1, "window_stride": 1,
                     "min_particles": 4}
            cells = FieldsWriter(folder / "cells.nc", attrs={**attrs, "block": ""}, overwrite=True)
            boxes = FieldsWriter(folder / "boxes.nc", attrs={**attrs, "block": list(BOX_BLOCK)}, overwrite=True)
            bar = tqdm(total=len(frames), unit="frame", desc=f"measure {run_path.parent.name}", file=sys.stderr,
                       dynamic_ncols=True, disable=not progress)
            walled = flow.container or Container.stored(run)  # the cells cut by a hopper's inclined walls
            both = Measurement(grid, blocks=(None, BOX_BLOCK), threads=threads,  # cells and boxes from the same sums
                               container=walled if walled is not None and walled.walls else None)
            try:
                for k in frames:
                    frame = run[k]
                    cell_fields, box_fields = both.compute(frame)
                    cells.append(cell_fields)
                    boxes.append(box_fields)
                    bar.update(1)
                    bar.set_postfix_str(f"t = {frame.time:.2f} tau")
                cells.close()
                boxes.close()
            except BaseException:
                cells.abort()
                boxes.abort()
                raise
            finally:
                bar.close()
        return ["cells.nc", "boxes.nc"]

    return compute


def tracers_stage(flow: FlowFiles, cells_path: Path, progress: bool = True):
    """Lagrangian elements on a 5d lattice from t = 0, over the whole run."""

    def compute(folder: Path, resume: bool) -> list[str]:
        import xarray as xr

        from ..files.fields import load_fields
        from ..lagrangian.tracers import Tracers

        with flow.open() as run:
            try:
                history = Tracers(spacing=STUDY_GRID.tracer_spacing, start=0).compute(run, load_fields(cells_path), progress=progress).history
            except InputError as exc:  # a packing too shallow for one 5d element: no tracer, and the report says why
                history = xr.Dataset(attrs={"no_tracers": str(exc)})
        history.to_netcdf(folder / "tracers.nc")
        return ["tracers.nc"]

    return compute
