"""Every plot granel makes. Nothing else in granel imports matplotlib."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from .errors import InputError

__all__ = ["field_maps", "phi_I0_figure", "coaxiality_figure", "element_figure", "lode_figure"]

#: Default maps: (variable, label with units, colour map).
MAPS = {
    "phi": ("packing fraction $\\phi$", "viridis"),
    "p": ("pressure $p$ ($mg/d^2$)", "magma"),
    "mu": ("$\\mu = (\\sigma_1-\\sigma_3)/(\\sigma_1+\\sigma_3)$", "coolwarm"),
    "D0_norm": ("$|D_0|$ ($1/\\tau$)", "cividis"),
    "I0": ("$|I_0|$", "cividis"),
    "coaxiality_angle": ("angle $T_0$-$D_0$ (deg)", "twilight"),
}


def field_maps(ds: xr.Dataset, path, variables=("phi", "p", "mu", "D0_norm"), title: str | None = None) -> Path:
    """Maps in the x-z plane (averaged over y) of measured fields, saved as a PNG.

    ``ds`` is one measured time (a Dataset from :func:`granel.measure`, or
    one ``time`` of a fields file).
    """
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    unknown = [v for v in variables if v not in ds]
    if unknown:
        raise InputError(f"field_maps: no variable {unknown[0]!r} in the dataset; available: {sorted(ds.data_vars)}")
    if "n_particles" in ds:  # crop empty space above the packing (an open top, a shrinking pile)
        filled = np.flatnonzero((ds.n_particles > 0).any([d for d in ds.n_particles.dims if d != "z"]).values)
        if filled.size:  # and below the lowest particle (the box may reach below the base)
            ds = ds.isel(z=slice(filled[0], min(ds.sizes["z"], filled[-1] + 2)))
    x, z = ds.x.values, ds.z.values
    dx = x[1] - x[0] if len(x) > 1 else 1.0
    dz = z[1] - z[0] if len(z) > 1 else 1.0
    extent = (x[0] - dx / 2, x[-1] + dx / 2, z[0] - dz / 2, z[-1] + dz / 2)
    width = (extent[1] - extent[0]) / (extent[3] - extent[2])
    n = len(variables)
    panel = min(4.5, max(2.8, 1.4 + 3.2 * width))
    fig = Figure(figsize=(panel * n, 4.4), layout="constrained")  # no pyplot: no global backend, no open figures
    axes = fig.subplots(1, n, squeeze=False)
    for ax, name in zip(axes[0], variables):
        label, cmap = MAPS.get(name, (f"{name} ({ds[name].attrs.get('units', '')})", "viridis"))
        da = ds[name]
        if name != "phi" and "n_particles" in ds:
            da = da.where(ds.n_particles > 0)  # empty cells: blank, not zero
        values = da.mean("y", skipna=True).transpose("z", "x").values if "y" in da.dims else da.values.T
        finite = values[np.isfinite(values)]
        norm = None
        if name == "phi":
            norm = Normalize(0.5, 0.7)
        elif name == "p" and finite.size and finite.max() > 0:
            # pressure spans decades (a few cells where frozen and moving particles grind): log scale
            positive = finite[finite > 0]
            norm = LogNorm(max(np.percentile(positive, 2), positive.max() * 1e-4), positive.max())
        elif finite.size:
            norm = Normalize(*np.percentile(finite, [2, 98]))
        im = ax.imshow(values, origin="lower", extent=extent, cmap=cmap, norm=norm, interpolation="nearest")
        ax.set_xlabel("x (d)")
        ax.set_ylabel("z (d)")
        ax.set_title(label, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(title or f"t = {float(ds.attrs.get('time', np.nan)):.2f} $\\tau$", fontsize=11)
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def _finite_pairs(x, y):
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok]


def phi_I0_figure(flows: dict, fit, path, title: str | None = None, min_phi: float = 0.5):
    """phi against |I0| for the cells inside the packing of each flow (one colour each), with the
    fitted line and its equation (the study's fig. 5). ``flows`` maps a flow's name to its fields (a
    ``time`` dimension, e.g. its steady window); ``fit`` is a :class:`granel.findings.PhiI0Fit`.
    Returns the matplotlib Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    field = "I0" if fit.norm == "frobenius" else "I0_gamma"
    fig = Figure(figsize=(6.2, 4.6), layout="constrained")
    ax = fig.subplots()
    top = 0.0
    for name, fields in flows.items():
        inside = fields["phi"] > min_phi
        i0, phi = _finite_pairs(fields[field].where(inside).values, fields["phi"].where(inside).values)
        if i0.size == 0:
            raise InputError(f"phi_I0_figure: flow {name!r} has no cell inside the packing with a finite |I0|")
        ax.scatter(i0, phi, s=4, alpha=0.35, label=f"{name} ({i0.size} cells)", rasterized=True)
        top = max(top, float(np.quantile(i0, 0.99)))
    line = np.linspace(0.0, top, 50)
    b, a = fit.slope, fit.intercept
    ax.plot(line, a.value + b.value * line, "k-", lw=2,
            label=f"fit: $\\phi$ = {a.value:.3f} {'-' if b.value < 0 else '+'} {abs(b.value):.3f} |I$_0$|\n"
                  f"slope 95% [{b.low:.3f}, {b.high:.3f}]")
    norm_label = "|D$_0$| d $\\sqrt{\\rho_s/p}$" if fit.norm == "frobenius" else "$\\dot\\gamma$ d $\\sqrt{\\rho_s/p}$"
    ax.set_xlabel(f"|I$_0$| = {norm_label} (dimensionless)")
    ax.set_ylabel("packing fraction $\\phi$ (dimensionless)")
    ax.set_xlim(0.0, top * 1.05 if top > 0 else 1.0)
    ax.legend(fontsize=8, markerscale=3)
    ax.set_title(title or f"$\\phi$ against |I$_0$|, cells inside the packing ({fit.n_cells} cell-frames)")
    fig.savefig(path, dpi=120)
    return fig


def coaxiality_figure(fields: dict, thresholds, path, title: str | None = None, plane: str = "3d"):
    """The T0-D0 principal-direction angle: its distribution for each entry of ``fields`` (e.g.
    "instantaneous" and "20-snapshot window") above the first threshold, and the mean angle against
    the |D0| threshold. Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    from .measurement import coaxiality_vs_threshold

    thresholds = [float(t) for t in thresholds]
    if not thresholds:
        raise InputError("coaxiality_figure: give at least one |D0| threshold")
    fig = Figure(figsize=(10.5, 4.2), layout="constrained")
    hist_ax, mean_ax = fig.subplots(1, 2)
    for name, ds in fields.items():
        stats = coaxiality_vs_threshold(ds, thresholds, plane=plane)
        first = stats[0]
        if first.n_elements == 0:
            raise InputError(f"coaxiality_figure: {name!r} has no element with |D0| > {thresholds[0]:g} /tau")
        density = first.histogram / first.histogram.sum() / np.diff(first.bin_edges)
        hist_ax.stairs(density, first.bin_edges, label=f"{name}: mean {first.mean:.1f} deg ({first.n_elements} elements)")
        mean_ax.plot(thresholds, [s.mean for s in stats], "o-", label=name)
    hist_ax.set_xlabel("angle between the principal directions of $T_0$ and $D_0$ (degree)")
    hist_ax.set_ylabel("probability density (1/degree)")
    hist_ax.set_title(f"|D$_0$| > {thresholds[0]:g} /$\\tau$")
    hist_ax.set_xlim(0, 90)
    hist_ax.legend(fontsize=8)
    mean_ax.set_xlabel("threshold on |D$_0$| (1/$\\tau$)")
    mean_ax.set_ylabel("mean angle (degree)")
    mean_ax.set_title("dependence on the threshold")
    mean_ax.legend(fontsize=8)
    fig.suptitle(title or "coaxiality of stress and deformation rate")
    fig.savefig(path, dpi=120)
    return fig


def element_figure(frame, lo, hi, path, title: str | None = None):
    """One granular element (the study's fig. 1): the particles whose centres lie in the cuboid
    [lo, hi] (d) drawn in 3D as spheres of their radius, coloured by height, with the cell's edges.
    Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    x = frame.box.wrap(frame.x)
    inside = np.all((x >= lo) & (x < hi), axis=1)
    if not inside.any():
        raise InputError(f"element_figure: no particle centre lies in the cell {lo.tolist()} to {hi.tolist()} d")
    fig = Figure(figsize=(5.6, 5.6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 9j]
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    for centre, r in zip(x[inside], frame.radius[inside]):
        colour = cmap(float((centre[2] - lo[2]) / max(hi[2] - lo[2], 1e-12)))
        ax.plot_surface(*(centre[:, None, None] + r * sphere), color=colour, linewidth=0, shade=True)
    corners = np.array([[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]])
    for a in range(3):  # the twelve edges of the cell
        b, c = [k for k in range(3) if k != a]
        for vb in corners[b]:
            for vc in corners[c]:
                edge = np.zeros((3, 2))
                edge[a], edge[b], edge[c] = corners[a], vb, vc
                ax.plot(*edge, color="k", lw=0.8)
    ax.set_xlabel("x (d)")
    ax.set_ylabel("y (d)")
    ax.set_zlabel("z (d)")
    ax.set_box_aspect(hi - lo)
    for axis, a, b in ((ax.xaxis, lo[0], hi[0]), (ax.yaxis, lo[1], hi[1]), (ax.zaxis, lo[2], hi[2])):
        axis.set_ticks([a, 0.5 * (a + b), b])  # three ticks: the cell's faces and centre
    ax.set_title(title or f"a granular element: {int(inside.sum())} particles in "
                 f"{hi[0] - lo[0]:g} x {hi[1] - lo[1]:g} x {hi[2] - lo[2]:g} d, t = {frame.time:.2f} $\\tau$")
    fig.savefig(path, dpi=120)
    return fig


def lode_figure(fields, path, threshold: float, title: str | None = None, min_phi: float = 0.5):
    """The Lode parameter b = (sigma_2 - sigma_3)/(sigma_1 - sigma_3) of the stress (sigma the
    eigenvalues of -sym(T)) in cells inside the packing, flowing (|D0| > ``threshold``) against static.
    Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    from .statistics import lode_parameter

    stress = -fields["T"].transpose(..., "i", "j").values
    b = lode_parameter(stress).ravel()
    inside = (fields["phi"] > min_phi).transpose(*fields["T"].dims[:-2]).values.ravel()
    rate = fields["D0_norm"].transpose(*fields["T"].dims[:-2]).values.ravel()
    fig = Figure(figsize=(6.2, 4.4), layout="constrained")
    ax = fig.subplots()
    edges = np.linspace(0.0, 1.0, 21)
    for name, select in (("flowing", inside & (rate > threshold)), ("static", inside & (rate <= threshold))):
        values = b[select & np.isfinite(b)]
        if values.size:
            ax.hist(values, bins=edges, density=True, histtype="step", lw=1.8,
                    label=f"{name}: {values.size} cells, median b = {np.median(values):.2f}")
    if not ax.patches:
        raise InputError("lode_figure: no cell inside the packing has a finite Lode parameter")
    ax.set_xlabel("Lode parameter b = ($\\sigma_2-\\sigma_3$)/($\\sigma_1-\\sigma_3$) (dimensionless)")
    ax.set_ylabel("probability density")
    ax.legend(fontsize=8)
    ax.set_title(title or f"intermediate principal stress (flowing: |D$_0$| > {threshold:g} /$\\tau$)")
    fig.savefig(path, dpi=120)
    return fig
