"""The study's figures have data in every panel (the data are tested, not the pixels), on fields
measured from the bundled LAMMPS run."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest
import xarray as xr

import granel
from granel.study.postulates import phi_I0_fit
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
    from granel.study.figures import phi_I0_figure

    fields, _ = boxes
    fit = phi_I0_fit([fields], n_boot=100)
    fig = phi_I0_figure({"push": fields}, fit, tmp_path / "phi-I0.png")
    _panels_with_data(fig)
    scatter = fig.axes[0].collections[0].get_offsets()
    assert len(scatter) == int(np.isfinite(fields.I0.where(fields.phi > 0.5)).sum())
    assert (tmp_path / "phi-I0.png").stat().st_size > 10_000
    assert "fit" in fig.axes[0].get_legend().get_texts()[-1].get_text()


def test_coaxiality_figure(boxes, tmp_path):
    from granel.study.figures import coaxiality_figure

    fields, window = boxes
    fig = coaxiality_figure({"instantaneous": fields, "5-snapshot window": window}, [0.005, 0.01, 0.02],
                            tmp_path / "coax.png")
    _panels_with_data(fig)
    assert len(fig.axes[1].get_lines()) == 2 and len(fig.axes[1].get_lines()[0].get_xdata()) == 3
    assert (tmp_path / "coax.png").stat().st_size > 10_000


def test_coaxiality_and_lode_figures_draw_the_same_from_statistics_computed_before(boxes, tmp_path):
    """What the study's rows pass (the analysis' products): the statistics already computed, drawn byte for
    byte as the figure draws them from the boxes."""
    from granel.measurement import coaxiality_vs_threshold
    from granel.measurement.coaxiality import CoaxialityPlane
    from granel.study.figures import coaxiality_figure, lode_figure
    from granel.study.postulates import lode_by_state

    fields, window = boxes
    thresholds = [0.005, 0.01, 0.02]
    for plane in CoaxialityPlane:
        coaxiality_figure({"instantaneous": fields, "window": window}, thresholds, tmp_path / "a.png", plane=plane)
        stats = {name: coaxiality_vs_threshold(ds, thresholds, plane=plane)
                 for name, ds in (("instantaneous", fields), ("window", window))}
        coaxiality_figure(stats, thresholds, tmp_path / "b.png", plane=plane)
        assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes(), plane
    with pytest.raises(granel.errors.InputError, match="statistics"):
        coaxiality_figure({"instantaneous": stats["instantaneous"][:2]}, thresholds, tmp_path / "c.png")
    lode_figure(fields, tmp_path / "a.png", threshold=0.01)
    lode_figure(lode_by_state(fields, 0.01), tmp_path / "b.png", threshold=0.01)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


def test_element_figure(tmp_path):
    from granel.study.maps import element_figure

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
    from granel.study.figures import lode_figure

    fields, _ = boxes
    fig = lode_figure(fields, tmp_path / "lode.png", threshold=0.01)
    _panels_with_data(fig)
    assert len(fig.axes[0].get_legend().get_texts()) == 2  # flowing and static both present


@pytest.fixture(scope="module")
def example():
    """The bundled run, its 2.5d cells and 5d boxes over every frame, and its tracers."""
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        run = granel.load(path)
        grid = CellGrid.for_box(run[0].box)
        cells, boxes = granel.Measurement(grid, blocks=(None, (2, 1, 2))).run(run)
        frames = [run[k] for k in range(len(run))]
        yield {"run": run, "cells": cells, "boxes": boxes, "frames": frames}
        run.close()


def _image_or_points(ax) -> int:
    n = sum(int(np.isfinite(np.asarray(im.get_array(), dtype=float)).sum()) for im in ax.images)
    n += sum(len(c.get_offsets()) if len(c.get_offsets()) else len(c.get_segments()) if hasattr(c, "get_segments") else 0
             for c in ax.collections)
    return n


def test_flow_maps_cells_and_particles(example, tmp_path):
    from granel.study.maps import flow_maps

    cells, frames = example["cells"], example["frames"]
    panels = {"push, t = 0.0 tau": cells.isel(time=0), "push, t = 2.0 tau": cells.isel(time=-1)}
    fig = flow_maps(panels, tmp_path / "cells.png")
    maps = [ax for ax in fig.axes if ax.get_xlabel() == "x (d)"]
    assert len(maps) == 6 and all(ax.images and _image_or_points(ax) > 20 for ax in maps)
    fig = flow_maps(panels, tmp_path / "particles.png",
                    frames={"push, t = 0.0 tau": frames[0], "push, t = 2.0 tau": frames[-1]})
    maps = [ax for ax in fig.axes if ax.get_xlabel() == "x (d)"]
    scatter = maps[0].collections[0]
    assert len(scatter.get_offsets()) == len(frames[0])  # every particle drawn
    colours = np.asarray(scatter.get_array(), dtype=float)
    assert np.isfinite(colours).mean() > 0.9  # coloured by its cell's mu
    assert all(ax.get_ylabel() == "z (d)" and ax.get_title() for ax in maps)


def test_principal_figure_draws_every_box_and_the_force_network(example, tmp_path):
    from granel.study.maps import principal_figure

    boxes, frames = example["boxes"], example["frames"]
    states = {"before": boxes.isel(time=0), "during": boxes.isel(time=-1)}
    fig = principal_figure(states, 0.01, tmp_path / "principal.png", network=(frames[-1], (-4.0, 4.0, 2.0, 10.0)))
    filled = int((boxes.phi.isel(time=0).mean("y") > 0.3).sum())
    before = fig.axes[0]
    segments = sum(len(c.get_segments()) for c in before.collections)
    assert segments >= 3 * filled - 3  # three T0 eigenvectors per filled box
    red = [c for c in before.collections if np.allclose(c.get_colors()[0][:3], (0.839, 0.153, 0.157), atol=0.01)]
    assert red and len(red[0].get_segments()) >= filled - 1  # the maximal direction, highlighted
    during = fig.axes[1]
    assert len(during.collections) == 5  # 3 T0 + D0 maximal and minimal where it deforms
    network = fig.axes[2]
    widths = network.collections[0].get_linewidths()
    assert len(network.collections[0].get_segments()) > 50 and np.ptp(widths) > 0  # width follows the force
    assert "contact forces" in network.get_title()


def test_lagrangian_figure(example, tmp_path):
    from granel.study.dilation_figures import lagrangian_figure
    from granel.lagrangian.tracers import Tracers

    history = Tracers(spacing=5.0).compute(example["run"], example["cells"]).history
    fig = lagrangian_figure({"push": history, "push again": history}, tmp_path / "lagrangian.png", critical_mu=0.6)
    _panels_with_data(fig)
    paths = [line for line in fig.axes[0].get_lines() if len(line.get_xdata()) >= 2 and line.get_linestyle() == "-"]
    assert len(paths) == 2 * int((np.isfinite(history.phi).sum("time") >= 2).sum())
    assert len(fig.axes[1].collections) == 2
    # raw mu (as the study reads it), the study's critical mu drawn, the failing tracers' falls marked
    assert "raw" in fig.axes[0].get_ylabel()
    assert any(line.get_linestyle() == "--" and list(line.get_ydata()) == [0.6, 0.6] for line in fig.axes[0].get_lines())
    legend = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "failing: bold" in legend and "critical" in legend


def test_coaxiality_detail_figure(example, tmp_path):
    from granel.study.figures import coaxiality_detail_figure

    fig = coaxiality_detail_figure({"push": [(1, 30.0), (2, 25.0), (5, None), (10, 18.0)]},
                                   {"push": np.array([20.0, 40.0, np.nan, 70.0])}, tmp_path / "w.png", 0.02)
    _panels_with_data(fig)
    assert list(fig.axes[0].get_lines()[0].get_xdata()) == [1, 2, 10]  # the missing window left out
    assert len(fig.axes[1].patches) == 1  # one distribution per flow
    assert "(3)" in fig.axes[1].get_legend().get_texts()[0].get_text()  # of the 3 finite angles


def test_element_size_mu_I_and_steady_figures(example, tmp_path):
    from granel.study.analysis import inside_from, mu_I_fit, size_statistics
    from granel.study.figures import element_size_figure, mu_I_figure, steady_figure
    from granel.measurement import CellGrid

    frame, cells = example["frames"][-1], example["cells"]
    rows = []
    for size in (1.5, 2.5, 5.0):
        ds = granel.measure(frame, CellGrid.for_box(frame.box, (size, 8.0, size), align=(frame.box.lo[0], 0, 0)))
        rows.append({"size": size, **size_statistics([(ds, inside_from(cells.isel(time=-1), ds))], 0.01)})
    assert rows[0]["degenerate_fraction"] >= rows[-1]["degenerate_fraction"]
    assert rows[0]["phi"]["std"] > rows[-1]["phi"]["std"]  # small cells: phi scatters more
    fig = element_size_figure({"flows": ["push"], "sizes": rows}, tmp_path / "sizes.png")
    _panels_with_data(fig)
    fit = mu_I_fit([cells], n_boot=20)
    fig = mu_I_figure({"push": cells}, fit, tmp_path / "muI.png", residual_map=("push", cells))
    for ax in fig.axes[:2]:
        assert _image_or_points(ax) > 20
    assert fig.axes[2].images and _image_or_points(fig.axes[2]) > 10
    fig = steady_figure({"push": {"times": [0, 1, 2], "values": [0.1, 0.2, 0.2], "quantity": "speed (d/tau)",
                                  "steady": (1, 2), "arrest_time": 1.5}}, tmp_path / "steady.png")
    _panels_with_data(fig)
