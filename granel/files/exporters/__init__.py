"""granel's results for other viewers: :func:`fields_to_vtk` (ParaView), :func:`write_particles_dump` (a
LAMMPS dump for OVITO, whose per-particle columns :func:`granel.measurement.per_particle.particles_dump`
computes)."""

from .particles import write_particles_dump
from .vtk import fields_to_vtk

__all__ = ["fields_to_vtk", "write_particles_dump"]
