"""The fluidity model's three tests in the study's analysis (granel.study.fluidity), end to end on the
bundled run (granel's push) and, in tests/test_study_on_run.py, on a LAMMPS drain: records with
intervals, the rows of the table, the figures."""

from __future__ import annotations

import json
from importlib import resources

import pytest

import granel
from granel.measurement import CellGrid
from tests.helpers import bundled_push_flows


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    from granel.study.analysis import analyse
    from granel.study.drawing import draw_figures

    out = tmp_path_factory.mktemp("fluidity")
    with bundled_push_flows() as (flows, plan):
        numbers = analyse(flows, plan)
        figures = draw_figures(flows, json.loads(json.dumps(numbers.to_dict())), out, plan)
    return numbers, figures, out


def test_every_test_has_its_record_with_intervals(analysed):
    numbers, _, _ = analysed
    rec = numbers.flows["push"].more["fluidity"]
    c = rec["collapse"]
    assert c["n"] >= 20 and 0 < c["spread"] and 0 < c["control_spread"]
    for method in ("solution", "equation"):
        fit = rec[method]
        for name in ("A", "mu_s", "b"):
            e = fit[name]
            assert e["value"] is not None, (method, name)
            # an interval where two blocks of frames fit in the steady window, an honest none otherwise (the
            # bundled run's window: 8 frames, blocks of 6)
            assert (e["low"] is None) == (rec["n_frames"] < 2 * e["block_length"]), (method, name, e)
        assert fit["rms_nonlocal"] is not None and fit["rms_local"] is not None
        assert fit["rms_nonlocal"] <= fit["rms_local"] * (1 + 1e-3), "the nonlocal model holds the local law"
    pred = rec["solution"]["prediction"]
    assert set(pred["errors"]["nonlocal"]) == {"all", "creeping", "walls", "core"}
    none = pred["local_predicts_no_flow"]
    assert none["n"] > 0 and none["nonlocal"] < none["local"], \
        "where a local law predicts no flow, the nonlocal model predicts the DEM's creep better"
    # the other readings of the boundary condition on g: the push has no opening, so its outflow reading is
    # the zero gradient's; the no-flow wall is fitted on its own, with intervals and a prediction
    faces = rec["solution"]["faces"]
    assert "opening" not in faces and faces["wall"] > 0 and faces["surface"] > 0
    assert rec["boundaries"]["outflow"] == {"same_as": "zero-gradient", "faces": faces}
    walls = rec["boundaries"]["walls-zero"]
    assert walls["boundary"] == "walls-zero" and walls["A"]["value"] is not None
    assert set(walls["prediction"]["errors"]["nonlocal"]) == {"all", "creeping", "walls", "core"}
    assert walls["rms_nonlocal"] <= walls["rms_local"] * (1 + 1e-3)


def test_the_table_and_the_figures_show_them(analysed):
    from granel.study.verdicts import numbers_table

    numbers, figures, out = analysed
    rows = numbers_table(numbers, section="fluidity")
    assert not any(r[0].startswith("nonlocal fit (") for r in numbers_table(numbers)), "a section of its own"
    names = [r[0] for r in rows]
    assert any(n.startswith("fluidity collapse g d/dv = F(phi)") for n in names)
    assert sum(n.startswith("nonlocal fit (") for n in names) == 2
    assert any(n.startswith("gamma_dot predicted from the stresses") for n in names)
    readings = [r for r in rows if r[0].startswith("boundary condition on g: ")]
    assert [r[0].split(":")[1].split(",")[0].strip() for r in readings] == ["outflow", "walls-zero"]
    assert "no opening" in readings[0][4]
    # each parameter with its interval, or the reason it has none (the bundled run's window: 8 frames)
    assert readings[1][2].count("[") + readings[1][2].count("no interval") >= 3
    assert numbers.study["fluidity_A"]["value"] == 0.48, "the published value travels with its row"
    assert "15_fluidity_collapse.png" in figures and "16_fluidity_maps_push.png" in figures
    assert (out / "16_fluidity_maps_push.png").stat().st_size > 10_000


def test_the_collapse_across_flows_pools_their_elements():
    from granel.study.fluidity import collapse, collapse_across, steady_average

    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        with granel.load(path) as run:
            cells, = granel.Measurement(CellGrid.for_box(run[0].box)).run(run, frames=range(2, 9))
    one = collapse(steady_average(cells))
    both = collapse_across({"a": cells, "b": cells})
    assert both["n"] == 2 * one["n"] and both["flows"] == ["a", "b"]
    assert both["spread"] == pytest.approx(one["spread"], rel=1e-9), "the same elements twice: the same spread"
    assert collapse_across({"a": cells}) is None
