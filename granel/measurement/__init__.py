"""Measurement of granular elements on a grid of cells (docs/physics.md, "Measuring a granular element")."""

from .bulk import bulk_packing_fraction, packing_structure
from .coaxiality import CoaxialityStats, coaxiality, coaxiality_vs_threshold
from .fields import PRIMARY, VARIABLES, Measurement, measure, time_average
from .grid import DEFAULT_CELL, CellGrid
from .packing import sphere_cuboid_volume
from .registry import FIELDS, Field

__all__ = [
    "bulk_packing_fraction",
    "packing_structure",
    "CellGrid",
    "CoaxialityStats",
    "DEFAULT_CELL",
    "FIELDS",
    "Measurement",
    "Field",
    "PRIMARY",
    "VARIABLES",
    "coaxiality",
    "coaxiality_vs_threshold",
    "measure",
    "sphere_cuboid_volume",
    "time_average",
]
