"""The numbers table's frame: its columns (:data:`HEADER`) and the registry of its row groups
(:data:`TABLE`, :func:`table_rows`). The groups are in :mod:`granel.study.study_table` (the study's
numbers) and :mod:`granel.study.fluidity_table` (beyond the study);
:func:`granel.study.verdicts.numbers_table` prints them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .published import Published, publish

__all__ = ["HEADER", "TABLE", "TableRows", "table_rows"]

HEADER = ["quantity", "study", "granel (95 % interval)", "granel without the elements near walls, base and free "
          "surface", "verdict", "measured on"]


@dataclass(frozen=True)
class TableRows:
    """One group of rows of the numbers table: ``make(numbers, key, flow, where)`` for each flow
    (``per_flow``), or ``make(numbers)`` once after every flow's rows; each returns a list of rows."""

    make: Callable[..., list[list[str]]]
    per_flow: bool
    section: str = "study"  #: the table it belongs to: the study's numbers, or a section beyond the study


#: the numbers table, group by group, in the order it is printed (:func:`table_rows` adds a group)
TABLE: list[TableRows] = []


def table_rows(per_flow: bool, published: dict[str, Published] | None = None, section: str = "study"):
    """Register a function that makes rows of the numbers table (:class:`TableRows`); the study's values
    it compares with, where no figure draws them, can come with it (``published``: key -> value, added to
    :data:`granel.study.published.STUDY`, and so to ``numbers.json``'s ``study``). ``section``: the
    table the rows go to (``study``, the study's numbers; ``fluidity``, beyond the study)."""
    def register(make):
        for key, value in (published or {}).items():
            publish(key, value)
        TABLE.append(TableRows(make, per_flow, section))
        return make
    return register
