"""Every figure of a reproduction, drawn from its stored products and ``numbers.json``
(:func:`draw_figures`; ``granel figures DIR`` redraws them). What each figure draws is in
:mod:`granel.study.figure_data`, which selects it from the analysis stage's figure products
(:mod:`granel.study.figure_products`); the plots themselves are in :mod:`granel.study.figures` and
:mod:`granel.study.maps`. A figure with nothing to draw (:class:`~granel.study.maps.NothingToDraw`: a
packing too shallow for a filled 5d box, a packing at rest) is left out and recorded, with the reason,
in ``missing.json``, which the report cites; the other figures are drawn."""

from __future__ import annotations

import json
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

from .figure_data import FIGURES, Products
from .maps import NothingToDraw, plain_text
from .numbers import Numbers
from .plans import Plan
from .products import FlowData

__all__ = ["draw_figures", "plain_text", "missing_figures", "MISSING"]

#: the figures stage's record of the figures it did not draw: file name -> why
MISSING = "missing.json"


def draw_figures(flows: dict[str, FlowData], numbers: Numbers, folder: Path, plan: Plan,
                 progress: bool = False, products=None) -> list[str]:
    """Every figure of the report (:data:`granel.study.figure_data.FIGURES`), from opened stage products
    (the runs, whose frames some figures draw), the analysis' numbers and its figure products
    (``products``: the analysis stage, a :class:`~granel.study.stages.StageResult` or its folder); the
    names of the files written, in order (:data:`MISSING` last, where a figure had nothing to draw). The
    flows' labels reach the figures as plain text (:func:`plain_text`).

    Without ``products`` the figure data are computed from the opened flows (a caller of the library);
    an analysis stage made by a granel before its figure products (an old folder) gets them computed the
    same way, with a warning: the numbers are those stored, and the figures are those it would draw."""
    from .figure_products import read_figure_products

    folder = Path(folder)
    flows = {key: replace(flow, label=plain_text(flow.label)) for key, flow in flows.items()}
    data = None
    if products is not None:
        data = read_figure_products(products, list(flows))
        if data is None:
            warnings.warn(f"{Path(getattr(products, 'folder', products))} holds no figure products (an analysis "
                          "by an earlier granel): computing what the figures draw from the stored measurements now; "
                          "run the study or the reproduction again to store them", stacklevel=2)
    products = Products(flows, numbers, plan, data)
    made: list[str] = []
    missing: dict[str, str] = {}
    for figure in FIGURES:
        drawings = figure.drawings(products)
        while True:
            try:
                drawing = next(drawings)
            except StopIteration:
                break
            except NothingToDraw as exc:  # the figure's data, not one file: its first file stands for it
                missing.setdefault(next(iter(figure.captions)), _unescaped(exc.reason))
                break
            t0 = time.perf_counter()
            try:
                drawing.draw(folder / drawing.name)
            except NothingToDraw as exc:
                missing[drawing.name] = _unescaped(exc.reason)
                if progress:
                    print(f"      not drawn: {drawing.name} ({missing[drawing.name]})", file=sys.stderr, flush=True)
                continue
            made.append(drawing.name)
            if progress:
                print(f"      drew {drawing.name} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
    if missing:
        (folder / MISSING).write_text(json.dumps(missing, indent=1))
        made.append(MISSING)
    return made


def _unescaped(text: str) -> str:
    """A reason for the report, where names are spelled as they are (:func:`plain_text` undone)."""
    return text.replace("\\$", "$")


def missing_figures(folder: Path, products) -> dict[str, str]:
    """The figures a figures stage did not draw, and why (its :data:`MISSING` record; none where it has
    none or the record cannot be read)."""
    if MISSING not in products:
        return {}
    try:
        record = json.loads((Path(folder) / MISSING).read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in record.items()} if isinstance(record, dict) else {}
