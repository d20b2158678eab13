"""``granel reproduce``: the study's three flows, simulated, measured, tracked, analysed and reported.

The reproduction is a chain of stages (:mod:`granel.study.stages`) under one output folder::

    DIR/sim-tall-drain/   run.h5, scenario.toml, the packing      (granel run, a subprocess)
    DIR/sim-wide-drain/   run.h5, scenario.toml, the packing
    DIR/sim-push/         run.h5, scenario.toml                   (from the wide packing)
    DIR/measure-FLOW/     cells.nc (2.5d cells), boxes.nc (5d boxes), every frame, instantaneous
    DIR/tracers-FLOW/     tracers.nc (Lagrangian elements from t = 0)
    DIR/sizes/            sizes.json (the element-size study, 1d to 10d cells)
    DIR/analysis/         numbers.json (every number, and what the figures draw beyond the stored fields)
    DIR/figures/          every figure as PNG

and, written afresh by every run, ``DIR/report.html`` (self-contained), ``DIR/report.md`` and
``DIR/numbers.json`` (the analysis' numbers with each stage's time). Each
stage is reused while its inputs (scenario, options, granel's version, the stages it reads) are
unchanged; an interrupted reproduction continues where it stopped (a simulation from its last
checkpoint). ``granel figures DIR`` redraws the figures and the report from the stored data.

What the study leaves open is decided here, in :data:`PLANS` and :class:`Plan` (docs/reproduce.md):
how long each flow runs at each size, when it is arrested, how long it settles after, the |D0|
threshold of the coaxiality statistics, the tolerance of the steady-flow detection.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .analysis import ANALYSIS_VERSION
from ..errors import EngineError, InputError, MissingInputError
from ..files.publish import write_atomically
from ..model.scenario import Scenario
from ..simulation.engines import engine_spec
from .plans import (FLOW_BY_KEY, FLOW_KEYS, FLOWS, PLANS, SERIES_FLOW, Flow, Plan, estimate_seconds, flow_scenario,
                    select_flows, series_scenario)
from .stages import StageResult, StageStore

__all__ = ["reproduce", "redraw", "draw_figures", "Options"]


@dataclass
class Options:
    size: str = "demo"
    out: Path = Path("reproduction")
    np: int = 1
    engine: str = "lammps"
    progress: bool = True
    resume: bool = False
    device: str = "cpu"
    flows: tuple[Flow, ...] = FLOWS
    fill: str | None = None

    def engine_args(self) -> list[str]:
        """``granel run``'s engine options, as the engine declares them: ``np`` MPI ranks for an MPI engine
        (LAMMPS), else ``np`` CPU threads, and its ``device`` where it has several."""
        return engine_spec(self.engine).run_arguments(self.np, self.device)


#: the file that marks a folder as a reproduction's (stages are only ever cleared inside such a folder)
MARKER = "reproduction.json"


def open_folder(out: Path, size: str | None) -> dict:
    """Check (or create) the reproduction folder ``out``; returns its marker. ``size=None``: the folder
    must already hold a reproduction (``granel figures``)."""
    marker = out / MARKER
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file; give a folder for the reproduction")
    if marker.is_file():
        try:
            record = json.loads(marker.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{marker} cannot be read ({exc}); it is not a reproduction's folder, or it is "
                             "damaged: choose another --out") from None
        if size is not None and record.get("size") != size:
            raise InputError(f"{out} holds a reproduction at size {record.get('size')!r}, not {size!r}; choose "
                             "another --out (or delete that folder)")
        return record
    if size is None:
        raise MissingInputError(f"{out} is not a reproduction's folder (no {MARKER}); run granel reproduce "
                                f"--out {out} first")
    if out.is_dir() and any(out.iterdir()):
        raise InputError(f"--out {out} is a folder that holds other files and no reproduction; give a new or "
                         "empty folder (reproduce clears and rewrites its stage folders there)")
    if not out.parent.is_dir():
        raise MissingInputError(f"--out {out}: the folder {out.parent} does not exist; create it first")
    out.mkdir(exist_ok=True)
    record = {"size": size, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    _write_marker(out, record)
    return record


def _write_marker(out: Path, record: dict) -> None:
    write_atomically(out / MARKER, lambda tmp: tmp.write_text(json.dumps(record, indent=1)))


class _Reporter:
    """Stage-by-stage progress on stderr: which stage, reused or run, how long it took."""

    def __init__(self, enabled: bool, total: int):
        self.enabled, self.total, self.k = enabled, total, 0

    def start(self, name: str, note: str = ""):
        self.k += 1
        if self.enabled:
            print(f"[{self.k}/{self.total}] {name}{': ' + note if note else ''}", file=sys.stderr, flush=True)

    def done(self, result: StageResult):
        if self.enabled:
            what = (f"reused (it took {result.recorded_seconds:.0f} s when it ran)" if result.reused
                    else f"done in {result.seconds:.0f} s")
            print(f"      {result.name} {what}", file=sys.stderr, flush=True)


def _run_granel(args: list[str], what: str) -> None:
    """Run ``python -m granel.cli ARGS`` (progress on this terminal); a failure is an EngineError."""
    cmd = [sys.executable, "-m", "granel.cli", *args]
    result = subprocess.run(cmd)
    if result.returncode != 0:
        raise EngineError(f"{what} failed (exit status {result.returncode}); its messages are above. "
                          "Rerun the same reproduce command to continue from the last checkpoint")


def _simulate_stage(flow: Flow, scenario: Scenario, options: Options, packing: Path | None):
    """The compute function of a simulation stage: ``granel run`` on the stage's scenario file."""

    def compute(folder: Path, resume: bool) -> list[str]:
        run = folder / "run.h5"
        toml = folder / "scenario.toml"
        restart, state = folder / "run.h5.restart", folder / "run.h5.state.json"
        args = ["run", str(toml), "--out", str(run), *options.engine_args()]
        if not options.progress:
            args.append("--quiet")
        if resume and run.is_file() and restart.is_file() and state.is_file() and toml.is_file():
            args.append("--resume")
            if options.progress:
                print(f"      {folder.name}: continuing from its last checkpoint", file=sys.stderr, flush=True)
        else:  # nothing to resume from (killed during the fill): start the stage afresh
            for child in folder.iterdir():
                if child.name not in ("stage.started",):
                    child.unlink() if child.is_file() else shutil.rmtree(child)
            scenario.save(toml)
            if packing is not None:
                args += ["--packing", str(packing)]
        _run_granel(args, f"the simulation of the {flow.label}")
        products = ["run.h5", "scenario.toml"]
        if packing is None:
            products += ["run.h5.packing", "run.h5.packing.json"]
        return products

    return compute


def _simulation_inputs(scenario: Scenario, options: Options) -> dict:
    """What a simulation stage depends on: its scenario and the engine (with the native engine's device)."""
    inputs = {"scenario": scenario.to_toml(), "engine": options.engine}
    if len(engine_spec(options.engine).devices) > 1:
        inputs["device"] = options.device
    return inputs


def simulate_flows(store: StageStore, plan: Plan, options: Options, reporter: _Reporter) -> dict[str, StageResult]:
    """The three simulation stages; the push starts from the wide drain's packing."""
    results: dict[str, StageResult] = {}
    for flow in options.flows:
        scenario = flow_scenario(flow, plan, options.fill)
        packing = None
        inputs = _simulation_inputs(scenario, options)
        if flow.packing_from is not None:
            source = results[f"sim-{flow.packing_from}"]
            packing = source.path("run.h5.packing")
            inputs["packing_stage"] = source.digest
        reporter.start(f"sim-{flow.key}", f"{scenario.geometry.n_particles} particles, "
                       f"{'from the ' + flow.packing_from + ' packing' if packing else 'fill and settle'}, "
                       f"flow {plan.arrest_time:g} tau, arrested, {plan.settle_after:g} tau more")
        result = store.run(f"sim-{flow.key}", inputs, _simulate_stage(flow, scenario, options, packing),
                           resume=options.resume)
        reporter.done(result)
        results[result.name] = result
    return results


#: the study's larger elements: 2 x 1 x 2 cells of 2.5d x 8d x 2.5d
BOX_BLOCK = (2, 1, 2)


def _measure_stage(run_path: Path, progress: bool = True):
    """Measure every frame of a run on 2.5d cells and on 5d boxes (instantaneous), in one pass."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from tqdm.auto import tqdm

        from ..files.fields import FieldsWriter, provenance
        from ..files.runfile import load
        from ..measurement import CellGrid, Measurement

        with load(run_path) as run:
            frames = list(range(len(run)))
            grid = CellGrid.for_box(run[0].box)
            attrs = {**provenance(run, frames), "cell": [2.5, 8.0, 2.5], "window": 1, "window_stride": 1,
                     "min_particles": 4}
            cells = FieldsWriter(folder / "cells.nc", attrs={**attrs, "block": ""}, overwrite=True)
            boxes = FieldsWriter(folder / "boxes.nc", attrs={**attrs, "block": list(BOX_BLOCK)}, overwrite=True)
            bar = tqdm(total=len(frames), unit="frame", desc=f"measure {run_path.parent.name}", file=sys.stderr,
                       dynamic_ncols=True, disable=not progress)
            both = Measurement(grid, blocks=(None, BOX_BLOCK))  # cells and boxes from the same cell sums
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


def _tracers_stage(run_path: Path, cells_path: Path, progress: bool = True):
    """Lagrangian elements on a 5d lattice from t = 0, over the whole run."""

    def compute(folder: Path, resume: bool) -> list[str]:
        import xarray as xr

        from ..files.fields import load_fields
        from ..files.runfile import load
        from ..lagrangian.tracers import Tracers

        with load(run_path) as run:
            try:
                history = Tracers(spacing=5.0, start=0).compute(run, load_fields(cells_path), progress=progress).history
            except InputError as exc:  # a packing too shallow for one 5d element: no tracer, and the report says why
                history = xr.Dataset(attrs={"no_tracers": str(exc)})
        history.to_netcdf(folder / "tracers.nc")
        return ["tracers.nc"]

    return compute


def _measure_and_track(store, sim: StageResult, measure_name: str, tracers_name: str, options,
                       reporter) -> tuple[StageResult, StageResult]:
    """The measure stage (2.5d cells and 5d boxes, every frame) and the tracers stage of one simulation."""
    reporter.start(measure_name, "2.5d cells and 5d boxes, every frame")
    measured = store.run(measure_name, {"run": sim.digest, "cell": [2.5, 8.0, 2.5], "block": BOX_BLOCK},
                         _measure_stage(sim.path("run.h5"), options.progress), resume=options.resume)
    reporter.done(measured)
    reporter.start(tracers_name, "5d lattice from t = 0")
    tracked = store.run(tracers_name, {"run": sim.digest, "fields": measured.digest, "spacing": 5.0},
                        _tracers_stage(sim.path("run.h5"), measured.path("cells.nc"), options.progress),
                        resume=options.resume)
    reporter.done(tracked)
    return measured, tracked


def measure_flows(store, sims, options, reporter) -> tuple[dict, dict]:
    measured, tracked = {}, {}
    for flow in options.flows:
        measured[flow.key], tracked[flow.key] = _measure_and_track(
            store, sims[f"sim-{flow.key}"], f"measure-{flow.key}", f"tracers-{flow.key}", options, reporter)
    return measured, tracked


def _sizes_stage(flows: dict, plan: Plan, progress: bool = True):
    """The element-size study: a few steady frames of every flow, measured on cells of 1d to 10d."""

    def compute(folder: Path, resume: bool) -> list[str]:
        from tqdm.auto import tqdm

        from .analysis import inside_from, size_statistics, steady_of
        from ..files.fields import load_fields
        from ..measurement import CellGrid, measure
        from ..files.runfile import load

        chosen = {}
        for key, (run_path, cells_path) in flows.items():
            with load(run_path) as run:
                window, _ = steady_of(run, FLOW_BY_KEY[key].protocol, plan)
            if window is not None:
                chosen[key] = np.unique(np.linspace(window.start, window.stop - 1, plan.size_frames).round().astype(int))
        bar = tqdm(total=len(plan.element_sizes) * sum(len(v) for v in chosen.values()), unit="measurement",
                   desc="element sizes", file=sys.stderr, dynamic_ncols=True, disable=not progress)
        samples = {size: [] for size in plan.element_sizes}
        try:
            for key, frames in chosen.items():
                run_path, cells_path = flows[key]
                reference = load_fields(cells_path)
                with load(run_path) as run:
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


def _open_flows(sims: dict, measured: dict, tracked: dict) -> dict:
    """Everything the analysis and the figures read, opened: runs, fields, tracers."""
    import xarray as xr

    from ..files.fields import load_fields
    from ..files.runfile import load

    flows = {}
    for flow in FLOWS:
        if flow.key not in measured:
            continue
        flows[flow.key] = {
            "run": load(sims[f"sim-{flow.key}"].path("run.h5")),
            "cells": load_fields(measured[flow.key].path("cells.nc")),
            "boxes": load_fields(measured[flow.key].path("boxes.nc")),
            "tracers": xr.load_dataset(tracked[flow.key].path("tracers.nc")),
            "label": flow.label, "study_time": flow.study_time,
        }
        scenario = Scenario.from_toml(sims[f"sim-{flow.key}"].path("scenario.toml").read_text())
        boundary = scenario.flow_protocol().boundary(scenario)
        if boundary is not None:  # (frozen_below, speed): a moving boundary, left out of the statistics
            flows[flow.key]["pusher"] = boundary
    return flows


def _close_flows(flows: dict) -> None:
    for f in flows.values():
        f["run"].close()


def _analysis_stage(sims, measured, tracked, sizes, plan, progress=True, series: StageResult | None = None):
    def compute(folder: Path, resume: bool) -> list[str]:
        from .analysis import analyse

        flows = _open_flows(sims, measured, tracked)
        try:
            numbers = analyse(flows, plan, json.loads(sizes.path("sizes.json").read_text()), progress=progress)
        finally:
            _close_flows(flows)
        if series is not None:
            numbers["size_series"] = json.loads(series.path("series.json").read_text())["series"]
        (folder / "numbers.json").write_text(json.dumps(numbers, indent=1))
        return ["numbers.json"]

    return compute


def _series_stage(widths: list[tuple[float, int, StageResult, StageResult, StageResult]], plan: Plan, progress=True):
    """The size series' numbers: each width's tall drain analysed on its own, as the main flows are."""

    def compute(folder: Path, resume: bool) -> list[str]:
        import xarray as xr

        from .analysis import analyse
        from ..files.fields import load_fields
        from ..files.runfile import load

        entries = []
        for width, n, sim, meas, trac in widths:
            if progress:
                print(f"      size series: the tall drain {width:g}d wide ({n} particles)", file=sys.stderr, flush=True)
            flow = {"run": load(sim.path("run.h5")), "cells": load_fields(meas.path("cells.nc")),
                    "boxes": load_fields(meas.path("boxes.nc")), "tracers": xr.load_dataset(trac.path("tracers.nc")),
                    "label": f"{SERIES_FLOW.label}, {width:g}d wide", "study_time": SERIES_FLOW.study_time}
            try:
                numbers = analyse({SERIES_FLOW.key: flow}, plan)
            finally:
                flow["run"].close()
            entries.append({"width": width, "n_particles": n, "flows": numbers["flows"],
                            "pooled": numbers.get("pooled"), "lagrangian": numbers.get("lagrangian")})
        (folder / "series.json").write_text(json.dumps({"flow": SERIES_FLOW.key, "series": entries}, indent=1))
        return ["series.json"]

    return compute


def run_size_series(store, plan: Plan, options: Options, reporter, sims: dict, measured: dict, tracked: dict) -> StageResult:
    """The size series: the tall drain at each of ``plan.series_widths`` (the main tall drain's stages
    where its width is one of them), each simulated, measured and tracked as the main flows are, then
    analysed on its own (stage ``size-series``, ``series.json``)."""
    if len(plan.series_widths) < 2:
        raise InputError(f"the size series needs two or more widths; the {plan.size} plan has "
                         f"{list(plan.series_widths)}")
    main = flow_scenario(SERIES_FLOW, plan, options.fill)
    widths = []
    for width in plan.series_widths:
        scenario = series_scenario(width, plan, options.fill)
        if scenario.geometry.width == main.geometry.width and f"sim-{SERIES_FLOW.key}" in sims:
            widths.append((width, scenario.geometry.n_particles, sims[f"sim-{SERIES_FLOW.key}"],
                           measured[SERIES_FLOW.key], tracked[SERIES_FLOW.key]))
            continue
        name = f"series-{width:g}d"
        label = Flow(SERIES_FLOW.key, SERIES_FLOW.preset, f"{SERIES_FLOW.label} {width:g}d wide", SERIES_FLOW.study_time)
        reporter.start(f"{name}-sim", f"the tall drain {width:g}d wide, {scenario.geometry.n_particles} particles")
        sim = store.run(f"{name}-sim", _simulation_inputs(scenario, options),
                        _simulate_stage(label, scenario, options, None), resume=options.resume)
        reporter.done(sim)
        meas, trac = _measure_and_track(store, sim, f"{name}-measure", f"{name}-tracers", options, reporter)
        widths.append((width, scenario.geometry.n_particles, sim, meas, trac))
    reporter.start("size-series", f"the tall drain at {', '.join(f'{w:g}d' for w in plan.series_widths)}, analysed")
    result = store.run("size-series", {"widths": [[w, n, m.digest, t.digest] for w, n, _, m, t in widths],
                                       "plan": asdict(plan), "analysis_version": ANALYSIS_VERSION},
                       _series_stage(widths, plan, options.progress), resume=options.resume)
    reporter.done(result)
    return result


def analyse_flows(store, sims, measured, tracked, plan, options, reporter, series: StageResult | None = None):
    chosen = options.flows
    flows = {f.key: (sims[f"sim-{f.key}"].path("run.h5"), measured[f.key].path("cells.nc")) for f in chosen}
    reporter.start("sizes", f"cells of {plan.element_sizes[0]:g}d to {plan.element_sizes[-1]:g}d on steady frames")
    sizes = store.run("sizes", {"measured": [measured[f.key].digest for f in chosen], "plan": asdict(plan)},
                      _sizes_stage(flows, plan, options.progress), resume=options.resume)
    reporter.done(sizes)
    reporter.start("analysis", "steady windows, postulates, fits, intervals")
    inputs = {"measured": [measured[f.key].digest for f in chosen], "tracked": [tracked[f.key].digest for f in chosen],
              "sizes": sizes.digest, "plan": asdict(plan), "analysis_version": ANALYSIS_VERSION}
    if series is not None:
        inputs["size_series"] = series.digest
    analysis = store.run("analysis", inputs,
                         _analysis_stage(sims, measured, tracked, sizes, plan, options.progress, series),
                         resume=options.resume)
    reporter.done(analysis)
    return sizes, analysis


def _estimate(d: dict):
    from ..statistics.intervals import Estimate

    return Estimate(*(math.nan if d[k] is None else d[k] for k in ("value", "low", "high")), d["level"],
                    d["block_length"], math.nan if d["n_independent"] is None else d["n_independent"])


def _title(flow: dict, t: float) -> str:
    return f"{flow['label']}, t = {t:.1f} tau"


def draw_figures(flows: dict, numbers: dict, folder: Path, plan: Plan, progress: bool = False) -> list[str]:
    """Every figure of the report, from opened stage products and the analysis' numbers."""
    from . import figures as fg
    from .postulates import PhiI0Fit
    from ..statistics.intervals import tensor_angle

    folder = Path(folder)
    made: list[str] = []
    threshold = numbers["threshold"]
    info = numbers["flows"]

    def save(name, draw):
        t0 = time.perf_counter()
        draw(folder / name)
        made.append(name)
        if progress:
            print(f"      drew {name} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)

    from .analysis import flow_tracers, steady_fields

    steady = {k: steady_fields(f, info[k]["steady"], plan.arrest_time) for k, f in flows.items()}
    steady = {k: pair for k, pair in steady.items() if pair is not None}  # as the numbers use them
    labels = {k: f["label"] for k, f in flows.items()}
    during = "steady flow: " + "; ".join(
        f"{labels[k]} t = {info[k]['steady']['t_start']:.1f}-{info[k]['steady']['t_stop']:.1f} tau" for k in steady)
    during_lines = during.replace(": ", ":\n", 1).replace("; ", "\n")  # for narrow figures

    # fig. 1: one granular element, in the flowing region above the slit of the first flow
    first = next(iter(flows))
    run, k = flows[first]["run"], info[first]["shown_frame"]
    frame = run[k]
    z_mid = 2.5 * round(0.4 * float(np.quantile(frame.x[:, 2], 0.95)) / 2.5)
    save("01_element.png", lambda p: fg.element_figure(frame, (0.0, frame.box.lo[1], z_mid),
                                                       (2.5, frame.box.hi[1], z_mid + 2.5), p))

    # figs. 2 and 3: maps at the times shown, as cells and as particles coloured by their cell's value
    panels, frames = {}, {}
    for key, f in flows.items():
        t = info[key]["shown_time"]
        ds = f["cells"].isel(time=info[key]["shown_frame"])
        panels[_title(f, t)] = ds
        frames[_title(f, t)] = f["run"][info[key]["shown_frame"]]
    save("02_maps_cells.png", lambda p: fg.flow_maps(panels, p, title="cells 2.5d x 8d x 2.5d at the times shown"))
    save("03_maps_particles.png", lambda p: fg.flow_maps(panels, p, frames=frames,
                                                         title="particles coloured by their cell's value"))

    # the favoured reading of the coaxiality's plane in the main files, the other one in files ending _3d / _xz
    favoured = (numbers.get("favoured_reading") or {}).get("plane", "xz")
    other = "3d" if favoured == "xz" else "xz"
    planes = ((favoured, ""), (other, f"_{other}"))

    # fig. 4 and S1-S4: principal directions before the flow, during it, after the arrest
    for key, f in flows.items():
        states = {f"before the flow, t = {float(f['boxes'].time[0]):.1f} tau": f["boxes"].isel(time=0),
                  f"during the flow, t = {info[key]['shown_time']:.1f} tau": f["boxes"].isel(time=info[key]["shown_frame"])}
        if info[key]["after_frame"] is not None:
            a = info[key]["after_frame"]
            states[f"after the arrest (at {plan.arrest_time:g}), t = {float(f['boxes'].time[a]):.1f} tau"] = \
                f["boxes"].isel(time=a)
        during_frame = f["run"][info[key]["shown_frame"]]
        half = min(6.0, 0.4 * (during_frame.box.hi[0] - during_frame.box.lo[0]))
        top = float(np.quantile(during_frame.x[:, 2], 0.95))
        boundary = FLOW_BY_KEY[key].boundary if key in FLOW_BY_KEY else None
        z0 = max(0.0, min(boundary[0] if boundary else 1.0, top - 2 * half))  # above a pusher's frozen layer
        region = (-half, half, z0, z0 + 2 * half)
        for plane, suffix in planes:
            save(f"04_principal_{key}{suffix}.png", lambda p: fg.principal_figure(
                states, threshold, p, network=(during_frame, region), plane=plane,
                title=f"{f['label']}: principal directions, 5d boxes"))

    # fig. 5: phi against |I0| during steady flow
    if steady:
        for norm, suffix in (("frobenius", ""), ("gamma_dot", "_gamma")):
            rec = numbers["pooled"]["phi_I0"][norm]
            fit = PhiI0Fit(norm, _estimate(rec["slope"]), _estimate(rec["intercept"]), rec["n_cells"], rec["reading"])
            n_t = rec["n_frames_per_flow"]
            save(f"05_phi_I0{suffix}.png", lambda p: fg.phi_I0_figure(
                {labels[k]: c.isel(time=slice(0, n_t)) for k, (c, _) in steady.items()}, fit, p,
                title=f"phi against |I0|, 2.5d cells inside the packing,\nthe first {n_t} frames of each {during_lines}"))

    # fig. 6: Lagrangian elements
    material = {labels[k]: flow_tracers(f, plan.arrest_time) for k, f in flows.items()}
    material = {k: h for k, h in material.items() if h is not None}
    if material:
        save("06_lagrangian.png", lambda p: fg.lagrangian_figure(
            material, p, arrest_time=plan.arrest_time,
            title=f"Lagrangian elements (5d x 8d x 5d) from t = 0 to the arrest at {plan.arrest_time:g} tau"))

    # coaxiality: distributions (instantaneous, 20-snapshot window), threshold, window length, codirectionality
    if steady:
        from .analysis import THRESHOLDS, WINDOW, reading_name, windowed
        from ..measurement import coaxiality
        from .published import STUDY

        thresholds = [threshold] + [t for t in THRESHOLDS if t > threshold]
        references = {"the study, instantaneous": STUDY["coaxiality_instantaneous"].value,
                      f"the study, {WINDOW}-snapshot window": STUDY["coaxiality_window20"].value}
        for plane, suffix in planes:
            distributions, intervals = {}, {}  # the distributions that have an element above the threshold
            for key, (_, boxes) in steady.items():
                by_threshold = {r["threshold"]: r for r in info[key]["coaxiality"].get("by_threshold", [])}
                for window, name, ds in ((1, "instantaneous", boxes),
                                         (WINDOW, f"{WINDOW}-snapshot window", windowed(boxes, WINDOW))):
                    if ds is None or not coaxiality(ds, threshold, plane=plane).n_elements:
                        continue
                    label = f"{labels[key]}, {name}"
                    distributions[label] = ds
                    reading = reading_name(window, plane)
                    bars = []
                    for t in thresholds:
                        e = ((by_threshold.get(t, {}).get("readings") or {}).get(reading) or {}).get("estimate")
                        bars.append(None if not e else (e["low"], e["high"]))
                    intervals[label] = bars
            if distributions:
                save(f"07_coaxiality{suffix}.png", lambda p: fg.coaxiality_figure(
                    distributions, thresholds, p, plane=plane, intervals=intervals, references=references,
                    title=f"coaxiality of T0 and D0 on 5d boxes, {'3D' if plane == '3d' else 'x-z plane'}, "
                          f"{during_lines}"))
        codir = {}
        for key, (_, boxes) in steady.items():
            angle = tensor_angle(boxes["T0"].transpose(..., "i", "j").values, boxes["D0"].transpose(..., "i", "j").values)
            angle = angle[boxes["D0_norm"].transpose(*boxes["T0"].dims[:-2]).values > threshold]
            if np.isfinite(angle).any():
                codir[labels[key]] = angle
        for plane, suffix in planes:
            column = "mean" if plane == "3d" else "mean_xz"
            by_window = {labels[k]: [(r["window"], r.get(column)) for r in info[k]["coaxiality"]["by_window"]]
                         for k in steady}
            if codir and any(m is not None for rows in by_window.values() for _, m in rows):
                save(f"08_coaxiality_windows{suffix}.png", lambda p: fg.coaxiality_detail_figure(
                    by_window, codir, p, threshold, plane=plane,
                    title=f"5d boxes, window length ({'3D' if plane == '3d' else 'x-z plane'}) and "
                          f"codirectionality, {during_lines}"))

    # beyond the study: element size, intermediate principal stress, mu(I)
    if numbers.get("element_size") and any(r["n_cells"] for r in numbers["element_size"]["sizes"]):
        save("09_element_size.png", lambda p: fg.element_size_figure(numbers["element_size"], p))
    if steady:
        save("10_lode.png", lambda p: fg.lode_figure(
            [c for c, _ in steady.values()], p, threshold,
            title=f"intermediate principal stress, 2.5d cells,\n{during_lines}"))
        widest = max(steady, key=lambda k: steady[k][0].sizes["x"])
        save("11_mu_I.png", lambda p: fg.mu_I_figure({labels[k]: c for k, (c, _) in steady.items()},
                                                     numbers["pooled"]["mu_I"], p,
                                                     residual_map=(labels[widest], steady[widest][0]),
                                                     title=f"local mu(I) rheology, 2.5d cells, {during_lines}"))
    series = {labels[k]: {**info[k]["steady_series"], "arrest_time": plan.arrest_time,
                          "steady": (info[k]["steady"]["t_start"], info[k]["steady"]["t_stop"]) if info[k]["steady"] else None}
              for k in flows}
    save("12_steady.png", lambda p: fg.steady_figure(series, p))
    # beyond the study: the wall test
    if any(f.get("away_from_walls") for f in info.values()):
        save("13_walls.png", lambda p: fg.walls_figure(
            numbers, p, title="the wall test: headline numbers without the elements near the side walls, the base "
                              "and the free surface, steady flow"))
    # beyond the study: the size series
    if len(numbers.get("size_series") or []) >= 2:
        save("14_size_series.png", lambda p: fg.size_series_figure(numbers, p))
    return made


def _figures_stage(sims, measured, tracked, analysis, plan, progress=True):
    def compute(folder: Path, resume: bool) -> list[str]:
        numbers = json.loads(analysis.path("numbers.json").read_text())
        flows = _open_flows(sims, measured, tracked)
        try:
            return draw_figures(flows, numbers, folder, plan, progress)
        finally:
            _close_flows(flows)

    return compute


def _figures_inputs(analysis: StageResult, sims: dict) -> dict:
    """What the figures depend on: the numbers and the runs (whose frames some figures draw)."""
    return {"analysis": analysis.digest, "runs": [sims[f"sim-{f.key}"].digest for f in FLOWS if f"sim-{f.key}" in sims],
            "analysis_version": ANALYSIS_VERSION}


def write_report(out: Path, numbers: dict, figures: StageResult, results: list[StageResult]) -> Path:
    """DIR/report.html (self-contained), DIR/report.md and DIR/numbers.json, written atomically."""
    from .report import report_blocks, write_html, write_markdown

    times = [(r.name, r.recorded_seconds, r.reused) for r in results]
    blocks = report_blocks(numbers, [p for p in figures.products if p.endswith(".png")], times)
    seconds = {n: t for n, t, _ in times}
    write_atomically(out / "report.md", lambda p: write_markdown(blocks, p, figure_dir=figures.folder.name))
    write_atomically(out / "numbers.json", lambda p: p.write_text(json.dumps({**numbers, "stage_seconds": seconds},
                                                                             indent=1)))
    return write_atomically(out / "report.html", lambda p: write_html(blocks, p, figures.folder))


def _stored(store: StageStore, flows: tuple[Flow, ...] = FLOWS) -> dict:
    """The finished stages of a reproduction folder, for ``granel figures``."""
    names = [f"sim-{f.key}" for f in flows] + [f"{kind}-{f.key}" for f in flows for kind in ("measure", "tracers")]
    return {name: store.load(name) for name in names + ["sizes", "analysis"]}


def _plan_from(record: dict) -> Plan:
    stored = record.get("plan")
    if not stored:
        return PLANS[record["size"]]
    fields = {k: tuple(tuple(x) if isinstance(x, list) else x for x in v) if isinstance(v, list) else v
              for k, v in stored.items()}
    return Plan(**fields)


def redraw(out) -> Path:
    """Redraw every figure and the report of the reproduction in ``out`` from its stored data."""
    out = Path(out)
    record = open_folder(out, None)
    plan = _plan_from(record)
    store = StageStore(out)
    flows = select_flows(record.get("flows"))
    stored = _stored(store, flows)
    sims = {k: v for k, v in stored.items() if k.startswith("sim-")}
    measured = {f.key: stored[f"measure-{f.key}"] for f in flows}
    tracked = {f.key: stored[f"tracers-{f.key}"] for f in flows}
    figures = store.run("figures", _figures_inputs(stored["analysis"], sims),
                        _figures_stage(sims, measured, tracked, stored["analysis"], plan), force=True)
    numbers = json.loads(stored["analysis"].path("numbers.json").read_text())
    return write_report(out, numbers, figures, [*stored.values(), figures])


def reproduce(size: str = "demo", out="reproduction", *, np: int = 1, engine: str = "lammps",
              resume: bool = False, progress: bool = True, plan: Plan | None = None, device: str = "cpu",
              flows=None, fill: str | None = None, size_series: bool = False) -> Path:
    """Run (or continue) the reproduction at ``size`` into the folder ``out``; returns the report's path.
    ``plan`` replaces :data:`PLANS` [size] (its ``size`` must be ``size``). ``np``: MPI ranks for LAMMPS,
    CPU threads for the native engine; ``device``: the native engine's (cpu or cuda); ``flows``: the keys
    of the flows to run (default all three, :data:`FLOW_KEYS`); ``fill``: the fill protocol of every
    container (default the presets': fast); ``size_series``: also the tall drain
    at every width of ``plan.series_widths`` (:func:`run_size_series`), cited by the report."""
    if size not in PLANS:
        raise InputError(f"size {size!r}: expected one of {', '.join(PLANS)}")
    if np < 1:
        raise InputError(f"--np must be at least 1, got {np}")
    engine_spec(engine).options(device=device)  # an unknown engine, or a device it lacks: said now
    plan = PLANS[size] if plan is None else plan
    if plan.size != size:
        raise InputError(f"the plan is for size {plan.size!r}, not {size!r}")
    chosen = select_flows(flows)
    options = Options(size, Path(out), np, engine, progress, resume, device, chosen, fill)
    record = open_folder(options.out, size)
    keys = [f.key for f in chosen]
    if record.get("plan") != json.loads(json.dumps(asdict(plan))) or record.get("flows", list(FLOW_KEYS)) != keys:
        record["plan"] = asdict(plan)
        record["flows"] = keys
        _write_marker(options.out, record)
    store = StageStore(options.out)
    if progress:
        estimate = estimate_seconds(plan, np, chosen, fill)
        done = [name for name in estimate if (options.out / name / "stage.json").is_file()]
        left = sum(v for k, v in estimate.items() if k not in done)
        print(f"granel reproduce --size {size}: {len(chosen)} flow{'s' if len(chosen) > 1 else ''} "
              f"({', '.join(keys)}); estimated "
              f"{left / 60:.0f} min of simulation on {np} rank{'s' if np > 1 else ''}"
              + (f" ({len(done)} simulation stage{'s' if len(done) > 1 else ''} already done)" if done else "")
              + ", then the analysis", file=sys.stderr, flush=True)
    main_width = flow_scenario(SERIES_FLOW, plan, fill).geometry.width if SERIES_FLOW in chosen else None
    n_series = 3 * sum(1 for w in plan.series_widths if w != main_width) + 1 if size_series else 0
    reporter = _Reporter(progress, 3 * len(chosen) + 4 + n_series)
    sims = simulate_flows(store, plan, options, reporter)
    measured, tracked = measure_flows(store, sims, options, reporter)
    series = run_size_series(store, plan, options, reporter, sims, measured, tracked) if size_series else None
    sizes, analysis = analyse_flows(store, sims, measured, tracked, plan, options, reporter, series)
    reporter.start("figures", "every figure as PNG")
    figures = store.run("figures", _figures_inputs(analysis, sims),
                        _figures_stage(sims, measured, tracked, analysis, plan, progress))
    reporter.done(figures)
    reporter.start("report", "report.html, report.md, numbers.json")
    numbers = json.loads(analysis.path("numbers.json").read_text())
    results = [*sims.values(), *measured.values(), *tracked.values(), *([series] if series else []), sizes,
               analysis, figures]
    report = write_report(options.out, numbers, figures, results)
    if progress:
        total = sum(r.seconds for r in results)
        print(f"      reproduction finished: {total:.0f} s in this run ({sum(r.reused for r in results)} of "
              f"{len(results)} stages reused)", file=sys.stderr)
    return report
