"""The fluidity model's plots (beyond the study): the collapse of g d / dv against phi, and the maps of the
measured and predicted fluidity and shear rate. Each takes its data and a path and only draws;
:mod:`granel.study.figure_data` says what they draw."""

from __future__ import annotations

import numpy as np

from ..measurement.registry import FIELD
from ..plotting import colour_norm, label_axes
from .figures import FLOW_COLOURS
from .maps import NothingToDraw

__all__ = ["fluidity_collapse_figure", "fluidity_maps_figure"]


def fluidity_collapse_figure(flows: dict, path, diameter: float = 1.0, title: str | None = None):
    """g d / dv against phi (``flows``: label -> (time-averaged fields, collapse record)), every element
    inside the packing, with each flow's better fitted F(phi), and phi shuffled beside it."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.4), layout="constrained")
    ax, control = fig.subplots(1, 2, sharey=True)
    rng = np.random.default_rng(0)
    drawn = 0
    for colour, (name, (fields, rec)) in zip(FLOW_COLOURS, flows.items()):
        with np.errstate(invalid="ignore", divide="ignore"):
            y = fields["g"] * diameter / fields["dv"]
        ok = fields["mask"] & np.isfinite(y) & (y > 0)
        if not ok.any():  # a packing at rest: no element with a fluidity and a velocity fluctuation
            continue
        drawn += 1
        phi = fields["phi"][ok]
        ax.scatter(phi, y[ok], s=8, alpha=0.6, color=colour, label=f"{name} ({ok.sum()})")
        control.scatter(rng.permutation(phi), y[ok], s=8, alpha=0.6, color=colour, label=name)
        if rec and rec.get("better"):
            grid = np.linspace(phi.min(), phi.max(), 50)
            if rec["better"] == "linear":
                curve = rec["linear"]["a"] * (rec["linear"]["phi_c"] - grid)
                what = f"a ({rec['linear']['phi_c']:.3f} - $\\phi$)"
            else:
                curve = rec["exponential"]["F0"] * np.exp(-grid / rec["exponential"]["phi_star"])
                what = f"{rec['exponential']['F0']:.3g} exp(-$\\phi$/{rec['exponential']['phi_star']:.3g})"
            ax.plot(grid, curve, color=colour, lw=1.5, label=f"F = {what}: spread {rec['spread']:.3f} (log10)")
            control.plot([], [], " ", label=f"{name}: spread {rec['control_spread']:.3f}")
    if not drawn:
        raise NothingToDraw("fluidity_collapse_figure", "no element inside the packing has a shear rate and a "
                                                        "velocity fluctuation (g > 0 and dv > 0) in steady flow")
    ax.set_yscale("log")
    label_axes(ax, "packing fraction $\\phi$ (dimensionless)", "g d / $\\delta v$ (dimensionless)",
               "the collapse (Zhang & Kamrin 2017)", legend=True)
    label_axes(control, "$\\phi$ shuffled among the elements (dimensionless)", "g d / $\\delta v$ (dimensionless)",
               "control: $\\phi$ shuffled", legend=True)
    fig.suptitle(title or "what the fluidity is made of: g d / $\\delta v$ against $\\phi$")
    fig.savefig(path, dpi=110)
    return fig


def fluidity_maps_figure(fields: dict, predicted: dict, path, title: str | None = None, readings: dict | None = None):
    """Maps on the x-z grid: the measured fluidity g and the nonlocal and local models' (``predicted``:
    g_nonlocal, g_local), and the measured and predicted shear rates; ``readings`` (name -> (label, g)): the
    nonlocal model's g in other readings of the boundary condition, a third row of gamma_dot maps."""
    from matplotlib.figure import Figure

    x, z, mask = fields["x"], fields["z"], fields["mask"]
    extent = (x[0] - fields["dx"] / 2, x[-1] + fields["dx"] / 2, z[0] - fields["dz"] / 2, z[-1] + fields["dz"] / 2)
    panels = [("g, measured (1/$\\tau$)", fields["g"]), ("g, nonlocal model", predicted["g_nonlocal"]),
              ("g, local law", predicted["g_local"]), ("$\\dot\\gamma$, measured (1/$\\tau$)", fields["gamma_dot"]),
              ("$\\dot\\gamma$ = $\\mu$ g, nonlocal", fields["mu"] * predicted["g_nonlocal"]),
              ("$\\dot\\gamma$ = $\\mu$ g, local", fields["mu"] * predicted["g_local"])]
    extra = list((readings or {}).values())[:3]
    panels += [(f"$\\dot\\gamma$ = $\\mu$ g, nonlocal, {label}", fields["mu"] * g) for label, g in extra]
    # one colour scale for every panel, g and gamma_dot alike (both 1/tau): the fluidity's range (its registry row)
    drawn = np.concatenate([np.ravel(v[mask]) for _, v in panels])
    cmap = FIELD["fluidity"].colour_map
    n_rows = 3 if extra else 2
    fig = Figure(figsize=(13, 3.75 * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, 3)
    rows = np.flatnonzero(mask.any(axis=0))
    top = z[rows[-1]] + fields["dz"] if rows.size else extent[3]  # the packing's top, not the empty box above
    for ax in axes.ravel()[len(panels):]:
        ax.set_axis_off()
    for ax, (name, values) in zip(axes.ravel(), panels):
        shown = np.where(mask & (values > 0), values, np.nan)
        im = ax.imshow(shown.T, origin="lower", extent=extent, cmap=cmap, norm=colour_norm("fluidity", drawn),
                       interpolation="nearest", aspect="auto")
        ax.set_ylim(extent[2], top)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x (d)")
        ax.set_ylabel("z (d)")
    fig.colorbar(im, ax=axes, label="1/$\\tau$ (log scale; white: zero or outside the packing)")
    fig.suptitle(title or "the nonlocal fluidity model against the DEM")
    fig.savefig(path, dpi=100)
    return fig
