"""The pieces every verdict is made of: numbers and intervals as text, whether the study's value lies
inside granel's interval, and the reasons a verdict gives, each a measurement of the same report
(the wall test, the size series) or "not tested" with its hypothesis."""

from __future__ import annotations

import math
from dataclasses import is_dataclass

from .readings import FAVOURED, READINGS
from .numbers import Numbers
from .published import STUDY


def fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.3e}"


def interval_text(e: dict | None, digits=3) -> str:
    if not e or e.get("value") is None:
        return "n/a"
    if e.get("low") is None or e.get("high") is None:
        return f"{fmt(e['value'], digits)} (no interval: too few independent samples)"
    n = e.get("n_independent")
    return f"{fmt(e['value'], digits)} [{fmt(e['low'], digits)}, {fmt(e['high'], digits)}]" + \
        (f" (~{n:.0f} indep.)" if n is not None else "")


def short_text(e: dict | None, digits=3) -> str:
    """value [low, high], or value (no interval)."""
    if not e or e.get("value") is None:
        return "n/a"
    if e.get("low") is None or e.get("high") is None:
        return f"{fmt(e['value'], digits)} (no interval)"
    return f"{fmt(e['value'], digits)} [{fmt(e['low'], digits)}, {fmt(e['high'], digits)}]"


#: mu's 95 % and 5 % quantiles this far apart (or closer) decide incipient yield (fails, holds)
YIELD_SPREAD = 0.1


def incipient_yield_fails(q05: dict, q95: dict) -> bool | None:
    """Incipient yield's rule on mu's quantiles (estimate dicts): True (fails) when the 95 % quantile's
    interval lies :data:`YIELD_SPREAD` or more above the 5 % quantile's, False (holds) when both
    intervals lie within it, None (cannot tell) otherwise or without intervals."""
    if q05.get("high") is None or q95.get("low") is None:
        return None
    if q95["low"] - q05["high"] >= YIELD_SPREAD:
        return True
    if q95["high"] - q05["low"] < YIELD_SPREAD:
        return False
    return None


def study_value_inside(e: dict | None, value: float) -> bool | None:
    if not e or e.get("value") is None or e.get("low") is None or e.get("high") is None:
        return None
    return e["low"] <= value <= e["high"]


def field_of(record, name: str):
    """A field of a record: an attribute of a typed one (:mod:`granel.study.numbers`; else one of its
    ``more`` records), a key of a JSON one; None where it has none."""
    if isinstance(record, dict):
        return record.get(name)
    if not is_dataclass(record):
        return None
    value = getattr(record, name, None)
    return value if value is not None or not isinstance(getattr(record, "more", None), dict) else record.more.get(name)


def get_path(record, path):
    """record[path[0]][path[1]]... (attributes of typed records, keys of JSON ones), None where any step
    is missing."""
    for step in path:
        record = field_of(record, step)
        if record is None:
            return None
    return record


def verdict_text(agrees: bool | None, why: str = "", estimate: dict | None = None) -> str:
    """"agrees" when the study's value lies in granel's interval ("consistent, within a wide interval"
    when that interval is wider than the value itself), else "differs" and, after it, ``why``: the
    measurements and untested hypotheses that bear on the difference (:func:`reasons_text`)."""
    if agrees is None:
        return "cannot tell (no interval)"
    if not agrees:
        return f"differs. {why}" if why else "differs"
    if estimate and estimate.get("low") is not None and \
            estimate["high"] - estimate["low"] > abs(estimate["value"] or 0.0):
        n = estimate.get("n_independent")
        return (f"consistent, but only within a wide interval ({'~%.0f' % n if n else 'few'} independent samples): "
                "not a test")
    return "agrees"


# ------------------------------------------------------------------ explanations, measured or not


#: the hypothesis that a size series tests; until numbers.size_series exists, it is not tested
SIZE_NOT_TESTED = "container size: not tested (hypothesis: container size; the size series tests it)"


def not_tested(hypothesis: str) -> str:
    return f"{hypothesis}: not tested (hypothesis)"


def is_wide(e: dict | None) -> bool:
    """An interval wider than the value itself: consistent with nearly anything, so not a test."""
    return bool(e and e.get("low") is not None and e["high"] - e["low"] > abs(e["value"] or 0.0))


def half_width(e: dict | None) -> float | None:
    if not e or e.get("low") is None or e.get("high") is None:
        return None
    return 0.5 * (e["high"] - e["low"])


def compare_text(before: dict | None, after: dict | None, study: float) -> str:
    """Whether ``after`` lies closer to the study's value than ``before``, beyond ``before``'s interval:
    "agrees" (the study's value in after's interval), "toward", "away", "no change", or "cannot tell"."""
    if not before or not after or before.get("value") is None or after.get("value") is None:
        return "cannot tell"
    if study_value_inside(after, study):
        return "agrees"
    h = half_width(before)
    if h is None:
        return "cannot tell"
    gap_before, gap_after = abs(before["value"] - study), abs(after["value"] - study)
    if gap_after < gap_before - h:
        return "toward"
    if gap_after > gap_before + h:
        return "away"
    return "no change"


def away_rows(record: dict | None) -> dict:
    """{distance: row} of a flow's (or the pooled) wall test."""
    away = field_of(record, "away_from_walls") or {}
    return {row["distance"]: row for row in away.get("by_distance", [])}


def headline_distance(record: dict | None) -> float:
    return (field_of(record, "away_from_walls") or {}).get("headline", 5.0)


def walls_reason(record: dict | None, path, study: float, all_cells: dict | None = None) -> str:
    """What the wall test measured for the number at ``path`` (in the flow record and in each row of its
    ``away_from_walls``): the number at the headline distance against all cells, compared with the
    study's value. "refuted" where leaving the near-boundary elements out does not move it toward the
    study's value beyond the all-cells interval."""
    rows = away_rows(record)
    if not rows:
        return "walls and free surface: not tested (no wall test in these numbers)"
    d = headline_distance(record)
    all_cells = all_cells if all_cells is not None else get_path(record, path)
    at = get_path(rows.get(d), path)
    trend = "; ".join(f"{k:g}d: {short_text(get_path(r, path))}" for k, r in sorted(rows.items()) if k != d)
    if not at or at.get("value") is None:
        return (f"walls and free surface: cannot tell at this size (no element lies {d:g}d from every wall, the "
                f"base and the free surface{'; ' + trend if trend else ''})")
    said = {"agrees": f"agrees with {study:g}: the elements near the boundaries explain the difference",
            "toward": f"moves toward {study:g} beyond the all-cells interval: the boundaries explain part of it",
            "away": f"moves away from {study:g}: the walls explanation is refuted",
            "no change": "no change beyond the all-cells interval: the walls explanation is refuted",
            "cannot tell": "cannot tell whether it moved (no interval)"}[compare_text(all_cells, at, study)]
    return (f"walls and free surface: measured, {d:g}d from them {short_text(at)} against {short_text(all_cells)} for all "
            f"elements ({trend}), {said} (the wall column; figure 13_walls.png)")


def size_reason(numbers: Numbers, key: str | None, path, study: float) -> str:
    """What the size series measured for the number at ``path`` of flow ``key`` (of the pooled numbers
    where ``key`` is None) at each width of ``numbers.size_series``
    (:class:`granel.study.numbers.SeriesEntry`)."""
    series = numbers.size_series
    if not series:
        return SIZE_NOT_TESTED
    points = []
    for entry in series:
        record = entry.pooled if key is None else entry.flows.get(key)
        e = get_path(record, path)
        if e and e.get("value") is not None:
            points.append((float(entry.width), e))
    points.sort(key=lambda p: p[0])
    if len(points) < 2:
        return "container size: cannot tell (the size series has this number at fewer than two widths)"
    listed = "; ".join(f"{w:g}d: {short_text(e)}" for w, e in points)
    said = {"agrees": f"the widest agrees with {study:g}", "toward": f"toward {study:g} as the width grows",
            "away": f"away from {study:g} as the width grows: the size explanation is refuted",
            "no change": "no trend beyond the narrowest's interval: the size explanation is refuted",
            "cannot tell": "cannot tell (no interval)"}[compare_text(points[0][1], points[-1][1], study)]
    return f"container size: measured, {listed}: {said} (size series)"


def reasons_text(numbers: Numbers, key: str | None, path, study: float, untested=(), record=None,
             all_cells: dict | None = None) -> str:
    """The explanations of a difference: the wall test, the size series, then each untested hypothesis."""
    record = record if record is not None else (numbers.pooled if key is None else numbers.flows[key])
    parts = [walls_reason(record, path, study, all_cells), size_reason(numbers, key, path, study)]
    parts += [not_tested(h) for h in untested]
    return "Why: " + ". ".join(parts) + "."


# ------------------------------------------------------------------ coaxiality readings

#: readings of the coaxiality angle, in the table's order, and the one favoured (granel.study.analysis)


def favoured_reading(numbers: Numbers) -> dict:
    return {**FAVOURED, **(numbers.favoured_reading or {})}


def describe_reading(name: str) -> str:
    window, averaged, windows, plane = READINGS[name]
    where = plane.label  # a CoaxialityPlane
    if window == 1:
        return f"instantaneous, {where}"
    what = "tensors averaged, then the angle" if averaged == "tensors" else "snapshots' angles averaged"
    return f"{window}-snapshot window ({what}; {windows} windows), {where}"


def is_favoured(name: str, numbers: Numbers) -> bool:
    window, averaged, windows, plane = READINGS[name]
    fav = favoured_reading(numbers)
    return plane == fav["plane"] and (window == 1 or (averaged == fav["averaged"] and windows == fav["windows"]))


def readings_of(co: dict) -> dict:
    """The coaxiality readings of a flow's record; numbers of an earlier granel (no ``readings``) give
    the readings they held."""
    if co.get("readings"):
        return co["readings"]
    old = {"instantaneous_3d": co.get("instantaneous"), "instantaneous_xz": co.get("instantaneous_xz"),
           "window20_tensors_overlapping_3d": co.get("window20"),
           "window20_tensors_overlapping_xz": co.get("window20_xz")}
    return {k: {"estimate": v} for k, v in old.items() if v}


def study_coaxiality(name: str) -> float:
    return STUDY["coaxiality_instantaneous" if READINGS[name][0] == 1 else "coaxiality_window20"].value


def thresholds_text(co: dict, name: str) -> str:
    """Where the verdict of a reading holds across the |D0| thresholds (numbers' threshold_verdicts)."""
    v = (co.get("threshold_verdicts") or {}).get(name)
    if not v:
        return ""
    said = []
    for group, text in (("inside", "the study's value inside granel's interval"),
                        ("below", "granel's angle above the study's"),
                        ("above", "granel's angle below the study's"), ("no_interval", "no interval")):
        if v[group]:
            said.append(f"{text} for |D0| > {', '.join(f'{t:g}' for t in v[group])}/tau")
    return "thresholds: measured, " + "; ".join(said)


def away_cell(record: dict | None, path, digits=3) -> str:
    """The wall column: the number at the headline distance, then at the others."""
    rows = away_rows(record)
    if not rows:
        return "-"
    d = headline_distance(record)
    head = f"{d:g}d: {short_text(get_path(rows.get(d), path), digits)}"
    rest = "; ".join(f"{k:g}d: {short_text(get_path(r, path), digits)}" for k, r in sorted(rows.items()) if k != d)
    return head + (f" ({rest})" if rest else "")


def n_away(record: dict | None, what: str) -> str:
    rows = away_rows(record)
    if not rows:
        return ""
    d = headline_distance(record)
    row = rows.get(d) or {}
    return f"; {d:g}d from the boundaries: {row.get(what, 0)} {'cell' if 'cell' in what else 'box'}-frames"
