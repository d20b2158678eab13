"""The analysis stage writes what the figures draw (granel.study.figure_products), and the figures stage
only selects from it and draws: run with every analysis function made to raise, it draws the same bytes."""

from __future__ import annotations

import json
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from tests.helpers import bundled_push_flows

#: the functions that compute what a figure draws; the figures stage calls none of them
ANALYSIS = [("granel.study.figure_products", "figure_data"), ("granel.study.analysis", "analyse"),
            ("granel.study.analysis", "steady_fields"), ("granel.study.analysis", "flow_tracers"),
            ("granel.study.analysis", "material_tracers"), ("granel.study.analysis", "without_pusher"),
            ("granel.study.windows", "windowed"), ("granel.study.readings", "windowed"),
            ("granel.study.fluidity", "steady_average"), ("granel.study.fluidity", "predict"),
            ("granel.study.fluidity", "reading_maps"), ("granel.study.fluidity", "solve_fluidity"),
            ("granel.study.postulates", "lode_by_state"), ("granel.statistics.intervals", "tensor_angle"),
            ("granel.measurement", "coaxiality"), ("granel.measurement", "coaxiality_vs_threshold"),
            ("granel.measurement.coaxiality", "coaxiality"),
            ("granel.measurement.coaxiality", "coaxiality_vs_threshold")]


def _forbid(monkeypatch):
    import importlib

    def refuse(*args, **kwargs):
        raise AssertionError("the figures stage computed what the analysis stage stores")

    for module, name in ANALYSIS:
        monkeypatch.setattr(importlib.import_module(module), name, refuse)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """The bundled push run measured, analysed, its figure products written and its figures drawn by
    computing them in memory (the reference)."""
    from granel.study.analysis import analyse
    from granel.study.drawing import draw_figures
    from granel.study.figure_products import write_figure_products

    root = tmp_path_factory.mktemp("products")
    with bundled_push_flows() as (flows, plan):
        numbers = analyse(flows, plan)
        (root / "analysis").mkdir()
        written = write_figure_products(flows, numbers, plan, root / "analysis")
        stored = json.loads(json.dumps(numbers.to_dict()))
        (root / "computed").mkdir()
        computed = draw_figures(flows, stored, root / "computed", plan)
        yield root, flows, stored, plan, written, computed


def test_the_analysis_writes_one_product_per_flow(analysed):
    from granel.study.figure_products import figure_data, read_figure_products

    root, flows, numbers, plan, written, _ = analysed
    assert written == ["figures-push.nc"]
    read = read_figure_products(root / "analysis", ["push"])["push"]
    fresh = figure_data(flows, numbers, plan)["push"]
    for part in ("shown", "states", "steady", "lode", "coaxiality", "codirection", "fluidity", "tracers"):
        a, b = getattr(read, part), getattr(fresh, part)
        assert a is not None and b is not None, part
        xr.testing.assert_identical(a, b.drop_encoding()) if part not in ("steady", "tracers", "shown", "states") \
            else xr.testing.assert_equal(a, b)
    assert read.states.sizes["time"] == 3  # before, during, after the arrest
    assert np.array_equal(read.fluidity["mask"].values, fresh.fluidity["mask"].values)
    assert read.readings().keys() == fresh.readings().keys()
    assert read_figure_products(root / "analysis", ["push", "other"]) is None  # a flow without its file: none


def test_the_figures_from_the_products_compute_nothing_and_are_the_same_bytes(analysed, monkeypatch, tmp_path):
    from granel.study.drawing import draw_figures

    root, flows, numbers, plan, _, computed = analysed
    _forbid(monkeypatch)
    drawn = draw_figures(flows, numbers, tmp_path, plan, products=root / "analysis")
    assert drawn == computed and len(drawn) >= 15
    for name in drawn:
        assert (tmp_path / name).read_bytes() == (root / "computed" / name).read_bytes(), name


def test_an_analysis_without_products_gets_them_computed_with_a_warning(analysed, tmp_path):
    """An analysis stage made by a granel before the figure products (an old folder, granel figures): the
    figures are drawn all the same, from the stored measurements, and the warning says what to run."""
    from granel.study.drawing import draw_figures
    from granel.study.stages import StageResult

    root, flows, numbers, plan, _, computed = analysed
    old = StageResult("analysis", root / "analysis", ("numbers.json",), "d", True, 0.0, 0.0)
    with pytest.warns(UserWarning, match="holds no figure products"):
        drawn = draw_figures(flows, numbers, tmp_path, plan, products=old)
    assert drawn == computed
    assert all((tmp_path / n).read_bytes() == (root / "computed" / n).read_bytes() for n in drawn)


def test_granel_study_figures_stage_reads_only_the_products(tmp_path, monkeypatch):
    """granel study end to end: the analysis stage lists its figure product in its manifest, and the figures
    stage, remade with every analysis function raising, draws the same bytes."""
    from granel.study.on_run import study

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            study(path, tmp_path / "s", progress=False)
            manifest = json.loads((tmp_path / "s" / "analysis" / "stage.json").read_text())
            assert "figures-run.nc" in manifest["products"]
            figures = tmp_path / "s" / "figures"
            before = {p.name: p.read_bytes() for p in figures.glob("*.png")}
            (figures / "stage.json").unlink()  # the figures stage is remade, the analysis reused
            _forbid(monkeypatch)
            study(path, tmp_path / "s", progress=False)
    after = {p.name: p.read_bytes() for p in Path(figures).glob("*.png")}
    assert after == before and len(after) >= 15
