"""The study's pictures of the packing itself: maps of fields over the x-z plane with the flows side by
side, an element and its particles, and the principal directions of T0 and D0 over the force network
(figs. 1, 2, 4, S1-S4)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..errors import InputError
from ..measurement.coaxiality import CoaxialityPlane
from ..plotting import MAPS, cell_values_at, map_extent, map_norm, xz_average


__all__ = ["element_figure", "flow_maps", "principal_figure", "drawing_of", "top_of_packing", "NothingToDraw", "plain_text"]


class NothingToDraw(InputError):
    """A figure whose data hold nothing to draw (no cell inside the packing, no flowing element, no frame):
    the report says the figure is missing and why (:attr:`reason`) instead of stopping."""

    def __init__(self, plot: str, reason: str):
        super().__init__(f"{plot}: {reason}")
        self.plot, self.reason = plot, reason


def plain_text(text: str) -> str:
    """``text`` as matplotlib is to draw it, letter for letter: every ``$`` escaped (``\\$``), so that a
    name holding mathtext markup (a run file named ``run$_$1.h5``) is neither set as mathematics nor
    fails to parse (matplotlib draws an escaped dollar as a dollar)."""
    return str(text).replace("$", "\\$")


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
        raise NothingToDraw("element_figure", f"no particle centre lies in the cell {lo.tolist()} to {hi.tolist()} d")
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


def flow_maps(panels: dict, path, variables=("mu", "phi", "D0_norm"), frames: dict | None = None, title=None):
    """Maps of fields in the x-z plane, one row per flow (the study's figs. 2 and 3).

    ``panels`` maps a row title (flow and time) to one time of measured fields. With ``frames`` (the
    same keys, each the run frame at that time) the particles are drawn, projected onto x-z and coloured
    by their cell's value, as the study draws them; without, the cells themselves.
    Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure

    if not panels:
        raise NothingToDraw("flow_maps", "no flow to draw")
    heights = []
    for ds in panels.values():
        x0, x1, z0, z1 = map_extent(ds)
        top = top_of_packing(ds)
        heights.append((x1 - x0, max(top, 5.0)))
    widest = max(w for w, _ in heights)
    tallest = max(h for _, h in heights)
    n_rows, n_cols = len(panels), len(variables)
    panel_w = 4.2
    panel_h = max(1.6, min(5.5, panel_w * tallest / widest)) + 0.6
    fig = Figure(figsize=(panel_w * n_cols + 1.0, panel_h * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False)
    for r, (label, ds) in enumerate(panels.items()):
        top = top_of_packing(ds)
        for c, name in enumerate(variables):
            ax = axes[r, c]
            cbar_label, cmap = MAPS.get(name, (f"{name} ({ds[name].attrs.get('units', '')})", "viridis"))
            da = ds[name] if name == "phi" else ds[name].where(ds.n_particles > 0)
            values = xz_average(da)
            norm = map_norm(name, values)
            if frames is None:
                im = ax.imshow(values, origin="lower", extent=map_extent(ds), cmap=cmap, norm=norm,
                               interpolation="nearest", aspect="equal")
            else:
                frame = frames[label]
                x = frame.box.wrap(frame.x)
                colour = cell_values_at(ds.assign({name: da}), name, x[:, 0], x[:, 2])
                order = np.argsort(x[:, 1])  # front particles last
                size = (72.0 * panel_w / widest * 0.8) ** 2 * 0.25
                im = ax.scatter(x[order, 0], x[order, 2], c=colour[order], s=size, cmap=cmap, norm=norm,
                                linewidths=0, rasterized=True)
                ax.set_aspect("equal")
                ax.set_facecolor("0.92")
            x0, x1, z0, z1 = map_extent(ds)
            ax.set_xlim(x0, x1)
            ax.set_ylim(max(z0, -1.0), top + 1.0)
            ax.set_xlabel("x (d)")
            ax.set_ylabel("z (d)")
            ax.set_title(f"{label}: {name}", fontsize=9)
            fig.colorbar(im, ax=ax, label=cbar_label, shrink=0.9)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    return fig


def top_of_packing(ds: xr.Dataset) -> float:
    filled = np.flatnonzero((ds.n_particles > 0).any([d for d in ds.n_particles.dims if d != "z"]).values)
    if filled.size == 0:
        return float(ds.z.values[-1])
    x0, x1, z0, z1 = map_extent(ds)
    return float(z0 + (filled[-1] + 1) * (z1 - z0) / ds.sizes["z"])


def _eigen(tensors: np.ndarray):
    """Eigenvalues (descending) and eigenvectors (columns) of the symmetric parts of (..., n, n)."""
    ok = np.all(np.isfinite(tensors), axis=(-2, -1))
    vals = np.full(tensors.shape[:-1], np.nan)
    vecs = np.full(tensors.shape, np.nan)
    if ok.any():
        sym = 0.5 * (tensors[ok] + np.swapaxes(tensors[ok], -1, -2))
        w, v = np.linalg.eigh(sym)
        vals[ok], vecs[ok] = w[..., ::-1], v[..., ::-1]
    return vals, vecs


def _principal(tensors: np.ndarray, plane: CoaxialityPlane | str):
    """Eigenvalues (descending) and eigenvectors (columns, 3 components) of tensors (..., 3, 3): in 3D,
    or (:attr:`CoaxialityPlane.XZ`) of their blocks on the plane's components, the major and minor axes
    that the in-plane coaxiality angle (``coaxiality_angle_xz``) compares (two of them, with no y
    component)."""
    plane = CoaxialityPlane.of(plane)
    if plane is not CoaxialityPlane.XZ:  # the 3D eigenvectors (drawn projected on x-z)
        return _eigen(tensors)
    axes = list(plane.components)
    vals, block_vecs = _eigen(tensors[..., axes, :][..., :, axes])
    vecs = np.zeros(tensors.shape[:-2] + (3, 2))
    for row, axis in enumerate(axes):
        vecs[..., axis, :] = block_vecs[..., row, :]
    return vals, vecs


def drawing_of(plane: CoaxialityPlane | str) -> str:
    """What :func:`principal_figure` draws for a reading: the x-z blocks' axes ("xz"), or the 3D axes
    with the tensile ("tensile") or the compressive pair ("compressive", the 3D and projected
    readings alike) marked."""
    plane = CoaxialityPlane.of(plane)
    if plane is CoaxialityPlane.XZ:
        return "xz"
    return "tensile" if plane is CoaxialityPlane.THREE_D else "compressive"


def _segments(ax, x, z, vectors, lengths, **style):
    """Undirected segments centred on (x, z) along the x-z part of ``vectors``, of ``lengths``."""
    from matplotlib.collections import LineCollection

    dx, dz = vectors[:, 0] * lengths / 2, vectors[:, 2] * lengths / 2
    ok = np.isfinite(dx) & np.isfinite(dz)
    lines = np.stack([np.stack([x - dx, z - dz], -1), np.stack([x + dx, z + dz], -1)], 1)[ok]
    ax.add_collection(LineCollection(lines, **style))
    return int(ok.sum())


def principal_figure(states: dict, threshold: float, path, network=None, title: str | None = None,
                     plane: CoaxialityPlane | str = CoaxialityPlane.THREE_D):
    """Principal directions on 5d boxes (the study's fig. 4 and S1-S4), one panel per state.

    ``states`` maps a panel title (e.g. "before flow, t = 0") to one time of box fields. Each box shows
    the principal axes of the deviatoric stress T0, of length proportional to the square root of the
    eigenvalue's magnitude (capped at 1.1 box where the stress concentrates), the axis the reading
    compares in red (the most tensile one for ``THREE_D`` and ``XZ``, the most compressive one, the
    study's "maximal stress eigenvector", for ``COMPRESSIVE`` and ``PROJECTED``), the other axes in
    grey; where |D0| > ``threshold`` (1/tau) the D0 axis the reading compares (blue) and the opposite
    one (green). ``plane`` (:class:`~granel.measurement.coaxiality.CoaxialityPlane`): ``XZ``, the axes
    of the tensors' x-z blocks (what the in-plane angle compares), otherwise the 3D eigenvectors
    projected onto x-z (shortened by their y component).
    ``network``: (frame, (x0, x1, z0, z1)) adds a detail of the contact-force network in that region,
    line width proportional to the force. Returns the Figure (also saved as a PNG at ``path``)."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    plane = CoaxialityPlane.of(plane)
    compressive = drawing_of(plane) == "compressive"
    if not states:
        raise NothingToDraw("principal_figure", "no state to draw")
    n = len(states) + (network is not None)
    first = next(iter(states.values()))
    x0, x1, z0, z1 = map_extent(first)
    top = max(top_of_packing(ds) for ds in states.values())
    aspect = (top - max(z0, 0.0)) / (x1 - x0)
    panel_w = 4.6
    fig = Figure(figsize=(panel_w * n, max(2.8, min(7.5, panel_w * aspect)) + 1.0), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, (label, ds) in zip(axes, states.items()):
        x, z = np.meshgrid(ds.x.values, ds.z.values, indexing="ij")
        t0 = ds["T0"].mean("y").transpose("x", "z", "i", "j").values.reshape(-1, 3, 3)
        d0 = ds["D0"].mean("y").transpose("x", "z", "i", "j").values.reshape(-1, 3, 3)
        rate = ds["D0_norm"].mean("y").transpose("x", "z").values.ravel()
        filled = (ds["phi"].mean("y").transpose("x", "z").values.ravel() > 0.3)
        x, z = x.ravel(), z.ravel()
        box = min(ds.x.values[1] - ds.x.values[0], ds.z.values[1] - ds.z.values[0]) if ds.sizes["x"] > 1 else 5.0
        w, v = _principal(t0, plane)
        scale = np.sqrt(np.abs(w))
        # lengths relative to the 90th percentile (capped), so that a few boxes at a wall or the pusher's
        # edge, where the stress concentrates, do not shrink every other box to a dot
        finite = scale[filled][np.isfinite(scale[filled])]
        top_scale = float(np.quantile(finite, 0.9)) if finite.size and np.quantile(finite, 0.9) > 0 else 1.0
        drawn = 0
        compared = w.shape[-1] - 1 if compressive else 0  # eigenvalues descending: the last is the most compressive
        others = [(k, dict(colors="0.45", linewidths=1.0)) for k in range(w.shape[-1]) if k != compared]
        for k, style in (*others, (compared, dict(colors="tab:red", linewidths=2.0))):
            lengths = np.where(filled, np.minimum(0.8 * box * scale[:, k] / top_scale, 1.1 * box), np.nan)
            drawn += _segments(ax, x, z, v[:, :, k], lengths, **style)
        flowing = filled & (rate > threshold)
        if flowing.any():
            _, dv = _principal(d0, plane)
            for k, colour in ((compared, "tab:blue"), (dv.shape[-1] - 1 - compared, "tab:green")):
                lengths = np.where(flowing, 0.6 * box, np.nan)
                _segments(ax, x, z, dv[:, :, k], lengths, colors=colour, linewidths=1.4, linestyles="dashed")
        if drawn == 0:
            raise NothingToDraw("principal_figure", f"{label!r} has no 5d box filled with particles (phi > 0.3) "
                                                       "with a finite stress")
        ax.set_xlim(x0, x1)
        ax.set_ylim(max(z0, -1.0), top + 1.0)
        ax.set_aspect("equal")
        ax.set_xlabel("x (d)")
        ax.set_ylabel("z (d)")
        ax.set_title(f"{label}\n{int(flowing.sum())} boxes with |D$_0$| > {threshold:g}/$\\tau$", fontsize=9)
    ends = ("most compressive", "most extensional") if compressive else ("most tensile", "most compressive")
    axes[0].legend(handles=[Line2D([], [], color="tab:red", lw=2,
                                   label=f"T$_0$ {ends[0]} (length $\\propto\\sqrt{{|\\lambda|}}$)"),
                            Line2D([], [], color="0.45", lw=1, label="T$_0$ other axes"),
                            Line2D([], [], color="tab:blue", lw=1.4, ls="--",
                                   label=f"D$_0$ {'most compressive' if compressive else 'most extensional'}"),
                            Line2D([], [], color="tab:green", lw=1.4, ls="--", label=f"D$_0$ {ends[1]}")],
                   fontsize=7, loc="upper right")
    if network is not None:
        frame, region = network
        _force_network(axes[-1], frame, region)
    how = ("x-z plane: the axes of the tensors' x-z blocks" if plane is CoaxialityPlane.XZ else
           f"3D eigenvectors, projected onto the x-z plane; red and blue: the {ends[0].split()[-1]} pair the "
           f"reading compares")
    fig.suptitle(f"{title or 'principal directions of stress and deformation rate, 5d x 8d x 5d boxes'} ({how})")
    fig.savefig(path, dpi=110)
    return fig


def _force_network(ax, frame, region):
    """Contact forces in ``region`` (x0, x1, z0, z1): lines between touching centres (to the wall
    point for a wall contact), width proportional to |F|."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    x0, x1, z0, z1 = region
    c = frame.contacts
    if c is None or len(c.i) == 0:
        raise NothingToDraw("principal_figure", "the frame has no contacts for the force-network detail")
    pos = frame.box.wrap(frame.x)
    a = pos[c.i]
    wall = np.asarray(c.is_wall, bool)
    b = np.where(wall[:, None], c.point, pos[np.maximum(c.j, 0)])  # only x and z are drawn
    mid = 0.5 * (a + b)
    inside = (mid[:, 0] >= x0) & (mid[:, 0] <= x1) & (mid[:, 2] >= z0) & (mid[:, 2] <= z1)
    force = np.linalg.norm(c.force, axis=1)
    if not inside.any():
        raise NothingToDraw("principal_figure", f"no contact in the region x {x0:g}-{x1:g}, z {z0:g}-{z1:g} d")
    f = force[inside]
    widths = 3.0 * f / np.quantile(f, 0.99)
    lines = np.stack([a[inside][:, [0, 2]], b[inside][:, [0, 2]]], 1)
    ax.add_collection(LineCollection(lines, linewidths=np.clip(widths, 0.05, 5.0), colors="k"))
    near = (pos[:, 0] > x0 - 1) & (pos[:, 0] < x1 + 1) & (pos[:, 2] > z0 - 1) & (pos[:, 2] < z1 + 1)
    ax.scatter(pos[near, 0], pos[near, 2], s=2, c="0.6", linewidths=0)
    ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, fill=False, ec="tab:red", lw=0.8))
    ax.set_xlim(x0, x1)
    ax.set_ylim(z0, z1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (d)")
    ax.set_ylabel("z (d)")
    ax.set_title(f"contact forces, t = {frame.time:.1f} $\\tau$ ({int(inside.sum())} contacts;\n"
                 f"line width $\\propto$ |F|, 99th percentile {np.quantile(f, 0.99):.3g} mg)", fontsize=9)
