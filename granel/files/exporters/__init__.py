"""granel's results for other viewers: :func:`fields_to_vtk` (ParaView), :func:`particles_dump` (OVITO)."""

from .particles import particles_dump
from .vtk import fields_to_vtk

__all__ = ["fields_to_vtk", "particles_dump"]
