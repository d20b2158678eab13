"""Bridges from DEM engines to granel's data model.

Each engine module converts the live state of a simulation into a
:class:`granel.Frame` at the boundary, so that nothing downstream depends on
the engine.  :mod:`granel.engines.lammps_frame` does it for an in-process
LAMMPS instance (the optional ``lammps`` extra: ``pip install -e .[lammps]``).
"""
