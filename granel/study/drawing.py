"""Every figure of a reproduction, drawn from its stored products and ``numbers.json``
(:func:`draw_figures`; ``granel figures DIR`` redraws them). The plots themselves are in
:mod:`granel.study.figures`."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from .plans import FLOW_BY_KEY, Plan

__all__ = ["draw_figures"]


def _estimate(d: dict):
    from ..statistics.intervals import Estimate

    return Estimate(*(math.nan if d[k] is None else d[k] for k in ("value", "low", "high")), d["level"],
                    d["block_length"], math.nan if d["n_independent"] is None else d["n_independent"])


def _title(flow: dict, t: float) -> str:
    return f"{flow['label']}, t = {t:.1f} tau"


def draw_figures(flows: dict, numbers: dict, folder: Path, plan: Plan, progress: bool = False) -> list[str]:
    """Every figure of the report, from opened stage products and the analysis' numbers."""
    from . import figures as fg
    from . import maps as mp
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
    save("01_element.png", lambda p: mp.element_figure(frame, (0.0, frame.box.lo[1], z_mid),
                                                       (2.5, frame.box.hi[1], z_mid + 2.5), p))

    # figs. 2 and 3: maps at the times shown, as cells and as particles coloured by their cell's value
    panels, frames = {}, {}
    for key, f in flows.items():
        t = info[key]["shown_time"]
        ds = f["cells"].isel(time=info[key]["shown_frame"])
        panels[_title(f, t)] = ds
        frames[_title(f, t)] = f["run"][info[key]["shown_frame"]]
    save("02_maps_cells.png", lambda p: mp.flow_maps(panels, p, title="cells 2.5d x 8d x 2.5d at the times shown"))
    save("03_maps_particles.png", lambda p: mp.flow_maps(panels, p, frames=frames,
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
            save(f"04_principal_{key}{suffix}.png", lambda p: mp.principal_figure(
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
        from .readings import THRESHOLDS, WINDOW, reading_name
        from .windows import windowed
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
