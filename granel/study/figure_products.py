"""What the figures draw, computed by the analysis stage and kept among its products.

The analysis stage (:func:`write_figure_products`, beside ``numbers.json``) writes one file per flow,
``figures-<key>.nc``, whose netCDF groups hold every array a figure draws that is not a frame of the run:

``shown``
    the 2.5d cells at the time the flow is shown (the maps, figs. 2 and 3);
``states``
    the 5d boxes before the flow, at the time shown and after the arrest (the principal directions,
    fig. 4), one record each;
``steady``
    the 2.5d cells of the steady window, the pusher blanked as the numbers blank it, with the
    variables the scatter plots draw (phi-|I0|, mu(I));
``lode``
    the Lode parameter of the steady cells inside the packing, flowing and static;
``coaxiality``
    the distribution of the T0-D0 angle on the steady boxes, instantaneous and over the 20-snapshot
    window, in each plane (:class:`~granel.measurement.coaxiality.CoaxialityPlane`), at each |D0|
    threshold of the figure;
``codirection``
    arccos(T0:D0 / |T0||D0|) of the deforming steady boxes;
``fluidity``
    the steady window's time-averaged fields of the fluidity model, its nonlocal and local solutions
    and the nonlocal solution in each other reading of the boundary condition;
``tracers``
    the tracer histories restricted to the material.

A flow without a steady window (or without contact forces) has ``shown`` and ``states`` only, and
``tracers`` where tracers were seeded. The figures stage reads these files (:func:`read_figure_products`)
and the run's frames and computes nothing; :func:`figure_data` computes the same in memory, for a
caller that holds opened flows only and for an analysis stage written by a granel before these
products (``granel figures`` on an old folder says so and computes them).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import xarray as xr

from ..measurement.coaxiality import CoaxialityPlane, CoaxialityStats
from .numbers import FlowNumbers, Numbers

__all__ = ["FlowFigureData", "figure_data", "write_figure_products", "read_figure_products", "product_name",
           "MAP_VARIABLES", "STEADY_VARIABLES"]

#: the fields the maps of the time shown draw (and the particle count that blanks empty cells)
MAP_VARIABLES = ("mu", "phi", "D0_norm", "n_particles")
#: the fields of the boxes the principal-direction figure draws
STATE_VARIABLES = ("T0", "D0", "D0_norm", "phi", "n_particles")
#: the fields of the steady cells the scatter plots draw (phi-|I0|, mu(I) and its residual map)
STEADY_VARIABLES = ("phi", "I0", "I0_gamma", "mu", "n_particles")
#: the coaxiality distributions: (window in snapshots, name of the variables' prefix)
COAXIALITY_WINDOWS = ((1, "instantaneous"), (20, "window20"))


def product_name(key: str) -> str:
    """The analysis stage's figure product of the flow ``key``."""
    return f"figures-{key}.nc"


@dataclass
class FlowFigureData:
    """What the figures draw of one flow besides the run's frames (each part a Dataset, None where the
    flow has none; the module's docstring says what each holds)."""

    shown: xr.Dataset
    states: xr.Dataset
    steady: xr.Dataset | None = None
    lode: xr.Dataset | None = None
    coaxiality: xr.Dataset | None = None
    codirection: xr.Dataset | None = None
    fluidity: xr.Dataset | None = None
    tracers: xr.Dataset | None = None

    def coaxiality_stats(self, window: int, plane: CoaxialityPlane) -> list[CoaxialityStats] | None:
        """The angle's statistics at each threshold of the figure (``window`` snapshots, in ``plane``), or
        None where the steady window holds no such window."""
        name = dict(COAXIALITY_WINDOWS)[window]
        ds = self.coaxiality
        if ds is None or f"{name}_{plane}_mean" not in ds:
            return None
        v = lambda part: ds[f"{name}_{plane}_{part}"].values  # noqa: E731
        edges = ds["bin_edges"].values
        return [CoaxialityStats(float(t), plane, int(n), float(m), float(md), float(s), h, edges)
                for t, n, m, md, s, h in zip(ds.threshold.values, v("n"), v("mean"), v("median"), v("std"),
                                             v("histogram"))]

    def lode_values(self) -> dict[str, np.ndarray]:
        """{"flowing": b, "static": b}: the Lode parameters of the steady cells inside the packing."""
        return {state: self.lode[state].values for state in ("flowing", "static")}

    def fluidity_fields(self) -> dict:
        """The steady window's time-averaged fields of the fluidity model, as
        :func:`granel.study.fluidity.steady_average` returns them."""
        ds = self.fluidity
        out = {name: ds[name].values for name in ("phi", "dv", "p", "mu", "gamma_dot", "g", "mask")}
        return {**out, "dx": float(ds["dx"]), "dz": float(ds["dz"]), "x": ds.x.values, "z": ds.z.values}

    def predicted(self) -> dict | None:
        """The fluidity model's g, nonlocal and local, with the parameters fitted on the flow; None where
        none was fitted."""
        ds = self.fluidity
        if ds is None or "g_nonlocal" not in ds:
            return None
        return {"g_nonlocal": ds["g_nonlocal"].values, "g_local": ds["g_local"].values}

    def readings(self) -> dict:
        """reading -> (label, g): the nonlocal model's g in each other reading of the boundary condition."""
        ds = self.fluidity
        names = sorted((v for v in ds.data_vars if v.startswith("reading_")), key=lambda v: int(v.split("_")[1]))
        return {ds[v].attrs["reading"]: (ds[v].attrs["label"], ds[v].values) for v in names}


def figure_data(flows: dict, numbers: Numbers | dict, plan) -> dict[str, FlowFigureData]:
    """Every flow's :class:`FlowFigureData`, computed from its opened products (``flows``: key ->
    :class:`~granel.study.products.FlowData`) and the analysis' numbers."""
    numbers = Numbers.of(numbers)
    return {key: _flow_data(flow, numbers.flows[key], numbers, plan) for key, flow in flows.items()}


def _flow_data(flow, info: FlowNumbers, numbers: Numbers, plan) -> FlowFigureData:
    from .analysis import flow_tracers, steady_fields

    frames = [0, info.shown_frame] + ([info.after_frame] if info.after_frame is not None else [])
    data = FlowFigureData(shown=flow.cells.isel(time=info.shown_frame)[list(MAP_VARIABLES)],
                          states=flow.boxes.isel(time=frames)[list(STATE_VARIABLES)],
                          tracers=flow_tracers(flow, plan.arrest_time))
    pair = steady_fields(flow, info.steady, plan.arrest_time) if flow.key in numbers.steady_flows else None
    if pair is None:
        return data
    cells, boxes = pair
    data.steady = cells[list(STEADY_VARIABLES)]
    data.lode = _lode(cells, numbers.threshold)
    data.coaxiality = _coaxiality(boxes, numbers.threshold)
    data.codirection = _codirection(boxes, numbers.threshold)
    data.fluidity = _fluidity(cells, info.more.get("fluidity") or {})
    return data


def _lode(cells: xr.Dataset, threshold: float) -> xr.Dataset:
    from .postulates import lode_by_state

    split = lode_by_state(cells, threshold)
    return xr.Dataset({state: (state, values) for state, values in split.items()})


def _coaxiality(boxes: xr.Dataset, threshold: float) -> xr.Dataset:
    """The angle's statistics at the figure's thresholds: the analysis' one and every larger one of
    :data:`~granel.study.readings.THRESHOLDS`."""
    from ..measurement import coaxiality_vs_threshold
    from .readings import THRESHOLDS
    from .windows import windowed

    thresholds = [threshold] + [t for t in THRESHOLDS if t > threshold]
    out = {}
    edges = None
    for window, name in COAXIALITY_WINDOWS:
        ds = boxes if window == 1 else windowed(boxes, window)
        if ds is None:
            continue
        for plane in CoaxialityPlane:
            if plane.field not in ds:  # boxes measured by an earlier granel
                continue
            stats = coaxiality_vs_threshold(ds, thresholds, plane=plane)
            edges = stats[0].bin_edges
            for part in ("n", "mean", "median", "std"):
                out[f"{name}_{plane}_{part}"] = ("threshold", np.array([getattr(s, part if part != "n" else
                                                                                 "n_elements") for s in stats]))
            out[f"{name}_{plane}_histogram"] = (("threshold", "bin"), np.stack([s.histogram for s in stats]))
    coords = {"threshold": np.asarray(thresholds, dtype=np.float64)}
    if edges is not None:
        out["bin_edges"] = ("edge", edges)
    return xr.Dataset(out, coords=coords)


def _codirection(boxes: xr.Dataset, threshold: float) -> xr.Dataset:
    from ..statistics.intervals import tensor_angle

    angle = tensor_angle(boxes["T0"].transpose(..., "i", "j").values, boxes["D0"].transpose(..., "i", "j").values)
    angle = angle[boxes["D0_norm"].transpose(*boxes["T0"].dims[:-2]).values > threshold]
    return xr.Dataset({"angle": ("element", angle)})


def _fluidity(cells: xr.Dataset, record: dict) -> xr.Dataset | None:
    """The fluidity model's maps where its tests ran: the averaged fields (the collapse), and where the
    model was fitted its solutions (the maps)."""
    from .fluidity import predict, reading_maps, steady_average

    fit = record.get("solution") or {}
    if not record.get("collapse") and "A" not in fit:
        return None
    fields = steady_average(cells)
    xz = ("x", "z")
    ds = xr.Dataset({name: (xz, fields[name]) for name in ("phi", "dv", "p", "mu", "gamma_dot", "g", "mask")},
                    coords={"x": fields["x"], "z": fields["z"]})
    ds["dx"], ds["dz"] = fields["dx"], fields["dz"]
    if "A" in fit:
        d, rho_s = float(cells.attrs["diameter"]), float(cells.attrs["rho_s"])
        pred = predict(fields, fit["A"]["value"], fit["mu_s"]["value"], fit["b"]["value"],
                       (fit["local"]["mu_s"], fit["local"]["b"]), d, rho_s)
        ds["g_nonlocal"], ds["g_local"] = (xz, pred["g_nonlocal"]), (xz, pred["g_local"])
        for n, (reading, (label, g)) in enumerate(reading_maps(fields, record, d, rho_s).items()):
            ds[f"reading_{n}"] = xr.DataArray(g, dims=xz, attrs={"reading": reading, "label": label})
    return ds


# ------------------------------------------------------------------ the products' files


def write_figure_products(flows: dict, numbers: Numbers | dict, plan, folder) -> list[str]:
    """Compute every flow's figure data (:func:`figure_data`) from the numbers as ``numbers.json`` holds
    them and write them into the analysis stage's ``folder``; the names written (the stage's products)."""
    stored = Numbers.from_dict(json.loads(json.dumps(Numbers.of(numbers).to_dict())))  # as the figures read them
    names = []
    for key, data in figure_data(flows, stored, plan).items():
        parts = {f.name: getattr(data, f.name) for f in fields(data) if getattr(data, f.name) is not None}
        tree = xr.DataTree.from_dict({f"/{name}": _storable(ds) for name, ds in parts.items()})
        tree.to_netcdf(Path(folder) / product_name(key), engine="netcdf4")
        names.append(product_name(key))
    return names


def read_figure_products(source, keys) -> dict[str, FlowFigureData] | None:
    """The figure data of the flows ``keys`` from an analysis stage (its
    :class:`~granel.study.stages.StageResult`, or its folder); None where that stage holds none (made by
    a granel before these products)."""
    folder = Path(getattr(source, "folder", source))
    listed = getattr(source, "products", None)
    paths = {key: folder / product_name(key) for key in keys}
    if any((listed is not None and product_name(k) not in listed) or not p.is_file() for k, p in paths.items()):
        return None
    out = {}
    for key, path in paths.items():
        with xr.open_datatree(path, engine="netcdf4") as tree:
            parts = {name: tree[name].to_dataset().load() for name in tree.children}
        out[key] = FlowFigureData(**parts)
    return out


def _storable(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` as netCDF stores it: no encoding carried over from the file it was read from, attributes
    netCDF can hold (a flag as 0 or 1, None left out, a dict or list as JSON)."""
    ds = ds.drop_encoding()
    ds.attrs = _attrs(ds.attrs)
    for variable in ds.variables.values():
        variable.attrs = _attrs(variable.attrs)
    return ds


def _attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        if v is None:
            continue
        out[k] = int(v) if isinstance(v, (bool, np.bool_)) else json.dumps(v) if isinstance(v, (dict, list, tuple)) \
            else v
    return out
