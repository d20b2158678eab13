"""How precisely a text dump's numbers were printed, and what that allows the checks that join its rows.

LAMMPS writes floats with ``%g`` (six significant digits) unless ``dump_modify format`` says otherwise,
so a position of 23.4567 d is known to 5e-5 d and a distance recomputed from two such positions to about
2e-4 d. The checks that pair the rows of ``compute pair/local`` with the atoms they name
(:func:`granel.files.lammps_convert.build_frame`) compare such recomputed numbers with the
printed ones, so their tolerances must follow the printing: :func:`significant_digits` reads how many
digits each column has, :class:`Printed` turns that into error bounds.

    digits = significant_digits(lines, ncols)       # per column, the most digits of any sampled value
    rel = relative_rounding(digits)                 # half a unit in the last printed place, relative
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = ["significant_digits", "relative_rounding", "Printed", "FULL_PRECISION_DIGITS", "SAMPLE_ROWS"]

#: digits from which a number is taken as printed at full double precision (%.17g prints 17; a double
#: holds 15.95 decimal digits)
FULL_PRECISION_DIGITS = 16
#: rows of a snapshot whose values are read for their digits (evenly spread over the snapshot)
SAMPLE_ROWS = 256
_NUMBER = re.compile(r"^[+-]?(\d*)(?:\.(\d*))?(?:[eE][+-]?\d+)?$")


def _digits(token: str) -> int:
    """Significant digits of one printed number ("-0.000123456" -> 6, "1e+06" -> 1, "nan" -> 0)."""
    m = _NUMBER.match(token)
    if m is None:
        return 0
    mantissa = (m.group(1) + (m.group(2) or "")).lstrip("0")
    return len(mantissa)


def significant_digits(lines: list[str], ncols: int) -> np.ndarray:
    """For each of ``ncols`` columns, the most significant digits of its values in up to
    :data:`SAMPLE_ROWS` of ``lines`` (rows of numbers; %g drops trailing zeros, so the most over many
    values is the format's precision)."""
    out = np.zeros(ncols, dtype=np.int64)
    if not lines:
        return out
    step = max(1, len(lines) // SAMPLE_ROWS)
    for line in lines[::step]:
        tokens = line.split()
        if len(tokens) != ncols:
            continue
        out = np.maximum(out, [_digits(t) for t in tokens])
    return out


def relative_rounding(digits) -> np.ndarray:
    """Half a unit in the last printed place, relative to the value: 0.5 x 10^(1 - digits); 0 where the
    column was printed at full precision."""
    d = np.asarray(digits, dtype=np.float64)
    rel = 0.5 * 10.0 ** (1.0 - np.maximum(d, 1.0))
    return np.where(d >= FULL_PRECISION_DIGITS, 0.0, rel)


@dataclass(frozen=True)
class Printed:
    """Error bounds of the numbers a frame was built from, as printed: ``position`` (3,) the largest
    rounding error of a coordinate along each axis (d), ``force`` and ``dist`` the relative rounding of
    the contact forces and of ``compute pair/local dist``, ``radius`` that of the radii (the particles'
    and a wall fix's column 8 may come from dumps printed alike or not). :data:`EXACT` is a frame from
    memory."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: float = 0.0
    dist: float = 0.0
    radius: float = 0.0

    @classmethod
    def of_positions(cls, rel_xyz, lo, hi, scaled: bool, force: float = 0.0, dist: float = 0.0,
                     radius: float = 0.0) -> Printed:
        """Bounds from the relative rounding of the x, y, z columns: a coordinate within the box
        ``lo``-``hi`` is at most max(|lo|, |hi|) in size (a scaled one is a fraction of hi - lo)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        size = (hi - lo) if scaled else np.maximum(np.abs(lo), np.abs(hi))
        return cls(tuple(float(v) for v in np.asarray(rel_xyz, float) * size), float(force), float(dist), float(radius))

    @property
    def exact(self) -> bool:
        return not any(self.position) and not self.force and not self.dist and not self.radius

    def distance_error(self, dist) -> np.ndarray:
        """Bound on |distance from the printed positions - printed dist| for true distances ``dist``:
        each end's rounding (twice the position bound's norm) plus the dist column's own rounding."""
        return 2.0 * float(np.linalg.norm(self.position)) + self.dist * np.abs(dist)

    def direction_error(self, r) -> np.ndarray:
        """Bound on the angle (rad) between a printed force's direction and the direction between the
        printed positions, for contacts at distance ``r``: the positions' rounding over the distance,
        and the force components' rounding (sqrt(3) times their relative rounding)."""
        return 2.0 * float(np.linalg.norm(self.position)) / np.maximum(r, 1e-300) + np.sqrt(3.0) * self.force


EXACT = Printed()
