"""granel's own DEM engine in numba (``--engine native [--device cpu|cuda]``): :class:`NativeEngine`."""

from .engine import NativeEngine

__all__ = ["NativeEngine"]
