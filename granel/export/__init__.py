"""granel's results for other viewers: :func:`fields_to_vtk` (ParaView)."""

from .vtk import fields_to_vtk

__all__ = ["fields_to_vtk"]
