"""The grid of cuboid cells on which granular elements are measured."""

from __future__ import annotations

import numpy as np

from ..model.frame import Box

from ..errors import InputError

__all__ = ["CellGrid", "DEFAULT_CELL", "MAX_CELLS"]

#: The study's granular element: 2.5d x 8d x 2.5d (x, y, z); with the 8d
#: periodic depth a cell spans the whole depth in y.
DEFAULT_CELL = (2.5, 8.0, 2.5)
#: most cells a grid may have: 1e7 cells of 8-byte tensors are gigabytes of fields per frame
MAX_CELLS = 10_000_000


class CellGrid:
    """Cuboid cells tiling the region [lo, hi].

    Parameters
    ----------
    lo, hi : 3 floats
        Corners of the gridded region, in d.
    cell : 3 floats
        Cell edge lengths (dx, dy, dz), in d. Each edge must divide
        ``hi - lo`` into a whole number of cells (to 1e-9 relative).

    Attributes
    ----------
    shape : (nx, ny, nz)
    centres : tuple of three 1-D arrays, the cell centres along x, y, z.
    cell_volume : float, dx*dy*dz in d^3.
    """

    def __init__(self, lo, hi, cell=DEFAULT_CELL):
        lo = np.array(lo, dtype=np.float64).reshape(-1)  # copies: the grid never shares the caller's arrays
        hi = np.array(hi, dtype=np.float64).reshape(-1)
        cell = np.array(cell, dtype=np.float64).reshape(-1)
        for name, arr in (("lo", lo), ("hi", hi), ("cell", cell)):
            if arr.shape != (3,):
                raise InputError(f"CellGrid {name}: expected 3 numbers (x, y, z), got {arr.shape[0]}")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"CellGrid {name}: values must be finite, got {arr.tolist()}")
        if np.any(cell <= 0):
            raise InputError(f"CellGrid cell: edge lengths must be > 0, got {cell.tolist()}")
        if np.any(hi <= lo):
            raise InputError(f"CellGrid: hi must exceed lo on every axis, got lo={lo.tolist()} hi={hi.tolist()}")
        counts = (hi - lo) / cell
        if float(np.prod(np.maximum(counts, 1.0))) > MAX_CELLS:
            raise InputError(
                f"CellGrid: cells of {cell.tolist()} d over a region of {(hi - lo).tolist()} d make "
                f"{float(np.prod(np.maximum(counts, 1.0))):.3g} cells, more than the limit of {MAX_CELLS:.0e}; "
                "use larger cells (lengths are in particle diameters d; the study's cell is 2.5 x 8 x 2.5)"
            )
        shape = np.rint(counts).astype(np.int64)
        if np.any(np.abs(counts - shape) > 1e-9 * np.maximum(counts, 1)) or np.any(shape < 1):
            axis = "xyz"[int(np.argmax(np.abs(counts - shape) > 1e-9 * np.maximum(counts, 1)))]
            raise InputError(
                f"CellGrid: the cell edge along {axis} does not tile [lo, hi]: "
                f"(hi - lo)/cell = {counts.tolist()}. Choose hi - lo a whole multiple of the cell, "
                "or use CellGrid.for_box(box, cell), which rounds the region outwards."
            )
        self.lo = lo
        self.hi = lo + shape * cell
        self.cell = cell
        self.shape = tuple(int(s) for s in shape)
        for arr in (self.lo, self.hi, self.cell):
            arr.flags.writeable = False

    @classmethod
    def for_box(cls, box: Box, cell=DEFAULT_CELL, align=None) -> "CellGrid":
        """A grid aligned with ``box``.

        Along periodic axes the cell edge is adjusted to the nearest whole
        divisor of the period (a cell never straddles the period twice); a
        cell as long as the period spans the whole periodic depth. Along the
        other axes cells start at ``box.lo`` (the walls and the base) and as
        many cells are taken as cover the box, the last one possibly
        reaching beyond ``box.hi`` (its volume inside the box is what phi
        uses). ``align`` (3 floats or None) shifts the grid origin along
        non-periodic axes: cells then have a face at ``align`` (e.g. x = 0,
        the silo's centre line) instead of at ``box.lo``.
        """
        cell = np.asarray(cell, dtype=np.float64).reshape(-1)
        if cell.shape != (3,) or not np.all(np.isfinite(cell)) or np.any(cell <= 0):
            raise InputError(f"CellGrid.for_box cell: expected 3 positive edge lengths, got {cell.tolist()}")
        lo = np.array(box.lo, dtype=np.float64)
        hi = np.array(box.hi, dtype=np.float64)
        L = hi - lo
        new_cell = cell.copy()
        for ax in range(3):
            if box.periodic[ax]:
                n = max(1, int(min(np.rint(L[ax] / cell[ax]), 2.0**62)))
                new_cell[ax] = L[ax] / n
            else:
                origin = lo[ax] if align is None else float(align[ax])
                k0 = np.floor((lo[ax] - origin) / cell[ax] + 1e-9)
                lo[ax] = origin + k0 * cell[ax]
                n = max(1, int(min(np.ceil((hi[ax] - lo[ax]) / cell[ax] - 1e-9), 2.0**62)))
                hi[ax] = lo[ax] + n * cell[ax]
        return cls(lo, hi, new_cell)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.cell))

    @property
    def centres(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(self.lo[ax] + (np.arange(self.shape[ax]) + 0.5) * self.cell[ax] for ax in range(3))

    def edges(self, axis: int) -> np.ndarray:
        """Cell faces along one axis, (n + 1,) in d."""
        return self.lo[axis] + np.arange(self.shape[axis] + 1) * self.cell[axis]

    def volume_in_box(self, box: Box) -> np.ndarray:
        """Volume of each cell that lies inside the box, (nx, ny, nz) in d^3.

        Along periodic axes the whole cell counts; along the others only the
        part between ``box.lo`` and ``box.hi`` (the walls), so that cells cut
        by a wall report the packing fraction of the space particles can
        occupy.
        """
        parts = []
        for ax in range(3):
            e = self.edges(ax)
            if box.periodic[ax]:
                parts.append(np.diff(e))
            else:
                parts.append(np.clip(np.minimum(e[1:], box.hi[ax]) - np.maximum(e[:-1], box.lo[ax]), 0.0, None))
        return parts[0][:, None, None] * parts[1][None, :, None] * parts[2][None, None, :]

    def __eq__(self, other):
        return (
            isinstance(other, CellGrid)
            and np.array_equal(self.lo, other.lo)
            and np.array_equal(self.hi, other.hi)
            and np.array_equal(self.cell, other.cell)
        )

    def __repr__(self):
        return f"CellGrid(lo={self.lo.tolist()}, hi={self.hi.tolist()}, cell={self.cell.tolist()}, shape={self.shape})"
