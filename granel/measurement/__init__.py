"""Measurement of granular elements on a grid of cells (docs/physics.md, "Measuring a granular element")."""

from .averaging import time_average
from .bulk import bulk_packing_fraction, packing_structure
from .coaxiality import CoaxialityStats, coaxiality, coaxiality_vs_threshold
from .fields import Measurement, measure, measure_run
from .grid import DEFAULT_CELL, CellGrid
from .packing import sphere_cuboid_volume
from .registry import FIELDS, PRIMARY, VARIABLES, Field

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
    "measure_run",
    "sphere_cuboid_volume",
    "time_average",
]
