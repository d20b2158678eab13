"""Maps of measured fields, and the plotting helpers the study's figures share.

Only this module and :mod:`granel.study.figures` import matplotlib, and only inside functions (no pyplot:
no global backend, no open figures).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from .errors import InputError
from .measurement.registry import ColourRange, colour_range, maps

__all__ = ["MAPS", "field_maps", "label_axes", "finite_pairs", "xz_average", "map_extent", "map_norm", "colour_norm",
           "cell_values_at"]

#: Default maps: variable -> (label with units, colour map), from the field registry.
MAPS = maps()


def colour_norm(name: str, values, limits: ColourRange | None = None):
    """The matplotlib norm of a map of the field ``name`` drawing ``values``: the colour range of the field's
    registry row (:class:`granel.measurement.registry.ColourRange`; ``limits`` instead, where given), or the
    registry's default for a field without one. None where the values cannot set the range (no finite
    value, or none positive on a log scale) and the range names no ``empty`` limits: matplotlib's own."""
    from matplotlib.colors import LogNorm, Normalize

    r = colour_range(name) if limits is None else limits
    make = LogNorm if r.scale == "log" else Normalize
    if r.limits is not None:
        return make(*r.limits)
    values = np.asarray(values, dtype=np.float64)
    finite = values[np.isfinite(values)]
    data = finite[finite > 0] if r.positive else finite
    if data.size == 0 or (r.scale == "log" and not np.max(data) > 0):
        return make(*r.empty) if r.empty is not None else None
    low_q, high_q = r.quantiles
    high = float(np.max(data)) if high_q == 1 else float(np.quantile(data, high_q))
    low = None if low_q is None else float(np.quantile(data, low_q))
    if r.decades is not None:
        bottom = high * 10.0 ** -r.decades
        low = bottom if low is None else max(low, bottom)
    if r.floor is not None:
        low, high = max(low, r.floor), max(high, 2 * r.floor)
    return make(low, high)


def field_maps(ds: xr.Dataset, path, variables=("phi", "p", "mu", "D0_norm"), title: str | None = None) -> Path:
    """Maps in the x-z plane (averaged over y) of measured fields, saved as a PNG.

    ``ds`` is one measured time (a Dataset from :func:`granel.measure`, or
    one ``time`` of a fields file).
    """
    from matplotlib.figure import Figure

    unknown = [v for v in variables if v not in ds]
    if unknown:
        raise InputError(f"field_maps: no variable {unknown[0]!r} in the dataset; available: {sorted(ds.data_vars)}")
    if "n_particles" in ds:  # crop empty space above the packing (an open top, a shrinking pile)
        filled = np.flatnonzero((ds.n_particles > 0).any([d for d in ds.n_particles.dims if d != "z"]).values)
        if filled.size:  # and below the lowest particle (the box may reach below the base)
            ds = ds.isel(z=slice(filled[0], min(ds.sizes["z"], filled[-1] + 2)))
    extent = map_extent(ds)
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
        norm = colour_norm(name, values)  # the field's colour range, from its registry row
        im = ax.imshow(values, origin="lower", extent=extent, cmap=cmap, norm=norm, interpolation="nearest")
        ax.set_xlabel("x (d)")
        ax.set_ylabel("z (d)")
        ax.set_title(label, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(title or f"t = {float(ds.attrs.get('time', np.nan)):.2f} $\\tau$", fontsize=11)
    path = Path(path)
    fig.savefig(path, dpi=120, format="png")  # the format said: a temporary name has no .png
    return path


def save_figure(fig, path, title: str | None = None) -> Path:
    """``fig`` laid out (under ``title``, where given) and written to ``path`` as a 120 dpi PNG (the format
    said: a temporary name has no .png)."""
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120, format="png")
    return path


def label_axes(ax, xlabel: str, ylabel: str, title: str | None = None, legend: bool = False, **legend_kw):
    """Axis labels (with units), a title, and a legend of what was drawn."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    if legend:
        ax.legend(**{"fontsize": 8, **legend_kw})


def finite_pairs(x, y):
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok]


def xz_average(da: xr.DataArray) -> np.ndarray:
    """A field of one time as (z, x), averaged over y."""
    return (da.mean("y", skipna=True) if "y" in da.dims else da).transpose("z", "x").values


def map_extent(ds: xr.Dataset):
    x, z = ds.x.values, ds.z.values
    dx = x[1] - x[0] if len(x) > 1 else 1.0
    dz = z[1] - z[0] if len(z) > 1 else 1.0
    return (x[0] - dx / 2, x[-1] + dx / 2, z[0] - dz / 2, z[-1] + dz / 2)


def map_norm(name, values):
    """:func:`colour_norm`: the field's colour range from its registry row (the name the study's maps
    call it by)."""
    return colour_norm(name, values)


def cell_values_at(ds: xr.Dataset, name: str, x, z) -> np.ndarray:
    """The y-averaged value of field ``name`` in the cell holding each point (x, z)."""
    values = xz_average(ds[name])
    x0, x1, z0, z1 = map_extent(ds)
    ix = np.floor((x - x0) / (x1 - x0) * ds.sizes["x"]).astype(int)
    iz = np.floor((z - z0) / (z1 - z0) * ds.sizes["z"]).astype(int)
    ok = (ix >= 0) & (ix < ds.sizes["x"]) & (iz >= 0) & (iz < ds.sizes["z"])
    out = np.full(len(x), np.nan)
    out[ok] = values[iz[ok], ix[ok]]
    return out
