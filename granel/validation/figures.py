"""Figures of the validation flows (matplotlib inside the functions only, no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plotting import label_axes, save_figure
from .shear_zone import erf_profile
from .split_bottom import ZoneRecord

__all__ = ["shear_zone_figure"]


def shear_zone_figure(zone: ZoneRecord, path, title: str | None = None, widths_by_height=None) -> Path:
    """Left: the time-averaged sliding velocity v_y / V across the split, slab by slab (points), with each
    slab's error-function fit (lines). Right: the fitted width W against the slab's height z, with its 95 %
    interval and the width fitted on each half of the window (a zone still widening shows as two halves
    apart). ``widths_by_height``: optionally {label: (H, W, low, high)} of other layers' surface widths,
    drawn on the right against their height H."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.4))
    left, right = fig.subplots(1, 2)
    colours = [f"C{k % 10}" for k in range(len(zone.z))]
    fine = np.linspace(zone.x.min(), zone.x.max(), 400)
    for k, z in enumerate(zone.z):
        c, w = zone.centre[k].value, zone.width[k].value
        left.plot(zone.x, zone.profile[k], "o", ms=2.5, color=colours[k])
        if np.isfinite(c) and np.isfinite(w):
            left.plot(fine, erf_profile(fine, c, w), "-", lw=1, color=colours[k], label=f"z = {z:.1f} d: W = {w:.2f} d")
    label_axes(left, "x (d; the split at 0)", "$v_y / V$",
               f"sliding velocity across the split, {zone.window[0]:.0f}-{zone.window[1]:.0f} $\\tau$", legend=True,
               fontsize=6, loc="upper left")
    value = np.array([e.value for e in zone.width])
    err = np.array([[e.value - e.low for e in zone.width], [e.high - e.value for e in zone.width]])
    right.errorbar(zone.z, value, yerr=err, fmt="o-", color="k", capsize=3, label="W, whole window (95 %)")
    for half, marker in zip(zone.halves, ("v", "^")):
        if len(half):
            right.plot(zone.z, half, marker, color="0.5", ms=4, ls="none",
                       label=f"{'first' if marker == 'v' else 'second'} half of the window")
    right.axvline(zone.height, color="C3", lw=0.8, ls=":", label=f"free surface, H = {zone.height:.1f} d")
    for name, (h, w, lo, hi) in (widths_by_height or {}).items():
        right.errorbar([h], [w], yerr=[[w - lo], [hi - w]], fmt="s", capsize=3, label=name)
    label_axes(right, "height z (d)", "zone width W (d)", f"V = {zone.speed:g} d/$\\tau$, {zone.n_frames} frames",
               legend=True, fontsize=7, loc="upper left")
    right.set_ylim(bottom=0)
    return save_figure(fig, path, title)
