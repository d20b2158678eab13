"""Every figure of a reproduction, drawn from its stored products and ``numbers.json``
(:func:`draw_figures`; ``granel figures DIR`` redraws them). What each figure draws is in
:mod:`granel.study.figure_data`; the plots themselves are in :mod:`granel.study.figures` and
:mod:`granel.study.maps`."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .figure_data import FIGURES, Products
from .numbers import Numbers
from .plans import Plan
from .products import FlowData

__all__ = ["draw_figures"]


def draw_figures(flows: dict[str, FlowData], numbers: Numbers, folder: Path, plan: Plan,
                 progress: bool = False) -> list[str]:
    """Every figure of the report (:data:`granel.study.figure_data.FIGURES`), from opened stage products
    and the analysis' numbers; the names of the files written, in order."""
    folder = Path(folder)
    products = Products(flows, numbers, plan)
    made: list[str] = []
    for figure in FIGURES:
        for drawing in figure.drawings(products):
            t0 = time.perf_counter()
            drawing.draw(folder / drawing.name)
            made.append(drawing.name)
            if progress:
                print(f"      drew {drawing.name} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
    return made
