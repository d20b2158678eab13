"""The study's numbers table (:func:`numbers_table`: every row group of :data:`granel.study.table.TABLE`,
those of :mod:`granel.study.study_table` and :mod:`granel.study.fluidity_table`) and its verdicts at a
glance (:func:`verdicts_at_a_glance`: each postulate the study tests, holds / fails / cannot tell)."""

from __future__ import annotations

from .numbers import Numbers
from .collapse_test import shared_line_verdict
from .dilation import sampling_text
from .published import STUDY
from .reasons import (describe_reading, favoured_reading, fmt, get_path, incipient_yield_fails, is_wide, readings_of,
                      short_text, study_coaxiality, study_value_inside)
from . import study_table  # the study's rows register first: TABLE is in the order printed
from . import claims_table
from . import fluidity_table
from .table import TABLE

__all__ = ["numbers_table", "verdicts_at_a_glance", "ROW_MODULES"]

#: the modules whose row groups the numbers table prints: each registers them into :data:`TABLE` when imported
ROW_MODULES = (study_table, claims_table, fluidity_table)


def numbers_table(numbers: Numbers, section: str = "study") -> list[list[str]]:
    """Rows of quantity | study | granel (95 % interval) | granel away from the boundaries | verdict |
    measured on: every group of :data:`TABLE` in ``section``, each flow's first."""
    numbers = Numbers.of(numbers)
    groups = [g for g in TABLE if g.section == section]
    rows = []
    for key, f in numbers.flows.items():
        steady = f.steady
        where = (f"{f.label}, steady t = {steady.t_start:.1f}-{steady.t_stop:.1f} tau "
                 f"({steady.n_frames} frames)") if steady else f"{f.label}: no steady window"
        for group in groups:
            if group.per_flow:
                rows += group.make(numbers, key, f, where)
    for group in groups:
        if not group.per_flow:
            rows += group.make(numbers)
    return rows


# ------------------------------------------------------------------ verdicts at a glance


def _favoured_coaxiality(numbers: Numbers, co: dict) -> tuple[str, dict] | None:
    """The reading the glance uses for one flow: the favoured plane, the 20-snapshot window (tensors
    averaged, overlapping) where it has an interval, else the instantaneous angle in that plane."""
    readings = readings_of(co)
    fav = favoured_reading(numbers)
    windowed = f"window20_{fav['averaged']}_{fav['windows']}_{fav['plane']}"
    for name in (windowed, f"instantaneous_{fav['plane']}"):
        e = get_path(readings, (name, "estimate"))
        if e and e.get("value") is not None and e.get("low") is not None:
            return name, e
    e = get_path(readings, (f"instantaneous_{fav['plane']}", "estimate"))
    return (f"instantaneous_{fav['plane']}", e) if e else None


def _no_steady_flow(numbers: Numbers) -> str:
    """Why a stress test has no flow to decide on: no steady window, or no contact forces."""
    if any(f.more.get("stress_tests") for f in numbers.flows.values()):
        return "cannot tell: the run has no contact forces, and the stress tests need them"
    return "cannot tell at this size (no steady flow)"


def verdicts_at_a_glance(numbers: Numbers) -> list[list[str]]:
    """Rows of postulate | verdict | deciding number (95 % interval) | reading used | the study: each
    postulate the study tests, holds / fails / cannot tell at this size."""
    numbers = Numbers.of(numbers)
    steady = [k for k in numbers.steady_flows if numbers.flows[k].mu_inside]
    return [_incipient_yield(numbers, steady), _coaxiality(numbers, steady), _phi_I0_collapse(numbers),
            _phi_I0_shared(numbers), _dilation(numbers), _element_size(numbers)]


def _incipient_yield(numbers: Numbers, steady: list[str]) -> list[str]:
    """Incipient yield: is mu constant inside the packing?"""
    flows = numbers.flows
    lo, hi = STUDY["mu_range"].value
    found, decided = [], []
    for k in steady:
        mu = flows[k].mu_inside
        q05, q95 = mu["q05"], mu["q95"]
        found.append(f"{flows[k].label}: 5 % {short_text(q05)}, 95 % {short_text(q95)}")
        decided.append(incipient_yield_fails(q05, q95))
    verdict = (_no_steady_flow(numbers) if not decided else
               "fails (mu is not constant), as in the study" if all(d is True for d in decided) else
               "cannot tell at this size (an interval too wide)" if any(d is None for d in decided) else
               "holds (mu's 5 % and 95 % lie within 0.1 of each other)" if not any(decided) else
               "fails in some flows, holds in others")
    averaged = []  # the reading on 20-snapshot averages of mu (tensors first): does the verdict change?
    for k in steady:
        w = (flows[k].more.get("claims") or {}).get("mu_window20")
        if w and w["q05"].get("value") is not None:
            said = {True: "fails", False: "holds", None: "cannot tell"}[incipient_yield_fails(w["q05"], w["q95"])]
            averaged.append(f"{flows[k].label}: {said}")
            found.append(f"{flows[k].label}, 20-snapshot mu: 5 % {short_text(w['q05'])}, 95 % {short_text(w['q95'])}")
    if steady:
        verdict += (" (instantaneous mu; on 20-snapshot averages: " + "; ".join(averaged) + ")" if averaged else
                    " (instantaneous mu; no flow's steady window holds two 20-snapshot windows)")
    return ["incipient yield (is mu constant inside the packing?)", verdict, "; ".join(found) or "n/a",
            "2.5d cells with phi > 0.5, steady flow; fails when the 95 % quantile's interval lies 0.1 or more "
            "above the 5 % quantile's, holds when both intervals lie within 0.1",
            f"fails: mu spans about {lo:g} to {hi:g}"]


def _coaxiality_decision(e: dict | None, study: float) -> bool | None:
    """Whether a coaxiality estimate holds (its interval reaches down to the study's value), fails, or
    cannot tell (None: no interval, or one wider than the value)."""
    if not e or e.get("value") is None or e.get("low") is None or (e["low"] <= study and is_wide(e)):
        return None
    return e["low"] <= study


def _coaxiality(numbers: Numbers, steady: list[str]) -> list[str]:
    """Coaxiality of T0 and D0, in the favoured reading; beside it, the same window in every other
    reading of the axes, and how the verdict changes across them."""
    from .readings import READINGS, CoaxialityPlane, reading_name

    flows = numbers.flows
    found, decided, used, across = [], [], set(), {}
    for k in steady:
        co = flows[k].coaxiality
        picked = _favoured_coaxiality(numbers, co) if co else None
        if not picked:
            continue
        name, e = picked
        study = study_coaxiality(name)
        used.add(describe_reading(name))
        window, averaged, windows, plane = READINGS[name]
        others = []
        for other in CoaxialityPlane.of(plane).others:
            other_name = reading_name(window, other, averaged or "tensors", windows or "overlapping")
            other_e = get_path(readings_of(co), (other_name, "estimate"))
            if other_e:
                others.append(f"{other.short} {short_text(other_e)}")
                d = _coaxiality_decision(other_e, study)
                across.setdefault(other.short, []).append("cannot tell" if d is None else "holds" if d else "fails")
        found.append(f"{flows[k].label}: {short_text(e)} deg (study {study:g}; other readings: "
                     f"{'; '.join(others) or 'n/a'})")
        decided.append((flows[k].label, _coaxiality_decision(e, study)))
    outcomes = [d for _, d in decided]
    verdict = (_no_steady_flow(numbers) if not steady else
               "cannot tell at this size (no interval, or one wider than the value)" if not decided or
               all(d is None for d in outcomes) else
               "holds, as in the study (the mean angle is no larger than the study's)" if all(outcomes) else
               "fails in every flow (the mean angle is larger than the study's)" if not any(outcomes) and
               None not in outcomes else
               "; ".join(f"{label}: {'cannot tell (interval too wide)' if d is None else 'holds' if d else 'fails'}"
                         for label, d in decided))
    if across and steady:
        verdict += (" (favoured reading; in the others, flow by flow: "
                    + "; ".join(f"{short}: {', '.join(v)}" for short, v in across.items()) + ")")
    return ["coaxiality of T0 and D0", verdict, "; ".join(found) or "n/a",
            f"{' / '.join(sorted(used)) or 'n/a'}; 5d boxes, |D0| > {numbers.threshold:g}/tau; holds when "
            "granel's interval reaches down to the study's value",
            f"holds approximately: {STUDY['coaxiality_instantaneous'].value:g} deg instantaneous, "
            f"{STUDY['coaxiality_window20'].value:g} deg with a 20-snapshot window"]


def _phi_I0_collapse(numbers: Numbers) -> list[str]:
    """The phi-|I0| collapse onto the study's line, all flows pooled."""
    pooled = numbers.pooled
    intercept, printed = STUDY["phi_I0_intercept"].value, STUDY["phi_I0_slope"].value
    if not pooled:
        return ["phi-|I0| collapse onto the study's line", _no_steady_flow(numbers), "n/a",
                "-", f"a line through phi = {intercept:g}"]
    fit = pooled["phi_I0"]["frobenius"]
    a, b = fit["intercept"], fit["slope"]
    # the reading the slope is closer to; where it is not negative, the first reading (the nearer to 0)
    target = -1.0 / printed if fit["reading"].startswith("|I0|") else -printed
    checks = [study_value_inside(a, intercept), study_value_inside(b, target)]
    checks = [None if c and is_wide(e) else c for c, e in zip(checks, (a, b))]  # a wide interval is no test
    failed = [w for w, c in (("the intercept", checks[0]), ("the slope", checks[1])) if c is False]
    verdict = (f"fails: {' and '.join(failed)} {'differ' if len(failed) > 1 else 'differs'} from the study's line"
               if failed else
               "cannot tell at this size (no interval, or one wider than the value)" if None in checks else
               "holds: intercept and slope agree with the study's line")
    test = pooled.get("phi_I0_collapse") or {}
    others = [(f"intercept fixed at {test['fixed_intercept']['phi0']:g}", test["fixed_intercept"]["slope"])] \
        if test.get("fixed_intercept") else []
    others += [(f"|I0| > {c}", v["slope"]) for c, v in (test.get("cutoffs") or {}).items() if c != "0"]
    if test.get("binned"):
        others.append((f"{test['binned']['bins']} bins", test["binned"]["slope"]))
    if others:
        inside = {True: " (inside)", False: " (outside)", None: ""}  # None: short_text says "no interval"
        said = [f"{w} {short_text(e)}{inside[study_value_inside(e, target)]}" for w, e in others]
        verdict += (f" (pooled fit, every cell; the study's slope {target:.3g} in the other readings of the fit: "
                    + "; ".join(said) + ")")
    return ["phi-|I0| collapse onto the study's line", verdict,
            f"intercept {short_text(a)} (study {intercept:g}); slope {short_text(b)} (reading's {target:.3g}); "
            f"gamma_dot: slope {short_text(pooled['phi_I0']['gamma_dot']['slope'])}",
            f"phi = a + b |I0|, |D0| Frobenius, all flows pooled; closer to the reading {fit['reading']}; "
            "whether each flow falls on the same line: the next row",
            f"collapses onto a line through phi = {intercept:g}, slope {printed:g} (as printed)"]


def _phi_I0_shared(numbers: Numbers) -> list[str]:
    """Do the flows fall on one phi-|I0| line (granel.study.collapse_test)?"""
    test = (numbers.pooled or {}).get("phi_I0_collapse")
    claim, study = "the flows fall on one phi-|I0| line", "the three flows collapse onto one line"
    if not test or len(test["per_flow"]) < 2:
        why = _no_steady_flow(numbers) if not numbers.pooled else "cannot tell: fewer than two steady flows"
        return [claim, why, "n/a", "-", study]
    label = {k: numbers.flows[k].label if k in numbers.flows else k for k in test["per_flow"]}
    verdict, _ = shared_line_verdict(test, label.get)
    slopes = "; ".join(f"{label[k]} {short_text(v['slope'])}" for k, v in test["per_flow"].items())
    return [claim, verdict, f"slopes {slopes}",
            f"one line per flow, |D0| Frobenius; pairwise differences of slope and of phi at |I0| = "
            f"{test['reference_I0']:.3g} (the pooled median), Bonferroni over {2 * len(test['pairs'])} comparisons",
            study]


def _what_would_hold(inside: list[str], family: dict) -> str:
    """The readings that hold the study's value, said by what they share (each part of the reading that
    is not free among them)."""
    from .dilation import DROPS, ESTIMATORS, REFERENCES, SMOOTHINGS

    parts = []
    keys = set(inside)
    for name, values, make in (("mu smoothed over", SMOOTHINGS, lambda v: f"mu{v}_"),
                               ("a fall of", DROPS, lambda v: f"_drop{v:g}_"),
                               ("from", REFERENCES, lambda v: f"_{v}_"), ("estimator", ESTIMATORS, lambda v: f"_{v}")):
        held = [v for v in values if any(make(v) in k + "_" for k in keys)]
        if len(held) < len(values):
            said = ["raw" if name == "mu smoothed over" and v == 1 else f"{v}" for v in held]
            parts.append(("mu " if name == "mu smoothed over" and said == ["raw"] else f"{name} ")
                         + " or ".join(said))
    return "; ".join(parts) or "any reading"


def _dilation(numbers: Numbers) -> list[str]:
    """Lagrangian elements dilate at a critical mu: the headline reading, and how the verdict changes
    across the family of readings (:mod:`granel.study.dilation`)."""
    lagr = numbers.lagrangian or {}
    lag = lagr.get("dilation_mu")
    fam = lagr.get("dilation_readings")
    ref = STUDY["dilation_mu"].value
    unresolved = sampling_text(lagr)
    if unresolved:
        verdict = f"cannot tell: {unresolved}"
    elif not lag:
        verdict = "cannot tell at this size (fewer than two failing tracers)"
    else:
        verdict = ("holds: the study's value lies in the interval" if lag["low"] <= ref <= lag["high"]
                   else "fails: the interval excludes the study's value")
        if fam:
            inside = fam["spread"]["all"]["reference_inside"]
            n = fam["spread"]["all"]["with_failures"]
            verdict += (f" (headline reading; across {n} readings with failing tracers {ref:g} lies in {len(inside)}"
                        + (f": it would hold with {_what_would_hold(inside, fam)})" if 0 < len(inside) < n else ")"))
    return ["Lagrangian elements dilate at a critical mu", verdict,
            "n/a" if not lag else f"median dilation mu {fmt(lag['value'])} [{fmt(lag['low'])}, {fmt(lag['high'])}] "
            f"({lag['n']} failing tracers)",
            "headline reading: tracers on a 5d lattice; failing: phi 0.01 below its start; the largest 3-snapshot "
            "mean mu before that; interval over tracers, which are not independent",
            f"failing elements reach mu of about {ref:g} before they dilate"]


def _element_size(numbers: Numbers) -> list[str]:
    """A granular element of 3-5 d: where phi scatters least in the element-size study."""
    sizes = numbers.element_size
    spreads = [(r["phi"]["std"], r["size"]) for r in (sizes or {}).get("sizes", []) if r["phi"]["std"] is not None]
    if not spreads:
        return ["a granular element of 3-5 d", "cannot tell (no size study)", "n/a", "-", "3-5 d (claimed)"]
    best, at = min(spreads)
    return ["a granular element of 3-5 d", "cannot tell at this size (no interval on the size study)",
            f"phi scatters least at {at:g} d (sd {best:.3f})", "cells s x 8 x s d, a few steady frames",
            "3-5 d (claimed)"]
