"""The study's figures (``granel reproduce`` draws them; ``granel figures DIR`` redraws them)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..measurement.coaxiality import CoaxialityPlane
from ..plotting import finite_pairs, label_axes, map_extent, xz_average
from .maps import NothingToDraw, plain_text, top_of_packing
from .numbers import Numbers
from .reasons import get_path as _at

__all__ = ["phi_I0_figure", "coaxiality_figure", "lode_figure",
           "coaxiality_detail_figure", "element_size_figure", "mu_I_figure",
           "steady_figure", "walls_figure", "size_series_figure"]


def phi_I0_figure(flows: dict, fit, path, title: str | None = None, min_phi: float = 0.5, per_flow: dict | None = None,
                  study: dict | None = None):
    """phi against |I0| for the cells inside the packing of each flow (one colour each), with the
    fitted line and its equation (the study's fig. 5). ``flows`` maps a flow's name to its fields (a
    ``time`` dimension, e.g. its steady window); ``fit`` is a :class:`granel.study.postulates.PhiI0Fit`;
    ``per_flow`` (optional): name -> (slope, phi at |I0| = ref, ref), each flow's own line, dashed in its
    colour; ``study``: label -> (intercept, slope), the study's lines, grey (dotted, dash-dotted).
    Returns the matplotlib Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    field = "I0" if fit.norm == "frobenius" else "I0_gamma"
    fig = Figure(figsize=(6.2, 4.6), layout="constrained")
    ax = fig.subplots()
    top, colours, phis = 0.0, {}, []
    for name, fields in flows.items():
        inside = fields["phi"] > min_phi
        i0, phi = finite_pairs(fields[field].where(inside).values, fields["phi"].where(inside).values)
        if i0.size == 0:
            raise NothingToDraw("phi_I0_figure", f"flow {name!r} has no cell inside the packing with a finite |I0|")
        dots = ax.scatter(i0, phi, s=4, alpha=0.35, label=f"{name} ({i0.size} cells)", rasterized=True)
        colours[name], top = dots.get_facecolor()[0][:3], max(top, float(np.quantile(i0, 0.99)))
        phis.append(phi)
    line = np.linspace(0.0, top, 50)
    b, a = fit.slope, fit.intercept
    ax.plot(line, a.value + b.value * line, "k-", lw=2,
            label=f"fit: $\\phi$ = {a.value:.3f} {'-' if b.value < 0 else '+'} {abs(b.value):.3f} |I$_0$|\n"
                  f"slope 95% [{b.low:.3f}, {b.high:.3f}]")
    for name, (slope, level, ref) in (per_flow or {}).items():
        ax.plot(line, level + slope * (line - ref), "--", color=colours.get(name, "0.3"), lw=1.3,
                label=f"{name} alone: slope {slope:.3f}")
    for (label, (a0, b0)), style in zip((study or {}).items(), (":", "-.", "--")):
        ax.plot(line, a0 + b0 * line, style, color="0.35", lw=1.6, label=label)
    norm_label = "|D$_0$| d $\\sqrt{\\rho_s/p}$" if fit.norm == "frobenius" else "$\\dot\\gamma$ d $\\sqrt{\\rho_s/p}$"
    ax.set_xlabel(f"|I$_0$| = {norm_label} (dimensionless)")
    ax.set_ylabel("packing fraction $\\phi$ (dimensionless)")
    ax.set_xlim(0.0, top * 1.05 if top > 0 else 1.0)
    lo, hi = np.quantile(np.concatenate(phis), [0.002, 0.998])
    ax.set_ylim(lo - 0.01, hi + 0.01)  # the study's steep reading leaves the data's range: clipped, not rescaled
    ax.legend(fontsize=7, markerscale=3)
    ax.set_title(title or f"$\\phi$ against |I$_0$|, cells inside the packing ({fit.n_cells} cell-frames)")
    fig.savefig(path, dpi=120)
    return fig


def coaxiality_figure(fields: dict, thresholds, path, title: str | None = None,
                      plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D,
                      intervals: dict | None = None, references: dict | None = None):
    """The T0-D0 principal-direction angle (``plane``: a :class:`CoaxialityPlane`): its distribution for
    each entry of ``fields`` (e.g. "instantaneous" and "20-snapshot window") above the first threshold,
    and the mean angle against the |D0| threshold. Each entry is a Dataset of boxes (its statistics
    are computed here) or its statistics already computed, one
    :class:`~granel.measurement.CoaxialityStats` per threshold (what the study's figure rows pass).
    ``intervals`` (optional): entry -> [(low, high) or None per threshold], drawn as error bars;
    ``references``: label -> angle (degrees), drawn as horizontal lines (e.g. the study's values).
    Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    from ..measurement import coaxiality_vs_threshold

    plane = CoaxialityPlane.of(plane)
    thresholds = [float(t) for t in thresholds]
    if not thresholds:
        raise InputError("coaxiality_figure: give at least one |D0| threshold")
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    hist_ax, mean_ax = fig.subplots(1, 2)
    for name, ds in fields.items():
        stats = list(ds) if isinstance(ds, (list, tuple)) else coaxiality_vs_threshold(ds, thresholds, plane=plane)
        if len(stats) != len(thresholds):
            raise InputError(f"coaxiality_figure: {len(stats)} statistics for {name!r}, {len(thresholds)} thresholds")
        first = stats[0]
        if first.n_elements == 0:
            raise NothingToDraw("coaxiality_figure", f"{name!r} has no element with |D0| > {thresholds[0]:g} /tau")
        density = first.histogram / first.histogram.sum() / np.diff(first.bin_edges)
        hist_ax.stairs(density, first.bin_edges, label=f"{name}: mean {first.mean:.1f} deg ({first.n_elements} elements)")
        means = np.array([s.mean for s in stats])
        line = mean_ax.plot(thresholds, means, "o-", label=name)[0]
        bars = (intervals or {}).get(name)
        if bars is not None:
            if len(bars) != len(thresholds):
                raise InputError(f"coaxiality_figure: {len(bars)} intervals for {name!r}, {len(thresholds)} thresholds")
            lo = np.array([np.nan if b is None or b[0] is None else b[0] for b in bars], dtype=np.float64)
            hi = np.array([np.nan if b is None or b[1] is None else b[1] for b in bars], dtype=np.float64)
            ok = np.isfinite(lo) & np.isfinite(hi) & np.isfinite(means)
            if ok.any():
                mean_ax.errorbar(np.asarray(thresholds)[ok], means[ok],
                                 yerr=[np.maximum(means[ok] - lo[ok], 0), np.maximum(hi[ok] - means[ok], 0)],
                                 fmt="none", ecolor=line.get_color(), capsize=3, lw=1)
    for (label, value), style in zip((references or {}).items(), (":", "--", "-.")):
        mean_ax.axhline(value, color="k", ls=style, lw=1, label=label)
    mean_ax.set_xscale("log")
    from matplotlib.ticker import NullFormatter

    mean_ax.xaxis.set_minor_formatter(NullFormatter())  # the minor ticks' labels overlap on a short decade
    mean_ax.set_xticks(list(thresholds), [f"{t:g}" for t in thresholds])  # the thresholds themselves, labelled
    hist_ax.set_xlim(0, 90)
    label_axes(hist_ax, f"angle $T_0$-$D_0$, {plane.label} (degree)",
           "probability density (1/degree)", f"|D$_0$| > {thresholds[0]:g} /$\\tau$", legend=True)
    label_axes(mean_ax, "threshold on |D$_0$| (1/$\\tau$)", "mean angle (degree)",
           "dependence on the threshold" + (" (95 % intervals)" if intervals else ""), legend=True)
    fig.suptitle(title or "coaxiality of stress and deformation rate")
    fig.savefig(path, dpi=120)
    return fig


def lode_figure(fields, path, threshold: float, title: str | None = None, min_phi: float = 0.5):
    """The Lode parameter b = (sigma_2 - sigma_3)/(sigma_1 - sigma_3) of the stress (sigma the
    eigenvalues of -sym(T)) in cells inside the packing, flowing (|D0| > ``threshold``) against static.
    ``fields``: one Dataset, or several (e.g. the steady windows of every flow) pooled, or the values
    already split ({"flowing": b, "static": b}, as :func:`~granel.study.postulates.lode_by_state` returns
    them: what the study's figure rows pass).
    Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    from .postulates import lode_by_state

    fig = Figure(figsize=(6.2, 4.4), layout="constrained")
    ax = fig.subplots()
    edges = np.linspace(0.0, 1.0, 21)
    split = fields if isinstance(fields, dict) else lode_by_state(fields, threshold, min_phi)
    for name, values in split.items():
        if values.size:
            ax.hist(values, bins=edges, density=True, histtype="step", lw=1.8,
                    label=f"{name}: {values.size} cells, median b = {np.median(values):.2f}")
    if not ax.patches:
        raise NothingToDraw("lode_figure", "no cell inside the packing has a finite Lode parameter")
    ax.set_xlabel("Lode parameter b = ($\\sigma_2-\\sigma_3$)/($\\sigma_1-\\sigma_3$) (dimensionless)")
    ax.set_ylabel("probability density")
    ax.legend(fontsize=8)
    ax.set_title(title or f"intermediate principal stress (flowing: |D$_0$| > {threshold:g} /$\\tau$)")
    fig.savefig(path, dpi=120)
    return fig


FLOW_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def coaxiality_detail_figure(by_window: dict, codirection: dict, path, threshold: float, title: str | None = None,
                             plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D):
    """The mean T0-D0 angle against the window length (``by_window``: flow -> [(window, mean angle)])
    and the distribution of the codirectionality angle arccos(T0:D0/(|T0||D0|)) (``codirection``: flow
    -> angles in degrees). Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    plane = CoaxialityPlane.of(plane)
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    win_ax, codir_ax = fig.subplots(1, 2)
    drawn = 0
    for colour, (name, rows) in zip(FLOW_COLOURS, by_window.items()):
        rows = [(w, m) for w, m in rows if m is not None and np.isfinite(m)]
        if rows:
            w, m = zip(*rows)
            win_ax.plot(w, m, "o-", color=colour, label=name)
            drawn += 1
    if drawn == 0:
        raise NothingToDraw("coaxiality_detail_figure", "no flow has a mean angle at any window length")
    label_axes(win_ax, "window length (snapshots of 0.2 $\\tau$)",
           f"mean angle $T_0$-$D_0$, {plane.label} (degree)",
           f"time averaging, |D$_0$| > {threshold:g}/$\\tau$", legend=True)
    edges = np.linspace(0, 180, 37)
    for colour, (name, angles) in zip(FLOW_COLOURS, codirection.items()):
        angles = np.asarray(angles, dtype=np.float64)
        angles = angles[np.isfinite(angles)]
        if angles.size == 0:
            raise NothingToDraw("coaxiality_detail_figure", f"flow {name!r} has no codirectionality angle")
        codir_ax.hist(angles, bins=edges, density=True, histtype="step", color=colour, lw=1.6,
                      label=f"{name}: mean {angles.mean():.1f} deg ({angles.size})")
    label_axes(codir_ax, "arccos($T_0$:$D_0$ / |$T_0$||$D_0$|) (degree)", "probability density (1/degree)",
           "codirectionality of the tensors (instantaneous)", legend=True)
    fig.suptitle(title or "coaxiality on 5d boxes: window length and codirectionality")
    fig.savefig(path, dpi=110)
    return fig


def element_size_figure(sizes: dict, path, title: str | None = None):
    """The element-size study: spread of mu, phi and the coaxiality angle, and the fraction of
    degenerate cells, against the cell size (``sizes``: sizes.json of the reproduction)."""
    from matplotlib.figure import Figure

    rows = [r for r in sizes["sizes"] if r["n_cells"]]
    if not rows:
        raise NothingToDraw("element_size_figure", "no element size has cells inside the packing")
    s = np.array([r["size"] for r in rows])
    get = lambda key, stat: np.array([np.nan if r[key][stat] is None else r[key][stat] for r in rows])  # noqa: E731
    fig = Figure(figsize=(13, 3.8), layout="constrained")
    axes = fig.subplots(1, 4)
    for ax, key, label in ((axes[0], "mu", "$\\mu$"), (axes[1], "phi", "$\\phi$"),
                           (axes[2], "coaxiality_angle", "angle $T_0$-$D_0$ (degree)")):
        ax.plot(s, get(key, "std"), "o-", label="standard deviation")
        ax.plot(s, get(key, "iqr"), "s--", label="interquartile range")
        ax.set_xlabel("element size (d; cells s x 8 x s)")
        ax.set_ylabel(f"spread of {label}")
        ax.axvspan(3, 5, color="0.9", zorder=0, label="the study's 3-5 d")
        ax.legend(fontsize=7)
    axes[3].plot(s, 100 * np.array([r["degenerate_fraction"] or 0.0 for r in rows]), "o-", color="tab:red")
    axes[3].set_xlabel("element size (d; cells s x 8 x s)")
    axes[3].set_ylabel("degenerate cells (% of those inside)")
    axes[3].axvspan(3, 5, color="0.9", zorder=0)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xticks(s, [f"{v:g}" for v in s], fontsize=7)
    fig.suptitle(title or f"element size: spread over steady frames of {', '.join(sizes['flows'])}")
    fig.savefig(path, dpi=110)
    return fig


def mu_I_figure(flows: dict, fit: dict, path, residual_map=None, title: str | None = None, min_phi: float = 0.5):
    """A test of local mu(I) rheology: mu against I = gamma_dot d sqrt(rho_s/p) for the cells inside the
    packing of each flow, the fitted Jop-Forterre-Pouliquen form and the published glass-bead one;
    the residual against I; and, with ``residual_map`` ((label, fields of one flow)), where in the
    flow the fit fails. Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    from ..statistics.intervals import mu_of_I

    params = [fit["parameters"][k]["value"] for k in ("mu_s", "mu_2", "I_0")]
    jfp = [fit["jop_forterre_pouliquen_2006"][k] for k in ("mu_s", "mu_2", "I_0")]
    n = 3 if residual_map is not None else 2
    fig = Figure(figsize=(5.0 * n, 4.4), layout="constrained")
    axes = fig.subplots(1, n)
    lo, hi = np.inf, 0.0
    for colour, (name, ds) in zip(FLOW_COLOURS, flows.items()):
        inside = ds.phi > min_phi
        i, mu = finite_pairs(ds.I0_gamma.where(inside).values, ds.mu.where(inside).values)
        keep = i > 0
        i, mu = i[keep], mu[keep]
        if i.size == 0:
            raise NothingToDraw("mu_I_figure", f"flow {name!r} has no cell with I > 0 and a finite mu")
        axes[0].scatter(i, mu, s=3, alpha=0.3, color=colour, label=f"{name} ({i.size})", rasterized=True)
        lo, hi = min(lo, float(np.quantile(i, 0.01))), max(hi, float(i.max()))
        if all(p is not None for p in params):
            r = mu - mu_of_I(i, *params)
            axes[1].scatter(i, r, s=3, alpha=0.3, color=colour, rasterized=True)
    grid = np.logspace(np.log10(max(lo, 1e-6)), np.log10(max(hi, 1e-5)), 100)
    if all(p is not None for p in params):
        axes[0].plot(grid, mu_of_I(grid, *params), "k-", lw=2,
                     label=f"fit: $\\mu_s$={params[0]:.2f}, $\\mu_2$={params[1]:.2f}, $I_0$={params[2]:.3g}")
    axes[0].plot(grid, mu_of_I(grid, *jfp), "k--", lw=1.2, label="glass beads (Jop et al. 2006)")
    for ax in axes[:2]:
        ax.set_xscale("log")
        ax.set_xlabel("I = $\\dot\\gamma$ d $\\sqrt{\\rho_s/p}$ (dimensionless)")
    axes[0].set_ylabel("$\\mu$ (dimensionless)")
    axes[0].set_ylim(0, 1.2)
    axes[0].legend(fontsize=7, markerscale=3)
    axes[0].set_title("$\\mu$ against I, cells inside the packing, steady flow")
    axes[1].axhline(0, color="k", lw=0.8)
    axes[1].set_ylabel("$\\mu$ - fit (dimensionless)")
    axes[1].set_title(f"residual (rms {fit['rms_residual'] or float('nan'):.3f})")
    if residual_map is not None and any(p is None for p in params):  # no fit: no residual to map
        axes[2].text(0.5, 0.5, "no mu(I) fit (too few cells)", transform=axes[2].transAxes, ha="center")
        axes[2].set_axis_off()
    elif residual_map is not None:
        label, ds = residual_map
        with np.errstate(invalid="ignore", divide="ignore"):
            r = ds.mu - mu_of_I(ds.I0_gamma.where(ds.phi > min_phi), *params)
        mean_r = r.mean("time", skipna=True) if "time" in r.dims else r
        values = xz_average(mean_r)
        top = top_of_packing(ds.isel(time=0) if "time" in ds.dims else ds)
        im = axes[2].imshow(values, origin="lower", extent=map_extent(ds), cmap="RdBu_r", vmin=-0.3, vmax=0.3,
                            interpolation="nearest")
        axes[2].set_ylim(max(map_extent(ds)[2], -1.0), top + 1.0)
        axes[2].set_xlabel("x (d)")
        axes[2].set_ylabel("z (d)")
        axes[2].set_title(f"where it fails: mean residual, {label}", fontsize=9)
        fig.colorbar(im, ax=axes[2], label="$\\mu$ - fit")
    fig.suptitle(title or "local $\\mu(I)$ rheology")
    fig.savefig(path, dpi=110)
    return fig


def steady_figure(series: dict, path, title: str | None = None):
    """The flow of each run against time, with its detected steady window and the arrest
    (``series``: flow -> dict of times, values, quantity, steady (t_start, t_stop) or None, arrest_time)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(series), 3.6), layout="constrained")
    axes = fig.subplots(1, len(series), squeeze=False)[0]
    for ax, (name, s) in zip(axes, series.items()):
        t, v = np.asarray(s["times"]), np.asarray(s["values"])
        if t.size == 0:
            raise NothingToDraw("steady_figure", f"flow {name!r} has no frame")
        ax.plot(t, v, "o-", ms=2)
        if s.get("steady"):
            ax.axvspan(*s["steady"], color="tab:green", alpha=0.2, label="steady window")
        if np.isfinite(s.get("arrest_time", np.inf)):
            ax.axvline(s["arrest_time"], color="tab:red", ls="--", label="arrest")
        ax.set_xlabel("t ($\\tau$)")
        ax.set_ylabel(s["quantity"])
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title or "steady flow, detected from each run")
    fig.savefig(path, dpi=110)
    return fig


def _plot_estimates(ax, points, label: str, colour, marker: str) -> bool:
    """A line through estimates at their x, with 95 % intervals where they have one; ``points`` is
    [(x, estimate dict)]. Returns whether anything was drawn."""
    if not points:
        return False
    x = np.array([p[0] for p in points], dtype=np.float64)
    v = np.array([p[1]["value"] for p in points], dtype=np.float64)
    lo = np.array([np.nan if p[1].get("low") is None else p[1]["low"] for p in points], dtype=np.float64)
    hi = np.array([np.nan if p[1].get("high") is None else p[1]["high"] for p in points], dtype=np.float64)
    ax.plot(x, v, marker=marker, ls="-", color=colour, label=label, ms=4)
    ok = np.isfinite(lo) & np.isfinite(hi)
    if ok.any():
        ax.errorbar(x[ok], v[ok], yerr=[np.maximum(v[ok] - lo[ok], 0), np.maximum(hi[ok] - v[ok], 0)],
                    fmt="none", ecolor=colour, capsize=2, lw=0.8)
    return True


def _study_lines(axes):
    """The study's values, dotted, on the headline panels: mu's range, the instantaneous and windowed
    coaxiality, the phi-|I0| slope (first reading) and intercept (panels 0 to 4, in that order)."""
    from .published import STUDY

    for value in STUDY["mu_range"].value:
        axes[0].axhline(value, color="k", ls=":", lw=1)
    axes[1].axhline(STUDY["coaxiality_instantaneous"].value, color="k", ls=":", lw=1, label="the study")
    axes[2].axhline(STUDY["coaxiality_window20"].value, color="k", ls=":", lw=1, label="the study")
    axes[3].axhline(-STUDY["phi_I0_slope"].value, color="k", ls=":", lw=1, label="the study (first reading)")
    axes[4].axhline(STUDY["phi_I0_intercept"].value, color="k", ls=":", lw=1, label="the study")


def walls_figure(numbers: Numbers, path, title: str | None = None):
    """The wall test (numbers.json's ``away_from_walls``): each headline number against the distance (d)
    from the side walls, the base and the free surface within which elements are left out (0: all
    elements), with 95 % intervals and the study's values: mu's 5 %, median and 95 % quantiles, the
    instantaneous and windowed coaxiality in each plane, and the phi-|I0| slope and intercept (both
    norms, all flows pooled). Returns the Figure (also saved as a PNG at ``path``)."""
    numbers = Numbers.of(numbers)
    from matplotlib.figure import Figure

    flows = {k: f for k, f in numbers.flows.items() if f.away_from_walls}
    if not flows:
        raise NothingToDraw("walls_figure", "no flow has a wall test (flows.*.away_from_walls)")

    def points(record, path_):
        """[(distance, estimate)]: all elements at 0, then each distance of the wall test."""
        rows = [(0.0, _at(record, path_))] + [(row["distance"], _at(row, path_)) for row in
                                              _at(record, ("away_from_walls", "by_distance"))]
        return [(d, e) for d, e in rows if e and e.get("value") is not None]

    fig = Figure(figsize=(16, 4.2), layout="constrained")
    axes = fig.subplots(1, 5)
    drawn = [0] * 5

    def plot(k, ax, series, label, colour, marker, offset):
        drawn[k] += _plot_estimates(ax, [(d + offset, e) for d, e in series], label, colour, marker)

    for n, (colour, (key, f)) in enumerate(zip(FLOW_COLOURS, flows.items())):
        off = 0.12 * (n - (len(flows) - 1) / 2)
        name = plain_text(f.label)  # a run's name, drawn as it is spelled
        for q, marker in (("q05", "v"), ("median", "o"), ("q95", "^")):
            plot(0, axes[0], points(f, ("mu_inside", q)), f"{name}, {q}" if q != "median" else name,
                 colour, marker, off)
        for k, window in ((1, "instantaneous"), (2, "window20_tensors_overlapping")):
            for plane, marker in ((CoaxialityPlane.XZ, "o"), (CoaxialityPlane.THREE_D, "s")):
                plot(k, axes[k], points(f, ("coaxiality", "readings", f"{window}_{plane}", "estimate")),
                     f"{name}, {plane.short}", colour, marker, off)
    pooled = numbers.pooled or {}
    if pooled.get("away_from_walls"):
        for k, part in ((3, "slope"), (4, "intercept")):
            for n, (norm, name) in enumerate((("frobenius", "|D$_0$| Frobenius"), ("gamma_dot", "$\\dot\\gamma$"))):
                plot(k, axes[k], points(pooled, ("phi_I0", norm, part)), name, FLOW_COLOURS[n], "o", 0.1 * n)
    _study_lines(axes)
    titles = ("$\\mu$: 5 %, median, 95 % (2.5d cells)\nthe study's 0.2 to 0.6 dotted",
              "T$_0$-D$_0$ angle, instantaneous (5d boxes)", "T$_0$-D$_0$ angle, 20-snapshot window\n(tensors averaged)",
              "$\\phi$-|I$_0$| slope b (all flows)", "$\\phi$-|I$_0$| intercept a (all flows)")
    ylabels = ("$\\mu$ (dimensionless)", "mean angle (degree)", "mean angle (degree)", "b (dimensionless)",
               "a (dimensionless)")
    distances = [0.0] + sorted({row["distance"] for f in flows.values() for row in f.away_from_walls["by_distance"]})
    for k, ax in enumerate(axes):
        ax.set_xlim(-0.6, distances[-1] + 0.6)
        ax.set_xticks(distances, [f"{d:g}" for d in distances])
        ax.set_title(titles[k] + ("" if drawn[k] else "\n(no value at any distance)"), fontsize=9)
        label_axes(ax, "elements left out within (d) of walls,\nbase and free surface (0: none)", ylabels[k],
               legend=bool(drawn[k]) or k > 0, fontsize=6)
    if not any(drawn):
        raise NothingToDraw("walls_figure", "the wall test holds no value at any distance")
    fig.suptitle(title or "the wall test: headline numbers without the elements near the boundaries")
    fig.savefig(path, dpi=110)
    return fig


def size_series_figure(numbers: Numbers, path, title: str | None = None):
    """The size series (numbers.json's ``size_series``): the tall drain's headline numbers against the
    container width (d), with 95 % intervals, the study's values dotted and its width (50 d) marked:
    mu's 5 %, median and 95 %; the coaxiality angle instantaneous and windowed, in the x-z plane and
    in 3D; the phi-|I0| slope and intercept (Frobenius |D0|); the mu at which failing Lagrangian
    elements dilate. Returns the Figure (also saved as a PNG at ``path``)."""
    numbers = Numbers.of(numbers)
    from matplotlib.figure import Figure

    from .published import STUDY

    series = sorted(numbers.size_series or [], key=lambda e: e.width)
    if len(series) < 2:
        raise NothingToDraw("size_series_figure", "the size series needs two or more widths (numbers.json size_series)")
    key = next(iter(series[0].flows))

    fig = Figure(figsize=(17, 4.2), layout="constrained")
    axes = fig.subplots(1, 6)
    drawn = [0] * 6

    def plot(k, path_, label, colour, marker, offset=0.0, source="flow"):
        records = [(e.width + offset, e.flows.get(key) if source == "flow" else getattr(e, source)) for e in series]
        pts = [(w, _at(r, path_)) for w, r in records]
        drawn[k] += _plot_estimates(axes[k], [(w, e) for w, e in pts if e and e.get("value") is not None],
                                    label, colour, marker)

    for q, marker in (("q05", "v"), ("median", "o"), ("q95", "^")):
        plot(0, ("mu_inside", q), q, FLOW_COLOURS[0], marker)
    for k, window in ((1, "instantaneous"), (2, "window20_tensors_overlapping")):
        for n, (plane, marker) in enumerate(((CoaxialityPlane.XZ, "o"), (CoaxialityPlane.THREE_D, "s"))):
            plot(k, ("coaxiality", "readings", f"{window}_{plane}", "estimate"), plane.label,
                 FLOW_COLOURS[n], marker, offset=0.15 * n)
    plot(3, ("phi_I0", "frobenius", "slope"), "slope b", FLOW_COLOURS[0], "o", source="pooled")
    plot(4, ("phi_I0", "frobenius", "intercept"), "intercept a", FLOW_COLOURS[0], "o", source="pooled")
    plot(5, ("dilation_mu",), "dilation mu", FLOW_COLOURS[0], "o", source="lagrangian")
    _study_lines(axes)
    axes[5].axhline(STUDY["dilation_mu"].value, color="k", ls=":", lw=1, label="the study")
    titles = ("$\\mu$: 5 %, median, 95 % (2.5d cells)", "T$_0$-D$_0$ angle, instantaneous (5d boxes)",
              "T$_0$-D$_0$ angle, 20-snapshot window", "$\\phi$-|I$_0$| slope b", "$\\phi$-|I$_0$| intercept a",
              "$\\mu$ where failing tracers dilate")
    ylabels = ("$\\mu$", "mean angle (degree)", "mean angle (degree)", "b", "a", "$\\mu$")
    widths = [e.width for e in series]
    study_width = 50.0
    for k, ax in enumerate(axes):
        ax.axvline(study_width, color="0.6", ls="--", lw=1)
        ax.set_xlim(0.0, max(max(widths), study_width) * 1.08)
        ax.set_title(titles[k] + ("" if drawn[k] else "\n(no value at any width)"), fontsize=9)
        label_axes(ax, "container width (d)", ylabels[k], legend=bool(drawn[k]), fontsize=6)
    if not any(drawn):
        raise NothingToDraw("size_series_figure", "the size series holds no value at any width")
    fig.suptitle(title or f"the size series: the tall drain at {', '.join(f'{w:g}' for w in widths)} d, steady flow "
                          f"(dashed: the study's {study_width:g} d; dotted: its values)")
    fig.savefig(path, dpi=110)
    return fig
