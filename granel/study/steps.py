"""What each stage of a reproduction computes (the functions :class:`~granel.study.stages.StageStore` runs and
caches): measuring a run on cells and boxes, following tracers, the element-size study, the analysis, the
size series and the figures. :mod:`granel.study.reproduce` chains them."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .analysis import ANALYSIS_VERSION
from ..errors import InputError
from ..model.container import Container, ContainedRun
from ..model.scenario import Scenario
from .plans import FLOWS, SERIES_FLOW, Plan
from .drawing import draw_figures
from .numbers import Numbers, SeriesEntry
from .products import FlowData
from .stages import StageResult

__all__ = ["BOX_BLOCK", "FlowFiles", "open_products", "simulated_files"]

#: the study's larger elements: 2 x 1 x 2 cells of 2.5d x 8d x 2.5d
BOX_BLOCK = (2, 1, 2)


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
            grid = CellGrid.for_box(run[0].box)
            attrs = {**provenance(run, frames), "cell": [2.5, 8.0, 2.5], "window": 1, "window_stride": 1,
                     "min_particles": 4}
            cells = FieldsWriter(folder / "cells.nc", attrs={**attrs, "block": ""}, overwrite=True)
            boxes = FieldsWriter(folder / "boxes.nc", attrs={**attrs, "block": list(BOX_BLOCK)}, overwrite=True)
            bar = tqdm(total=len(frames), unit="frame", desc=f"measure {run_path.parent.name}", file=sys.stderr,
                       dynamic_ncols=True, disable=not progress)
            both = Measurement(grid, blocks=(None, BOX_BLOCK), threads=threads)  # cells and boxes from the same sums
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
                history = Tracers(spacing=5.0, start=0).compute(run, load_fields(cells_path), progress=progress).history
            except InputError as exc:  # a packing too shallow for one 5d element: no tracer, and the report says why
                history = xr.Dataset(attrs={"no_tracers": str(exc)})
        history.to_netcdf(folder / "tracers.nc")
        return ["tracers.nc"]

    return compute


def sizes_stage(flows: dict, plan: Plan, progress: bool = True):
    """The element-size study: a few steady frames of every flow, measured on cells of 1d to 10d
    (``flows``: key -> (:class:`FlowFiles`, its cells' fields file))."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from tqdm.auto import tqdm

        from .analysis import inside_from, size_statistics, steady_of
        from ..files.fields import load_fields
        from ..measurement import CellGrid, measure

        chosen = {}
        for key, (files, cells_path) in flows.items():
            with files.open() as run:
                window, _ = steady_of(run, files.protocol, plan, files.steady_times)
            if window is not None:
                chosen[key] = np.unique(np.linspace(window.start, window.stop - 1, plan.size_frames).round().astype(int))
        bar = tqdm(total=len(plan.element_sizes) * sum(len(v) for v in chosen.values()), unit="measurement",
                   desc="element sizes", file=sys.stderr, dynamic_ncols=True, disable=not progress)
        samples = {size: [] for size in plan.element_sizes}
        try:
            for key, frames in chosen.items():
                files, cells_path = flows[key]
                reference = load_fields(cells_path)
                with files.open() as run:
                    for k in frames:
                        frame = run[int(k)]
                        for size in plan.element_sizes:
                            grid = CellGrid.for_box(frame.box, (size, 8.0, size), align=(frame.box.lo[0], 0.0, 0.0))
                            ds = measure(frame, grid)
                            samples[size].append((ds, inside_from(reference.isel(time=int(k)), ds)))
                            bar.update(1)
        finally:
            bar.close()
        result = {"flows": {k: v.tolist() for k, v in chosen.items()}, "threshold": plan.coaxiality_threshold,
                  "sizes": [{"size": size, **size_statistics(samples[size], plan.coaxiality_threshold)}
                            for size in plan.element_sizes]}
        (folder / "sizes.json").write_text(json.dumps(result, indent=1))
        return ["sizes.json"]

    return compute


def open_products(key: str, label: str, study_time: float | None, files: FlowFiles, measured: StageResult,
                  tracked: StageResult, pusher: tuple[float, float] | None = None) -> FlowData:
    """One flow's products, opened: its run (through its container), fields and tracers."""
    import xarray as xr

    from ..files.fields import load_fields

    from ..errors import RunFileError
    from ..files.fields import check_fields_match_run

    run = files.open()
    cells, boxes = load_fields(measured.path("cells.nc")), load_fields(measured.path("boxes.nc"))
    try:  # the products prove they are of this run: its run_id, its frames' index and its particles
        check_fields_match_run(cells, run, str(measured.path("cells.nc")))
        check_fields_match_run(boxes, run, str(measured.path("boxes.nc")))
        tracers = xr.load_dataset(tracked.path("tracers.nc"))
        tracer_run = str(tracers.attrs.get("run_id", "") or "")
        if tracer_run and run.run_id and tracer_run != run.run_id:
            raise RunFileError(f"{tracked.path('tracers.nc')} followed run {tracer_run}, not {run.path} (run_id "
                               f"{run.run_id}); redo the tracers stage")
    except BaseException:
        run.close()
        raise
    return FlowData(key=key, label=label, study_time=study_time, run=run, cells=cells, boxes=boxes, tracers=tracers,
                    pusher=pusher, protocol=files.protocol, steady_times=files.steady_times)


def simulated_files(sim: StageResult) -> FlowFiles:
    """The run of a simulation stage, with its scenario's flow protocol."""
    scenario = Scenario.from_toml(sim.path("scenario.toml").read_text())
    return FlowFiles(sim.path("run.h5"), scenario.protocol.flow)


def open_flow(key: str, label: str, study_time: float, sim: StageResult, measured: StageResult,
              tracked: StageResult) -> FlowData:
    """One simulated flow's products, opened: its run, fields and tracers, and the moving boundary its
    scenario's flow protocol leaves out of the statistics (the push's frozen layer and block)."""
    scenario = Scenario.from_toml(sim.path("scenario.toml").read_text())
    return open_products(key, label, study_time, simulated_files(sim), measured, tracked,
                         scenario.flow_protocol().boundary(scenario))


def open_flows(sims: dict, measured: dict, tracked: dict) -> dict[str, FlowData]:
    """Everything the analysis and the figures read, opened: runs, fields, tracers."""
    return {flow.key: open_flow(flow.key, flow.label, flow.study_time, sims[f"sim-{flow.key}"], measured[flow.key],
                                tracked[flow.key]) for flow in FLOWS if flow.key in measured}


def close_flows(flows: dict[str, FlowData]) -> None:
    for f in flows.values():
        f.close()


def analysis_stage(sims, measured, tracked, sizes, plan, progress=True, series: StageResult | None = None):
    def compute(folder: Path, resume: bool) -> list[str]:
        from .analysis import analyse

        flows = open_flows(sims, measured, tracked)
        try:
            numbers = analyse(flows, plan, json.loads(sizes.path("sizes.json").read_text()), progress=progress)
        finally:
            close_flows(flows)
        if series is not None:
            numbers.size_series = [SeriesEntry.from_dict(e) for e in
                                   json.loads(series.path("series.json").read_text())["series"]]
        numbers.save(folder / "numbers.json")
        return ["numbers.json"]

    return compute


def series_stage(widths: list[tuple[float, int, StageResult, StageResult, StageResult]], plan: Plan, progress=True):
    """The size series' numbers: each width's tall drain analysed on its own, as the main flows are."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from .analysis import analyse

        entries = []
        for width, n, sim, meas, trac in widths:
            if progress:
                print(f"      size series: the tall drain {width:g}d wide ({n} particles)", file=sys.stderr, flush=True)
            flow = open_flow(SERIES_FLOW.key, f"{SERIES_FLOW.label}, {width:g}d wide", SERIES_FLOW.study_time,
                             sim, meas, trac)
            try:
                numbers = analyse({SERIES_FLOW.key: flow}, plan)
            finally:
                flow.close()
            entries.append(SeriesEntry(width, n, numbers.flows, numbers.pooled, numbers.lagrangian).to_dict())
        (folder / "series.json").write_text(json.dumps({"flow": SERIES_FLOW.key, "series": entries}, indent=1))
        return ["series.json"]

    return compute


def figures_stage(sims, measured, tracked, analysis, plan, progress=True):
    def compute(folder: Path, resume: bool) -> list[str]:
        numbers = Numbers.load(analysis.path("numbers.json"))
        flows = open_flows(sims, measured, tracked)
        try:
            return draw_figures(flows, numbers, folder, plan, progress)
        finally:
            close_flows(flows)

    return compute


def figures_inputs(analysis: StageResult, sims: dict) -> dict:
    """What the figures depend on: the numbers and the runs (whose frames some figures draw)."""
    return {"analysis": analysis.identity, "runs": [sims[f"sim-{f.key}"].identity for f in FLOWS if f"sim-{f.key}" in sims],
            "analysis_version": ANALYSIS_VERSION}
