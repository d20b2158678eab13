"""Colour ranges in the field registry: every map reads a field's colour limits from its row
(granel.measurement.registry.ColourRange, granel.plotting.colour_norm), none chooses them by hand."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from granel.measurement import registry
from granel.measurement.registry import FIELD, ColourRange


def test_the_study_maps_fields_have_their_ranges_in_their_rows():
    for name in ("phi", "mu", "D0_norm", "I0", "p", "fluidity"):
        assert FIELD[name].colour_range is not None, name
    assert FIELD["phi"].colour_range.limits == (0.5, 0.68)
    assert FIELD["mu"].colour_range.limits == (0.0, 0.8)
    assert registry.colour_range("a_user_variable") is registry.DEFAULT_RANGE


def test_colour_norm_follows_the_rows():
    from matplotlib.colors import LogNorm, Normalize

    from granel.plotting import colour_norm

    values = np.array([0.0, 1e-4, 1e-3, 0.01, 0.1, 1.0, np.nan])
    phi = colour_norm("phi", values)
    assert type(phi) is Normalize and (phi.vmin, phi.vmax) == (0.5, 0.68)
    rate = colour_norm("D0_norm", values)  # 3 decades below the 99 % quantile
    top = float(np.quantile(values[np.isfinite(values)], 0.99))
    assert isinstance(rate, LogNorm) and rate.vmax == top and rate.vmin == top * 1e-3
    assert colour_norm("D0_norm", np.zeros(4)) is None  # at rest: matplotlib's own
    p = colour_norm("p", values)  # positive values, at most 4 decades
    assert isinstance(p, LogNorm) and p.vmax == 1.0 and p.vmin == max(np.quantile(values[1:6], 0.02), 1e-4)
    g = colour_norm("fluidity", np.array([np.nan, -1.0]))
    assert isinstance(g, LogNorm) and (g.vmin, g.vmax) == (1e-4, 1.0)  # nothing positive: its empty limits
    other = colour_norm("dv", values)
    assert type(other) is Normalize and other.vmin == np.quantile(values[:6], 0.02)
    own = colour_norm("phi", values, ColourRange(limits=(0.0, 1.0)))
    assert (own.vmin, own.vmax) == (0.0, 1.0)


def test_a_bad_range_is_refused():
    with pytest.raises(ValueError, match="scale"):
        ColourRange("sqrt")
    with pytest.raises(ValueError, match="decades"):
        ColourRange("log", quantiles=(None, 0.99))


def test_no_map_chooses_a_fields_limits_by_hand():
    """The maps take their norms from colour_norm: no Normalize or LogNorm of their own for a field."""
    from granel import plotting
    from granel.study import fluidity_figures, maps

    for source in (inspect.getsource(plotting.field_maps), inspect.getsource(plotting.map_norm),
                   inspect.getsource(maps.flow_maps), inspect.getsource(fluidity_figures.fluidity_maps_figure)):
        assert "Normalize(" not in source and "LogNorm(" not in source
