"""The figures of the Lagrangian elements and of the dilation claim: the tracers' paths in (phi, mu)
with the failing ones and the study's critical mu marked (the study's fig. 6), and the critical mu in
every reading of :mod:`granel.study.dilation`."""

from __future__ import annotations

import numpy as np

from ..plotting import finite_pairs, label_axes
from .dilation import DILATION_DROP, ESTIMATORS, PHI_SMOOTHING, failure_index, running_mean
from .maps import NothingToDraw

__all__ = ["lagrangian_figure", "dilation_readings_figure"]

FLOW_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def lagrangian_figure(histories: dict, path, arrest_time: float = np.inf, title: str | None = None,
                      critical_mu: float | None = None):
    """Lagrangian elements (the study's fig. 6), one colour per flow: tracer paths in (phi, raw mu, as
    the study reads its cells), the failing tracers (the headline reading: phi over 3 snapshots 0.01
    below its start) drawn bold with their failure marked, the others thin; the study's ``critical_mu``
    as a line; and phi against the Hencky strain |E|, up to the arrest. Returns the Figure (also saved
    at ``path``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.4), layout="constrained")
    path_ax, strain_ax = fig.subplots(1, 2)
    for colour, (name, h) in zip(FLOW_COLOURS, histories.items()):
        keep = h.time.values < arrest_time - 1e-9
        phi = h.phi.values[:, keep]
        mu = h.mu.values[:, keep]
        e = h.E_norm.values[:, keep]
        fall = failure_index(running_mean(phi, PHI_SMOOTHING), DILATION_DROP, "start")
        n = n_fail = 0
        for k in range(phi.shape[0]):
            ok = np.isfinite(phi[k]) & np.isfinite(mu[k])
            if ok.sum() >= 2:
                failing = fall[k] >= 0
                path_ax.plot(phi[k, ok], mu[k, ok], color=colour, lw=1.1 if failing else 0.4,
                             alpha=0.8 if failing else 0.3)
                if failing and np.isfinite(mu[k, fall[k]]):
                    path_ax.plot([phi[k, fall[k]]], [mu[k, fall[k]]], "x", color="k", ms=4, mew=0.8)
                n += 1
                n_fail += int(failing)
        if n == 0 and not np.isfinite(phi).any():
            raise NothingToDraw("lagrangian_figure", f"flow {name!r} has no tracer with a history of phi")
        if n == 0:  # phi and strain without a stress (a run without contact forces): the right panel only
            path_ax.text(0.5, 0.5 - 0.08 * len(path_ax.texts), f"{name}: no mu (the run has no contact forces)",
                         transform=path_ax.transAxes, ha="center", fontsize=8, color=colour)
        else:
            path_ax.plot([], [], color=colour, label=f"{name} ({n} tracers, {n_fail} failing: bold)")
        ee, pp = finite_pairs(e, phi)
        strain_ax.scatter(ee, pp, s=3, alpha=0.3, color=colour, label=name, rasterized=True)
    if critical_mu is not None and path_ax.get_legend_handles_labels()[0]:
        path_ax.axhline(critical_mu, color="k", ls="--", lw=0.9, label=f"the study's critical $\\mu$ = {critical_mu:g}")
        path_ax.plot([], [], "x", color="k", label=f"where $\\phi$ has fallen {DILATION_DROP:g} below its start")
    label_axes(path_ax, "packing fraction $\\phi$ (dimensionless)", "$\\mu$ (raw, dimensionless)",
               "tracer paths in ($\\phi$, $\\mu$)", legend=bool(path_ax.get_legend_handles_labels()[0]))
    label_axes(strain_ax, "Hencky strain |E| = $\\sqrt{E:E}$ (dimensionless)", "packing fraction $\\phi$ (dimensionless)",
               "$\\phi$ against |E|", legend=True, markerscale=3)
    fig.suptitle(title or "Lagrangian granular elements (5d x 8d x 5d, from t = 0)")
    fig.savefig(path, dpi=110)
    return fig


def dilation_readings_figure(family: dict, path, title: str | None = None):
    """The critical mu of the failing tracers in every reading (``family``: numbers.json's
    ``lagrangian.dilation_readings``): per reading the median with its interval, the upper quartile and
    the 90 % point, grouped by estimator, against the study's value; and the converse, the peak mu of
    the tracers that never dilate, in the headline reading. Returns the Figure (also saved at ``path``)."""
    from matplotlib.figure import Figure

    readings = family["readings"]
    ref = family["reference"]
    fig = Figure(figsize=(12, 4.6), layout="constrained")
    ax, conv_ax = fig.subplots(1, 2, width_ratios=(3, 1))
    x, drawn, ticks = 0, 0, []
    for colour, estimator in zip(FLOW_COLOURS, ESTIMATORS):
        keys = [k for k in readings if k.endswith(f"_{estimator}")]
        start = x
        for k in keys:
            r = readings[k]["all"]
            if r["median"] is not None:
                low = r["low"] if r["low"] is not None else r["median"]
                high = r["high"] if r["high"] is not None else r["median"]
                ax.errorbar([x], [r["median"]], yerr=[[r["median"] - low], [high - r["median"]]], fmt="o", ms=3,
                            color=colour, lw=0.8, label=estimator.replace("_", " ") if x == start else None)
                ax.plot([x], [r["q75"]], "_", color=colour, ms=6)
                ax.plot([x], [r["q90"]], "^", color=colour, ms=3, alpha=0.6)
                drawn += 1
            x += 1
        ticks.append(((start + x - 1) / 2, estimator.replace("_", " ")))
        x += 2
    if drawn == 0:
        raise NothingToDraw("dilation_readings_figure", "no reading has a failing tracer")
    ax.axhline(ref, color="k", ls="--", lw=0.9, label=f"the study: about {ref:g}")
    ax.plot([], [], "_", color="0.3", label="upper quartile")
    ax.plot([], [], "^", color="0.3", label="90 % point")
    ax.set_xticks([t for t, _ in ticks], [w for _, w in ticks])
    label_axes(ax, "reading: within each estimator, mu raw / 3 / 5 snapshots x fall 0.005 / 0.01 / 0.02 x from "
               "the start / 0.635 / the running max", "critical $\\mu$ of failing tracers (dimensionless)",
               "median with its 95 % interval (bootstrap over tracers)", legend=True)
    conv = readings[family["default"]]["converse"]
    failing = readings[family["default"]]["all"]
    for position, (value, colour) in enumerate(((failing, "tab:red"), (conv, "0.4"))):
        if value["median"] is not None:  # the box: quartiles and median; the whisker up to the 90 % point
            conv_ax.bxp([{"med": value["median"], "q1": value["q25"], "q3": value["q75"], "whislo": value["q25"],
                          "whishi": value["q90"], "fliers": []}], positions=[position], widths=0.5,
                        showfliers=False, medianprops={"color": colour})
            conv_ax.plot([position], [value["q90"]], "^", color=colour)
    conv_ax.axhline(ref, color="k", ls="--", lw=0.9)
    conv_ax.set_xticks([0, 1], [f"failing\n({failing['n']})", f"never failing\n({conv['n']})"])
    label_axes(conv_ax, "tracers (headline reading)", "$\\mu$ (dimensionless)",
               "the converse: quartiles, 90 % (^)")
    fig.suptitle(title or "the dilation mu in every reading")
    fig.savefig(path, dpi=110)
    return fig
