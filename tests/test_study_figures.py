"""The study's figures have data in every panel (the data are tested, not the pixels), on fields
measured from the bundled LAMMPS run."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
import xarray as xr

import granel
from granel.findings import phi_I0_fit
from granel.measurement import CellGrid


@pytest.fixture(scope="module")
def boxes():
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            grid = CellGrid.for_box(run[0].box)
            frames = [granel.measure(f, grid, block=(2, 1, 2)) for f in run]
    return xr.concat(frames, dim="time"), granel.time_average(frames[:5])


def _panels_with_data(fig):
    """Each axes holds drawn data: a line, a collection with offsets, or histogram patches."""
    for ax in fig.axes:
        points = sum(len(line.get_xdata()) for line in ax.get_lines())
        points += sum(len(c.get_offsets()) for c in ax.collections)
        points += len(ax.patches)
        assert points > 0, f"panel {ax.get_title()!r} is empty"
        assert ax.get_xlabel() and ax.get_ylabel(), "labelled axes"


def test_phi_I0_figure(boxes, tmp_path):
    from granel.figures import phi_I0_figure

    fields, _ = boxes
    fit = phi_I0_fit([fields], n_boot=100)
    fig = phi_I0_figure({"push": fields}, fit, tmp_path / "phi-I0.png")
    _panels_with_data(fig)
    scatter = fig.axes[0].collections[0].get_offsets()
    assert len(scatter) == int(np.isfinite(fields.I0.where(fields.phi > 0.5)).sum())
    assert (tmp_path / "phi-I0.png").stat().st_size > 10_000
    assert "fit" in fig.axes[0].get_legend().get_texts()[-1].get_text()


def test_coaxiality_figure(boxes, tmp_path):
    from granel.figures import coaxiality_figure

    fields, window = boxes
    fig = coaxiality_figure({"instantaneous": fields, "5-snapshot window": window}, [0.005, 0.01, 0.02],
                            tmp_path / "coax.png")
    _panels_with_data(fig)
    assert len(fig.axes[1].get_lines()) == 2 and len(fig.axes[1].get_lines()[0].get_xdata()) == 3
    assert (tmp_path / "coax.png").stat().st_size > 10_000


def test_element_figure(tmp_path):
    from granel.figures import element_figure

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            frame = run[0]
    lo = np.array([-2.5, frame.box.lo[1], 10.0])
    hi = lo + [2.5, 8.0, 2.5]
    fig = element_figure(frame, lo, hi, tmp_path / "element.png")
    x = frame.box.wrap(frame.x)
    n_inside = int(np.all((x >= lo) & (x < hi), axis=1).sum())
    ax = fig.axes[0]
    assert n_inside > 10 and len(ax.collections) == n_inside  # one sphere per particle of the cell
    assert ax.get_zlabel() == "z (d)" and f"{n_inside} particles" in ax.get_title()


def test_lode_figure(boxes, tmp_path):
    from granel.figures import lode_figure

    fields, _ = boxes
    fig = lode_figure(fields, tmp_path / "lode.png", threshold=0.01)
    _panels_with_data(fig)
    assert len(fig.axes[0].get_legend().get_texts()) == 2  # flowing and static both present
