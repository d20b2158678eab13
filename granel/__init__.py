"""granel: granular elements from DEM simulations of dense granular flow.

Coarse-grains particle snapshots into continuum fields (packing fraction,
contact stress, velocity gradient, ...) on a grid of granular elements and
tests continuum postulates on them, following Rycroft, Kamrin & Bazant,
"Assessing continuum postulates in simulations of granular flow" (2009).
"""

from .model.frame import Box, Contacts, Frame, FrameError
from .measurement import CellGrid, Measurement, coaxiality, coaxiality_vs_threshold, measure, time_average
from .files.runfile import Run, RunWriter, load
from .model.scenario import Scenario, ScenarioError, preset
from .version import __version__

__all__ = [
    "Box",
    "CellGrid",
    "Contacts",
    "Frame",
    "FrameError",
    "Measurement",
    "Run",
    "RunWriter",
    "Scenario",
    "ScenarioError",
    "coaxiality",
    "coaxiality_vs_threshold",
    "load",
    "measure",
    "preset",
    "time_average",
    "__version__",
]
