"""What each stage of a reproduction computes (the functions :class:`~granel.study.stages.StageStore` runs and
caches): measuring a run on cells and boxes, following tracers, the element-size study, the analysis, the
size series and the figures. :class:`granel.study.pipeline.Pipeline` chains them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..model.boundary import Boundary
from ..model.scenario import Scenario
from .plans import SERIES_FLOW, Plan
from .drawing import draw_figures
from .numbers import Numbers, SeriesEntry
from .products import FlowData
from .stages import StageResult
from .element_steps import BOX_BLOCK, FlowFiles, measure_stage, tracers_stage

__all__ = ["BOX_BLOCK", "FlowFiles", "measure_stage", "tracers_stage", "open_products", "open_flows",
           "simulated_files", "simulated_boundary", "sizes_stage", "analysis_stage", "series_stage", "figures_stage"]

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
                  tracked: StageResult, boundary: Boundary | None = None) -> FlowData:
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
                    boundary=boundary, protocol=files.protocol, steady_times=files.steady_times)


def simulated_files(sim: StageResult) -> FlowFiles:
    """The run of a simulation stage, with its scenario's flow protocol."""
    scenario = Scenario.from_toml(sim.path("scenario.toml").read_text())
    return FlowFiles(sim.path("run.h5"), scenario.protocol.flow)


def simulated_boundary(sim: StageResult) -> Boundary | None:
    """The moving boundary a simulation stage's scenario leaves out of the statistics (the push's frozen
    layer and block), or None."""
    scenario = Scenario.from_toml(sim.path("scenario.toml").read_text())
    return scenario.flow_protocol().boundary(scenario)


def open_flow(flow, measured: StageResult, tracked: StageResult) -> FlowData:
    """One flow's products, opened (a :class:`granel.study.pipeline.StudiedFlow`): its run, fields and
    tracers, and the moving boundary its flow leaves out of the statistics."""
    return open_products(flow.key, flow.label, flow.study_time, flow.files, measured, tracked, flow.boundary)


def open_flows(flows, measured: dict, tracked: dict) -> dict[str, FlowData]:
    """Everything the analysis and the figures read, opened: runs, fields, tracers (``flows``: the
    pipeline's :class:`~granel.study.pipeline.StudiedFlow`, in their order)."""
    opened: dict[str, FlowData] = {}
    try:
        for flow in flows:
            opened[flow.key] = open_flow(flow, measured[flow.key], tracked[flow.key])
    except BaseException:
        close_flows(opened)
        raise
    return opened


def close_flows(flows: dict[str, FlowData]) -> None:
    for f in flows.values():
        f.close()


def analysis_stage(flows, measured, tracked, sizes, plan, progress=True, series: StageResult | None = None,
                   subject: dict | None = None):
    """The analysis: every flow's numbers (:func:`granel.study.analysis.analyse`), with the size series'
    entries (``series``) or the studied run's description (``subject``) where there is one."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from .analysis import analyse
        from .figure_products import write_figure_products

        opened = open_flows(flows, measured, tracked)
        try:
            numbers = analyse(opened, plan, json.loads(sizes.path("sizes.json").read_text()), progress=progress)
            figure_data = write_figure_products(opened, numbers, plan, folder)  # what the figures draw
        finally:
            close_flows(opened)
        if series is not None:
            numbers.size_series = [SeriesEntry.from_dict(e) for e in
                                   json.loads(series.path("series.json").read_text())["series"]]
        if subject is not None:
            numbers.subject = subject
        numbers.save(folder / "numbers.json")
        return ["numbers.json", *figure_data]

    return compute


def series_stage(widths: list[tuple[float, int, object, StageResult, StageResult]], plan: Plan, progress=True):
    """The size series' numbers: each width's tall drain (a :class:`~granel.study.pipeline.StudiedFlow`,
    its measure and tracers stages) analysed on its own, as the main flows are."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from .analysis import analyse

        entries = []
        for width, n, flow, meas, trac in widths:
            if progress:
                print(f"      size series: the tall drain {width:g}d wide ({n} particles)", file=sys.stderr, flush=True)
            opened = open_flow(flow, meas, trac)
            try:
                numbers = analyse({flow.key: opened}, plan)
            finally:
                opened.close()
            entries.append(SeriesEntry(width, n, numbers.flows, numbers.pooled, numbers.lagrangian).to_dict())
        (folder / "series.json").write_text(json.dumps({"flow": SERIES_FLOW.key, "series": entries}, indent=1))
        return ["series.json"]

    return compute


def figures_stage(flows, measured, tracked, analysis, plan, progress=True):
    """Every figure, from the analysis' numbers and the flows' products, opened."""

    def compute(folder: Path, resume: bool) -> list[str]:
        numbers = Numbers.load(analysis.path("numbers.json"))
        opened = open_flows(flows, measured, tracked)
        try:
            return draw_figures(opened, numbers, folder, plan, progress, products=analysis)
        finally:
            close_flows(opened)

    return compute
