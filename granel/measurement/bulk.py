"""The bulk packing fraction of a settled packing: the mean phi of the cells away from walls, base and surface."""

from __future__ import annotations

import numpy as np

from .fields import measure
from .grid import CellGrid

__all__ = ["bulk_packing_fraction"]


def bulk_packing_fraction(frame, cell=(2.5, 8.0, 2.5), margin_cells=1, top_margin=5.0) -> tuple[float, float]:
    """Mean phi over the cells at least ``margin_cells`` from the side walls and the base and ``top_margin`` (d)
    below the free surface.

    Returns (bulk phi, packing height in d), the height being the 99th
    percentile of the particles' tops; (nan, 0) for an empty frame.
    """
    if len(frame) == 0:
        return float("nan"), 0.0
    height = float(np.percentile(frame.x[:, 2] + frame.radius, 99))
    grid = CellGrid.for_box(frame.box, cell)
    ds = measure(frame, grid)
    z = ds.z.values
    keep_z = (z - grid.cell[2] / 2 >= margin_cells * grid.cell[2]) & (z + grid.cell[2] / 2 <= height - top_margin)
    sel = ds.phi.isel(x=slice(margin_cells, ds.sizes["x"] - margin_cells)).isel(z=np.flatnonzero(keep_z))
    return (float(sel.mean()) if sel.size else float("nan")), height
