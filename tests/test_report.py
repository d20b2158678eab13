"""The reproduction's analysis, figures and report on the bundled LAMMPS run (standing in for the three
flows), and report.html opened in a real headless browser (Debian's chromium)."""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import granel
from granel.measurement import CellGrid


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """analyse + draw_figures + the report, on the bundled push run standing for all three flows."""
    from granel.analysis import analyse
    from granel.report import report_blocks, write_html, write_markdown
    from granel.reproduce import FLOWS, Plan, draw_figures
    from granel.tracers import Tracers

    out = tmp_path_factory.mktemp("report")
    with resources.as_file(resources.files("granel") / "data" / "example-push.h5") as path:
        run = granel.load(path)
        grid = CellGrid.for_box(run[0].box)
        cells = xr.concat([granel.measure(f, grid) for f in run], dim="time").assign_coords(time=run.times)
        boxes = xr.concat([granel.measure(f, grid, block=(2, 1, 2)) for f in run],
                          dim="time").assign_coords(time=run.times)
        history = Tracers(spacing=5.0).compute(run, cells).history
        plan = Plan("demo", arrest_time=1.8, settle_after=0.2, n_boot=100, windows=(1, 2, 5),
                    coaxiality_threshold=0.01, steady_window=0.6, steady_tolerance=0.3)
        flows = {f.key: {"run": run, "cells": cells, "boxes": boxes, "tracers": history, "label": f.label,
                         "study_time": f.study_time} for f in FLOWS}
        numbers = json.loads(json.dumps(analyse(flows, plan, None)))  # as stored
        (out / "figures").mkdir()
        figures = draw_figures(flows, numbers, out / "figures", plan)
        run.close()
    blocks = report_blocks(numbers, figures, [("sim-tall-drain", 12.0, False), ("analysis", 3.0, True)])
    write_markdown(blocks, out / "report.md")
    write_html(blocks, out / "report.html", out / "figures")
    return out, numbers, figures


def test_every_figure_is_drawn(reproduction):
    out, numbers, figures = reproduction
    expected = {"01_element.png", "02_maps_cells.png", "03_maps_particles.png", "05_phi_I0.png", "06_lagrangian.png",
                "07_coaxiality.png", "08_coaxiality_windows.png", "10_lode.png", "11_mu_I.png", "12_steady.png",
                "04_principal_tall-drain.png", "04_principal_wide-drain.png", "04_principal_push.png"}
    assert expected <= set(figures)
    assert all((out / "figures" / name).stat().st_size > 10_000 for name in figures)


def test_numbers_have_intervals_and_say_what_they_were_measured_on(reproduction):
    _, numbers, _ = reproduction
    push = numbers["flows"]["push"]
    assert push["steady"] is not None and push["steady"]["max_deviation"] <= push["steady"]["tolerance"]
    assert push["shown_time"] <= 1.8 and push["after_frame"] is not None  # arrested at 1.8 in this plan
    med = push["mu_inside"]["median"]
    assert med["low"] < med["value"] < med["high"] and med["n_independent"] > 0
    co = push["coaxiality"]
    assert 0 < co["instantaneous"]["value"] < 90
    assert [r["window"] for r in co["by_window"]] == [1, 2, 5]
    assert co["by_window"][0]["mean"] == pytest.approx(co["instantaneous"]["value"])
    assert co["window20"] is None  # the steady window is shorter than 20 snapshots: said, not faked
    fit = numbers["pooled"]["phi_I0"]["frobenius"]
    assert fit["n_cells"] > 100 and fit["reading"]


def test_table_says_plainly_where_granel_differs(reproduction):
    from granel.report import numbers_table

    _, numbers, _ = reproduction
    changed = copy.deepcopy(numbers)
    inst = changed["flows"]["push"]["coaxiality"]["instantaneous"]
    inst.update(value=35.0, low=30.0, high=40.0)
    rows = {r[0]: r for r in numbers_table(changed)}
    row = rows["mean T0-D0 angle, instantaneous, wide silo pushing"]
    assert row[1] == "about 12 deg" and row[3].startswith("differs:") and "threshold" in row[3]
    inst.update(value=12.5, low=9.0, high=16.0)
    rows = {r[0]: r for r in numbers_table(changed)}
    assert rows["mean T0-D0 angle, instantaneous, wide silo pushing"][3] == "agrees"
    inst.update(low=None, high=None)
    rows = {r[0]: r for r in numbers_table(changed)}
    assert "no interval" in rows["mean T0-D0 angle, instantaneous, wide silo pushing"][2]


def test_report_html_is_self_contained(reproduction):
    out, _, figures = reproduction
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figures)
    assert not re.search(r"(src|href)=\"(?!data:)", html), "no external resource"
    md = (out / "report.md").read_text()
    assert all(f"(figures/{name})" in md for name in figures)
    assert "| quantity | study | granel (95 % interval) | verdict | measured on |" in md


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


#: run first in the page: record console errors and uncaught errors
_PROBE_HEAD = """<script>window.__errors=[];const e=console.error;console.error=function(...a){__errors.push(a.join(' '));
e.apply(console,a)};window.addEventListener('error',ev=>__errors.push('error: '+(ev.message||ev.target.src||'?')),true);
</script>"""
#: run after load: every image decoded, the result written into the page for --dump-dom
_PROBE_TAIL = """<script>window.addEventListener('load',()=>{const imgs=[...document.images];
const r={images:imgs.length,loaded:imgs.filter(i=>i.complete&&i.naturalWidth>0).length,
widths:imgs.map(i=>i.naturalWidth),errors:__errors,tables:document.querySelectorAll('table').length,
title:document.title,height:document.body.scrollHeight};
const p=document.createElement('pre');p.id='probe';p.textContent=JSON.stringify(r);document.body.appendChild(p);});
</script>"""


@pytest.mark.browser
def test_report_html_renders_in_a_real_browser(reproduction, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium here (.ci/run installs Debian's chromium: apt-get install -y chromium)")
    out, _, figures = reproduction
    html = (out / "report.html").read_text()
    assert "<script" not in html
    probed = tmp_path / "probed.html"  # the report itself has no script; a copy carries the probe
    probed.write_text(html.replace("<head>", "<head>" + _PROBE_HEAD, 1).replace("</body>", _PROBE_TAIL + "</body>", 1))
    result = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
                             "--virtual-time-budget=20000", "--dump-dom", probed.as_uri()],
                            capture_output=True, text=True, timeout=120)
    match = re.search(r'<pre id="probe">(.*?)</pre>', result.stdout, re.S)
    assert match, f"the page did not finish loading: {result.stderr[-2000:]}"
    import html as html_module

    probe = json.loads(html_module.unescape(match.group(1)))
    assert probe["images"] == len(figures) and probe["loaded"] == len(figures), probe
    assert min(probe["widths"]) > 300
    assert probe["errors"] == [], probe["errors"]
    assert "CONSOLE" not in result.stderr or "Uncaught" not in result.stderr
    assert probe["tables"] >= 3 and probe["title"].startswith("granel: reproduction")
    shot = tmp_path / "report.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                    "--window-size=1280,2400", (out / "report.html").as_uri()], capture_output=True, timeout=120)
    assert shot.is_file() and shot.stat().st_size > 20_000  # it rendered something
