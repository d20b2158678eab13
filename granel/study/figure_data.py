"""What every figure of the report draws, selected from the analysis stage's products and ``numbers.json``.

The plots (:mod:`granel.study.figures`, :mod:`granel.study.maps`) only draw: each takes the data
and a path. This module holds the other half of each figure: a :class:`Figure` row of
:data:`FIGURES`, with its captions and a function that turns the reproduction's products
(:class:`Products`) into :class:`Drawing` objects, one per PNG file. A row only selects: what a
figure draws that is computed (the steady fields, the coaxiality's distributions, the fluidity
model's solutions, the tracers in the material) the analysis stage computed and wrote
(:mod:`granel.study.figure_products`); a row reads it there, the numbers and the run's frames.
A new figure of the reproduction is its plot in ``figures.py``, what it needs computed in
``figure_products.py`` and its row here; :func:`granel.study.drawing.draw_figures` draws every row
and the report (:mod:`granel.study.report`) takes the captions from the rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from ..measurement.coaxiality import CoaxialityPlane
from . import figures as fg
from . import maps as mp
from .figure_products import FlowFigureData
from .numbers import FlowNumbers, Numbers
from .plans import Plan
from .products import FlowData
from .records import estimate_from_dict
from .published import STUDY

__all__ = ["Drawing", "Figure", "FIGURES", "Products", "caption"]


@dataclass(frozen=True)
class Drawing:
    """One PNG file: its name, the plot that draws it and the plot's keyword arguments besides ``path``."""

    name: str
    plot: Callable
    data: dict

    def draw(self, path) -> None:
        self.plot(path=path, **self.data)


@dataclass
class Products:
    """The reproduction's products as the figures read them: the opened flows (their runs' frames), the
    numbers, the plan and each flow's figure data (:class:`~granel.study.figure_products.FlowFigureData`,
    the analysis stage's products; None: computed now from the flows, for a caller that holds opened
    flows only)."""

    flows: dict[str, FlowData]
    numbers: Numbers
    plan: Plan
    #: flow key -> what its figures draw besides the run's frames
    data: dict[str, FlowFigureData] | None = None
    #: flow key -> its figure data, for the flows with a steady window whose stress statistics the numbers
    #: hold (``numbers.steady_flows``): what every figure of the flowing state draws
    steady: dict[str, FlowFigureData] = field(init=False)
    #: flow label -> tracer histories restricted to the material
    material: dict = field(init=False)

    def __post_init__(self):
        self.numbers = Numbers.of(self.numbers)
        if self.data is None:
            from .figure_products import figure_data

            self.data = figure_data(self.flows, self.numbers, self.plan)
        self.steady = {k: self.data[k] for k in self.flows if self.data[k].steady is not None}
        self.material = {self.flows[k].label: self.data[k].tracers for k in self.flows
                         if self.data[k].tracers is not None}

    @property
    def info(self) -> dict[str, FlowNumbers]:
        """The numbers of each flow."""
        return self.numbers.flows

    @property
    def threshold(self) -> float:
        """The |D0| above which an element is deforming (1/tau)."""
        return self.numbers.threshold

    def label(self, key: str) -> str:
        return self.flows[key].label

    @property
    def during(self) -> str:
        """The steady windows of the flows, as a title says them."""
        return "steady flow: " + "; ".join(
            f"{self.label(k)} t = {self.info[k].steady.t_start:.1f}-{self.info[k].steady.t_stop:.1f} tau"
            for k in self.steady)

    @property
    def during_lines(self) -> str:
        """:attr:`during` on one line per flow, for narrow figures."""
        return self.during.replace(": ", ":\n", 1).replace("; ", "\n")

    @property
    def planes(self) -> tuple[tuple[CoaxialityPlane, str], ...]:
        """(reading, file suffix): the favoured reading of the coaxiality's axes in the main files, each
        other one in the files ending _3d, _3d_compressive, _projected or _xz."""
        favoured = CoaxialityPlane.of((self.numbers.favoured_reading or {}).get("plane", CoaxialityPlane.COMPRESSIVE))
        return ((favoured, ""),) + tuple((other, f"_{other}") for other in favoured.others)

    def shown(self, key: str) -> tuple[float, int]:
        """(time, frame) at which a flow is shown."""
        return self.info[key].shown_time, self.info[key].shown_frame


@dataclass(frozen=True)
class Figure:
    """One figure of the report, or a family of files (one per flow or per reading): the captions of its
    files and the function that makes its drawings from the products (none where the data are missing)."""

    captions: dict[str, str]
    drawings: Callable[[Products], Iterator[Drawing]]


#: every figure of the report, in the order they are drawn
FIGURES: list[Figure] = []


def figure(files: dict[str, str]):
    """Register a function of the products (yielding :class:`Drawing` objects) as a figure whose files
    have the captions ``files`` (file name -> caption)."""

    def register(make):
        FIGURES.append(Figure(files, make))
        return make

    return register


#: the caption of a flow's principal-direction file where the flow is not one of the study's (granel study)
PRINCIPAL_CAPTION = ("Principal directions on 5d boxes in the favoured reading (T0's and D0's most compressive "
                     "axes, the study's maximal eigenvectors, marked among the 3D axes drawn on x-z): at the first "
                     "frame, during the steady flow and, where the flow was arrested, after; and the contact-force "
                     "network (as the study's fig. 4).")


def caption(name: str) -> str:
    """The caption of a figure file: its own, or for the other reading of the coaxiality's plane its
    main file's with a note; the name itself where no figure has one."""
    captions = {n: c for f in FIGURES for n, c in f.captions.items()}
    if name in captions:
        return captions[name]
    twin = next((p for p in sorted(CoaxialityPlane, key=lambda p: -len(p.value)) if name.endswith(f"_{p}.png")), None)
    if name.startswith("04_principal_") and twin is None:
        return PRINCIPAL_CAPTION
    if name.startswith("16_fluidity_maps_"):
        return captions["16_fluidity_maps_tall-drain.png"].replace(" (tall silo drainage)", "") + \
            f" ({name[len('16_fluidity_maps_'):-4]})"
    if twin is not None:
        main = name[: -len(f"_{twin}.png")] + ".png"
        text = captions.get(main) or (PRINCIPAL_CAPTION if main.startswith("04_principal_") else None)
        if text:
            return text + f" Another reading of the axes: {twin.label}."
    return name


def _title(flow: FlowData, t: float) -> str:
    return f"{flow.label}, t = {t:.1f} tau"


@figure(files={"01_element.png": "One granular element: the particles whose centres lie in a 2.5d x 8d x 2.5d "
                                 "cell above the slit (study fig. 1)."})
def element(p: Products):
    """One granular element, in the flowing region above the slit of the first flow."""
    first = next(iter(p.flows))
    frame = p.flows[first].run[p.info[first].shown_frame]
    z_mid = 2.5 * round(0.4 * float(np.quantile(frame.x[:, 2], 0.95)) / 2.5)
    yield Drawing("01_element.png", mp.element_figure, dict(frame=frame, lo=(0.0, frame.box.lo[1], z_mid),
                                                            hi=(2.5, frame.box.hi[1], z_mid + 2.5)))


@figure(files={"02_maps_cells.png": "mu, phi and |D0| on 2.5d cells at the times shown (study figs. 2 and 3).",
               "03_maps_particles.png": "The same fields, each particle coloured by the value of its cell, as the "
                                        "study draws them."})
def maps(p: Products):
    """Maps at the times shown, as cells and as particles coloured by their cell's value."""
    panels, frames = {}, {}
    for key, f in p.flows.items():
        t, k = p.shown(key)
        panels[_title(f, t)] = p.data[key].shown
        frames[_title(f, t)] = f.run[k]
    yield Drawing("02_maps_cells.png", mp.flow_maps,
                  dict(panels=panels, title="cells 2.5d x 8d x 2.5d at the times shown"))
    yield Drawing("03_maps_particles.png", mp.flow_maps,
                  dict(panels=panels, frames=frames, title="particles coloured by their cell's value"))


@figure(files={
    "04_principal_tall-drain.png": "Principal directions on 5d boxes in the favoured reading (the 3D axes drawn on "
                                   "the x-z plane, T0's and D0's most compressive axes, the study's maximal "
                                   "eigenvectors, in red and blue), tall silo drainage: before the flow, during it "
                                   "(study fig. 4), after the arrest (study fig. S4); and the contact-force network "
                                   "above the slit.",
    "04_principal_wide-drain.png": "Principal directions on 5d boxes in the favoured reading, wide silo drainage: before "
                                   "the flow (the wide silo's initial state, study fig. S1), during it (fig. S2), after "
                                   "the arrest (fig. S4).",
    "04_principal_push.png": "Principal directions on 5d boxes in the favoured reading, pushing: before the flow "
                             "(study fig. S1), during it (fig. S3), after the arrest (fig. S4); force network above "
                             "the pusher's edge."})
def principal(p: Products):
    """Principal directions before the flow, during it and after the arrest (study fig. 4 and S1-S4)."""
    arrest = p.plan.arrest_time
    for key, f in p.flows.items():
        t, k = p.shown(key)
        boxes = p.data[key].states  # before the flow, at the time shown, after the arrest
        states = {f"before the flow, t = {float(boxes.time[0]):.1f} tau": boxes.isel(time=0),
                  f"during the flow, t = {t:.1f} tau": boxes.isel(time=1)}
        if p.info[key].after_frame is not None:
            states[f"after the arrest (at {arrest:g}), t = {float(boxes.time[2]):.1f} tau"] = boxes.isel(time=2)
        during_frame = f.run[k]
        half = min(6.0, 0.4 * (during_frame.box.hi[0] - during_frame.box.lo[0]))
        top = float(np.quantile(during_frame.x[:, 2], 0.95))
        base = 1.0 if f.boundary is None else float(f.boundary.floor(0.0))  # above a pusher's frozen layer
        z0 = max(0.0, min(base, top - 2 * half))
        region = (-half, half, z0, z0 + 2 * half)
        drawn = set()  # the compressive pair in 3D and projected draw the same axes: one file
        for plane, suffix in p.planes:
            if mp.drawing_of(plane) in drawn:
                continue
            drawn.add(mp.drawing_of(plane))
            network = (during_frame, region) if len(during_frame.contacts) else None  # no contacts: no network
            yield Drawing(f"04_principal_{key}{suffix}.png", mp.principal_figure, dict(
                states=states, threshold=p.threshold, network=network, plane=plane,
                title=f"{f.label}: principal directions, 5d boxes"))


@figure(files={"05_phi_I0.png": "phi against |I0| (Frobenius |D0|) for the cells inside the packing during steady "
                                "flow, with the pooled fit, each flow's own line (dashed) and the study's two "
                                "readings of its printed line (grey, dotted and dash-dotted) (study fig. 5).",
               "05_phi_I0_gamma.png": "phi against |I0| computed with gamma_dot = sqrt(2 D0:D0) instead of |D0|."})
def phi_I0(p: Products):
    """phi against |I0| during steady flow (study fig. 5), in each norm of D0."""
    from .postulates import PhiI0Fit

    if not p.steady:
        return
    for norm, suffix in (("frobenius", ""), ("gamma_dot", "_gamma")):
        rec = p.numbers.pooled["phi_I0"][norm]
        fit = PhiI0Fit(norm, estimate_from_dict(rec["slope"]), estimate_from_dict(rec["intercept"]), rec["n_cells"],
                       rec["reading"])
        n_t = rec["n_frames_per_flow"]
        test = p.numbers.pooled.get("phi_I0_collapse") if norm == "frobenius" else None
        per_flow = {p.label(k): (v["slope"]["value"], v["at_reference"]["value"], test["reference_I0"])
                    for k, v in test["per_flow"].items() if v["slope"]["value"] is not None} if test else None
        printed, phi0 = STUDY["phi_I0_slope"].value, STUDY["phi_I0_intercept"].value
        study = {f"study, read phi = {phi0:g} - {printed:g} |I0|": (phi0, -printed),
                 f"study, read |I0| = {printed:g} ({phi0:g} - phi)": (phi0, -1.0 / printed)}
        yield Drawing(f"05_phi_I0{suffix}.png", fg.phi_I0_figure, dict(
            flows={p.label(k): d.steady.isel(time=slice(0, n_t)) for k, d in p.steady.items()}, fit=fit,
            per_flow=per_flow, study=study,
            title=f"phi against |I0|, 2.5d cells inside the packing,\nthe first {n_t} frames of each {p.during_lines}"))


@figure(files={"06_lagrangian.png": "Lagrangian elements: paths in (phi, raw mu), the failing tracers bold with "
                                    "their fall marked and the study's critical mu 0.6 drawn, and phi against "
                                    "the Hencky strain |E| (study fig. 6).",
               "17_dilation_readings.png": "Beyond the study's reading: the critical mu of the failing tracers in "
                                           "every reading (mu smoothing, the fall, its reference, the estimator), "
                                           "median with interval, upper quartile and 90 % point, against 0.6; and "
                                           "the peak mu of the tracers that never dilate."})
def lagrangian(p: Products):
    """Lagrangian elements from the start to the arrest (study fig. 6), and the dilation mu's readings."""
    from . import dilation_figures as dfg
    from .published import STUDY

    if p.material:
        arrest = p.plan.arrest_time
        until = f"the arrest at {arrest:g} tau" if np.isfinite(arrest) else "the end of the run (no arrest)"
        yield Drawing("06_lagrangian.png", dfg.lagrangian_figure, dict(
            histories=p.material, arrest_time=arrest, critical_mu=STUDY["dilation_mu"].value,
            title=f"Lagrangian elements (5d x 8d x 5d) from t = 0 to {until}"))
    family = (p.numbers.lagrangian or {}).get("dilation_readings")
    if family:
        yield Drawing("17_dilation_readings.png", dfg.dilation_readings_figure, dict(
            family=family, title="the dilation mu of failing Lagrangian elements in every reading, the flows pooled"))


@figure(files={"07_coaxiality.png": "The T0-D0 principal-direction angle on 5d boxes in the favoured reading (the "
                                    "most compressive axes in 3D; the study gives numbers, no figure), "
                                    "instantaneous and with a 20-snapshot window, and its mean against the |D0| "
                                    "threshold with 95 % intervals and the study's values."})
def coaxiality(p: Products):
    """The distributions of the coaxiality angle (instantaneous, 20-snapshot window) and its mean against
    the |D0| threshold, in each plane."""
    from .published import STUDY
    from .readings import THRESHOLDS, WINDOW, reading_name

    if not p.steady:
        return
    thresholds = [p.threshold] + [t for t in THRESHOLDS if t > p.threshold]
    references = {"the study, instantaneous": STUDY["coaxiality_instantaneous"].value,
                  f"the study, {WINDOW}-snapshot window": STUDY["coaxiality_window20"].value}
    for plane, suffix in p.planes:
        distributions, intervals = {}, {}  # the distributions that have an element above the threshold
        for key, d in p.steady.items():
            by_threshold = {r["threshold"]: r for r in p.info[key].coaxiality.get("by_threshold", [])}
            for window, name in ((1, "instantaneous"), (WINDOW, f"{WINDOW}-snapshot window")):
                stats = d.coaxiality_stats(window, plane)
                if stats is None or not stats[0].n_elements:
                    continue
                label = f"{p.label(key)}, {name}"
                distributions[label] = stats
                reading = reading_name(window, plane)
                bars = []
                for t in thresholds:
                    e = ((by_threshold.get(t, {}).get("readings") or {}).get(reading) or {}).get("estimate")
                    bars.append(None if not e else (e["low"], e["high"]))
                intervals[label] = bars
        if distributions:
            yield Drawing(f"07_coaxiality{suffix}.png", fg.coaxiality_figure, dict(
                fields=distributions, thresholds=thresholds, plane=plane, intervals=intervals, references=references,
                title=f"coaxiality of T0 and D0 on 5d boxes, {plane.label}, {p.during_lines}"))


@figure(files={"08_coaxiality_windows.png": "The mean angle in the favoured reading against the window length, and "
                                            "the codirectionality of T0 and D0 as tensors."})
def coaxiality_windows(p: Products):
    """The mean angle against the window length, and the codirectionality of T0 and D0 as tensors."""
    codir = {}
    for key, d in p.steady.items():
        angle = d.codirection["angle"].values
        if np.isfinite(angle).any():
            codir[p.label(key)] = angle
    for plane, suffix in p.planes:
        old_column = "mean" if plane is CoaxialityPlane.THREE_D else "mean_xz"  # reports before the four readings
        by_window = {p.label(k): [(r["window"], (r.get("means") or {}).get(str(plane), r.get(old_column)))
                                  for r in p.info[k].coaxiality["by_window"]]
                     for k in p.steady}
        if codir and any(m is not None for rows in by_window.values() for _, m in rows):
            yield Drawing(f"08_coaxiality_windows{suffix}.png", fg.coaxiality_detail_figure, dict(
                by_window=by_window, codirection=codir, threshold=p.threshold, plane=plane,
                title=f"5d boxes, window length ({plane.label}) and codirectionality, {p.during_lines}"))


@figure(files={"09_element_size.png": "Beyond the study: spread of mu, phi and the coaxiality angle, and the fraction "
                                      "of degenerate cells, against the element size."})
def element_size(p: Products):
    """Beyond the study: the spread of the fields against the element size."""
    sizes = p.numbers.element_size
    if sizes and any(r["n_cells"] for r in sizes["sizes"]):
        yield Drawing("09_element_size.png", fg.element_size_figure, dict(sizes=sizes))


@figure(files={"10_lode.png": "Beyond the study: the Lode parameter of the stress, flowing against static cells.",
               "11_mu_I.png": "Beyond the study: mu against the inertial number I, the fitted mu(I) form, its "
                              "residual, and where it fails."})
def rheology(p: Products):
    """Beyond the study: the intermediate principal stress and the local mu(I) rheology."""
    if not p.steady:
        return
    parts = [d.lode_values() for d in p.steady.values()]  # the flows pooled
    yield Drawing("10_lode.png", fg.lode_figure, dict(
        fields={state: np.concatenate([v[state] for v in parts]) for state in ("flowing", "static")},
        threshold=p.threshold,
        title=f"intermediate principal stress, 2.5d cells,\n{p.during_lines}"))
    widest = max(p.steady, key=lambda k: p.steady[k].steady.sizes["x"])
    yield Drawing("11_mu_I.png", fg.mu_I_figure, dict(
        flows={p.label(k): d.steady for k, d in p.steady.items()}, fit=p.numbers.pooled["mu_I"],
        residual_map=(p.label(widest), p.steady[widest].steady),
        title=f"local mu(I) rheology, 2.5d cells, {p.during_lines}"))


@figure(files={"12_steady.png": "The discharge (drains) and the mean speed (push) against time, with the detected "
                                "steady window and the arrest."})
def steady(p: Products):
    """The steady-flow signal of each flow, its window and the arrest."""
    series = {p.label(k): {**p.info[k].steady_series, "arrest_time": p.plan.arrest_time,
                           "steady": (p.info[k].steady.t_start, p.info[k].steady.t_stop)
                           if p.info[k].steady else None}
              for k in p.flows}
    yield Drawing("12_steady.png", fg.steady_figure, dict(series=series))


@figure(files={"13_walls.png": "The wall test: each headline number (mu's 5 %, median and 95 %; the coaxiality in each "
                               "plane, instantaneous and windowed; the phi-|I0| slope and intercept) against the "
                               "distance from the walls, the base and the free surface within which elements are left "
                               "out (0: all), with 95 % intervals and the study's values."})
def walls(p: Products):
    """Beyond the study: the headline numbers without the elements near the boundaries."""
    if any(f.away_from_walls for f in p.info.values()):
        yield Drawing("13_walls.png", fg.walls_figure, dict(
            numbers=p.numbers, title="the wall test: headline numbers without the elements near the side walls, "
                                     "the base and the free surface, steady flow"))


@figure(files={"14_size_series.png": "The size series: the tall drain's headline numbers against the container width, "
                                     "with intervals; the study's values dotted and its 50d width dashed."})
def size_series(p: Products):
    """The size series: the tall drain's headline numbers against the container width."""
    if len(p.numbers.size_series or []) >= 2:
        yield Drawing("14_size_series.png", fg.size_series_figure, dict(numbers=p.numbers))


@figure(files={"15_fluidity_collapse.png": "Beyond the study: g d / dv against phi for every element inside the "
                                           "packing in steady flow (time-averaged), with the better fitted F(phi), "
                                           "and with phi shuffled among the elements as the control (Zhang & Kamrin "
                                           "2017)."})
def fluidity_collapse(p: Products):
    """Test 1 of the fluidity model: does g d / dv collapse onto a function of phi?"""
    from .fluidity_figures import fluidity_collapse_figure

    flows = {p.label(k): (d.fluidity_fields(), (p.info[k].more.get("fluidity") or {}).get("collapse"))
             for k, d in p.steady.items() if (p.info[k].more.get("fluidity") or {}).get("collapse")}
    if flows:
        yield Drawing("15_fluidity_collapse.png", fluidity_collapse_figure, dict(
            flows=flows, title=f"g d / $\\delta v$ against $\\phi$, 2.5d cells, time-averaged, {p.during_lines}"))


@figure(files={"16_fluidity_maps_tall-drain.png": "Beyond the study: the fluidity g = gamma_dot / mu measured, and "
                                                  "solved by the nonlocal model and the local law from the measured "
                                                  "stresses with the parameters fitted on this flow; the shear rates "
                                                  "they predict against the DEM's; in the third row, the nonlocal "
                                                  "model's shear rate in the other readings of the boundary "
                                                  "condition on g, each fitted on its own (docs/fluidity.md) "
                                                  "(tall silo drainage)."})
def fluidity_maps(p: Products):
    """Tests 2 and 3 of the fluidity model, as maps: the model's g and gamma_dot against the measured."""
    from .fluidity_figures import fluidity_maps_figure

    for key, d in p.steady.items():
        fit = (p.info[key].more.get("fluidity") or {}).get("solution") or {}
        if "A" not in fit:
            continue
        yield Drawing(f"16_fluidity_maps_{key}.png", fluidity_maps_figure, dict(
            fields=d.fluidity_fields(), predicted=d.predicted(), readings=d.readings(),
            title=f"{p.label(key)}: the nonlocal fluidity model (zero gradient at the faces: A "
            f"{fit['A']['value']:.3g}, mu_s {fit['mu_s']['value']:.3g}, b {fit['b']['value']:.3g}) against the DEM"))
