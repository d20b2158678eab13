"""The bulk packing fraction of a settled packing: the mean phi of the cells away from walls, base and surface."""

from __future__ import annotations

import numpy as np

from .fields import measure
from .grid import CellGrid
from .packing import cell_volumes

__all__ = ["bulk_packing_fraction"]


def bulk_packing_fraction(frame, cell=(2.5, 8.0, 2.5), margin_cells=1, top_margin=5.0,
                          container=None, max_height: float | None = None) -> tuple[float, float]:
    """Mean phi over the cells at least ``margin_cells`` from the side walls (none along a periodic x), the
    base and ``top_margin`` (d) below the free surface; with a ``container``
    (:class:`granel.model.container.Container`) that has inclined walls, also leaving out every cell they
    cut or hold (a hopper's wedge: such a cell's phi against its whole volume would count the wall's solid
    as empty space).

    ``max_height`` (d), where given, caps the surface the top margin is counted from: a region that does
    not rise with particles still landing on a settling packing (their tops lift the 99th percentile, and
    the loose cells under them then enter the mean).

    Returns (bulk phi, packing height in d), the height being the 99th
    percentile of the particles' tops; (nan, 0) for an empty frame.
    """
    if len(frame) == 0:
        return float("nan"), 0.0
    height = float(np.percentile(frame.x[:, 2] + frame.radius, 99))
    grid = CellGrid.for_box(frame.box, cell)
    ds = measure(frame, grid)
    z = ds.z.values
    surface = height if max_height is None else min(height, max_height)
    keep_z = (z - grid.cell[2] / 2 >= margin_cells * grid.cell[2]) & (z + grid.cell[2] / 2 <= surface - top_margin)
    phi = ds.phi
    if getattr(container, "walls", ()):
        whole = grid.volume_in_box(frame.box)
        phi = phi.where(cell_volumes(grid, frame.box, container) >= whole * (1.0 - 1e-9))
    side = 0 if frame.box.periodic[0] else margin_cells  # no side walls along a periodic x (a chute)
    sel = phi.isel(x=slice(side, ds.sizes["x"] - side)).isel(z=np.flatnonzero(keep_z))
    return (float(sel.mean()) if sel.count() else float("nan")), height


def packing_structure(frame, wall_margin: float = 2.5, top_margin: float = 5.0, bins: int = 5) -> dict:
    """What a settled packing is made of, in its bulk: packing fraction, coordination number and the
    distribution of contact normals.

    The bulk: particles whose centres are at least ``wall_margin`` (d) from the side walls (the box's x
    limits) and the base (z = 0) and ``top_margin`` below the packing's height (the 99th percentile of
    the particles' tops). A contact counts when it carries a force; the coordination number ``Z`` is
    the mean number of particle-particle contacts of a bulk particle, ``rattlers`` the fraction of bulk
    particles with fewer than 2. The normals are those of contacts between two bulk particles:
    ``nz2`` and ``nx2`` are the means of n_z^2 and n_x^2 (1/3 each for an isotropic packing), and
    ``nz_histogram`` the fractions of |n_z| in ``bins`` equal bins over [0, 1] (equal for isotropy).
    Returns a dict with those keys and ``phi``, ``height`` (d) and ``n_bulk``.
    """
    phi, height = bulk_packing_fraction(frame)
    x = frame.x
    lo, hi = frame.box.lo, frame.box.hi
    side = 0.0 if frame.box.periodic[0] else wall_margin  # no side walls along a periodic x (a chute's)
    bulk = ((x[:, 0] > lo[0] + side) & (x[:, 0] < hi[0] - side) & (x[:, 2] > wall_margin)
            & (x[:, 2] < height - top_margin))
    c = frame.contacts
    pair = (c.j >= 0) & (np.einsum("ij,ij->i", c.force, c.force) > 0.0)
    i, j = c.i[pair], c.j[pair]
    z = np.bincount(i, minlength=len(frame)) + np.bincount(j, minlength=len(frame))
    both = bulk[i] & bulk[j]
    d = frame.box.minimum_image(x[j[both]] - x[i[both]])
    n = d / np.linalg.norm(d, axis=1)[:, None]
    hist = np.histogram(np.abs(n[:, 2]), bins=bins, range=(0.0, 1.0))[0] / max(len(n), 1)
    nb = int(bulk.sum())
    return {"phi": phi, "height": height, "n_bulk": nb,
            "Z": float(z[bulk].mean()) if nb else float("nan"),
            "rattlers": float(np.mean(z[bulk] < 2)) if nb else float("nan"),
            "nz2": float(np.mean(n[:, 2] ** 2)) if len(n) else float("nan"),
            "nx2": float(np.mean(n[:, 0] ** 2)) if len(n) else float("nan"),
            "nz_histogram": hist.tolist(), "n_contacts": int(len(n))}
