"""The reproduction's report: verdicts at a glance, the numbers table (study against granel), which
reading of the study's open definitions the evidence favours, the figures, the stage times.

:func:`report_blocks` turns ``numbers.json`` (:func:`granel.study.analysis.analyse`) into a list of blocks
(headings, paragraphs, tables, figures); :func:`write_markdown` and :func:`write_html` render them,
the HTML self-contained (figures embedded as data URIs, no script, no external resource).

Every row of the table says whether granel agrees with the study. A verdict that says why granel
differs points to a measurement in the same report (the numbers without the elements near walls, the
base and the free surface; the |D0| thresholds at which the verdict holds; a size series, once
``numbers["size_series"]`` holds one); where there is none it says "not tested" and names the
hypothesis. Nothing is hidden and nothing is asserted.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .readings import FAVOURED, READINGS
from .plans import FLOW_BY_KEY
from .published import JOP_FORTERRE_POULIQUEN_2006, STUDY

__all__ = ["report_blocks", "numbers_table", "verdicts_at_a_glance", "write_markdown", "write_html"]

FIGURES = {
    "01_element.png": "One granular element: the particles whose centres lie in a 2.5d x 8d x 2.5d cell above the slit "
                      "(study fig. 1).",
    "02_maps_cells.png": "mu, phi and |D0| on 2.5d cells at the times shown (study figs. 2 and 3).",
    "03_maps_particles.png": "The same fields, each particle coloured by the value of its cell, as the study draws them.",
    "04_principal_tall-drain.png": "Principal directions on 5d boxes in the favoured reading (the x-z plane: the major "
                                   "and minor axes of the tensors' x-z blocks), tall silo drainage: before the flow, "
                                   "during it, after the arrest; and the contact-force network above the slit (study "
                                   "fig. 4, S1-S4).",
    "04_principal_wide-drain.png": "Principal directions on 5d boxes in the favoured reading, wide silo drainage "
                                   "(study fig. S2, S4).",
    "04_principal_push.png": "Principal directions on 5d boxes in the favoured reading, pushing (study fig. S3, S4); "
                             "force network above the pusher's edge.",
    "05_phi_I0.png": "phi against |I0| (Frobenius |D0|) for the cells inside the packing during steady flow, with the fit "
                     "(study fig. 5).",
    "05_phi_I0_gamma.png": "phi against |I0| computed with gamma_dot = sqrt(2 D0:D0) instead of |D0|.",
    "06_lagrangian.png": "Lagrangian elements: paths in (phi, mu), and phi against the Hencky strain |E| (study fig. 6).",
    "07_coaxiality.png": "The T0-D0 principal-direction angle on 5d boxes in the favoured reading (the x-z plane), "
                         "instantaneous and with a 20-snapshot window, and its mean against the |D0| threshold with "
                         "95 % intervals and the study's values.",
    "08_coaxiality_windows.png": "The mean angle in the favoured reading against the window length, and the "
                                 "codirectionality of T0 and D0 as tensors.",
    "09_element_size.png": "Beyond the study: spread of mu, phi and the coaxiality angle, and the fraction of degenerate "
                           "cells, against the element size.",
    "10_lode.png": "Beyond the study: the Lode parameter of the stress, flowing against static cells.",
    "11_mu_I.png": "Beyond the study: mu against the inertial number I, the fitted mu(I) form, its residual, and where "
                   "it fails.",
    "13_walls.png": "The wall test: each headline number (mu's 5 %, median and 95 %; the coaxiality in each plane, "
                    "instantaneous and windowed; the phi-|I0| slope and intercept) against the distance from the "
                    "walls, the base and the free surface within which elements are left out (0: all), with 95 % "
                    "intervals and the study's values.",
    "12_steady.png": "The discharge (drains) and the mean speed (push) against time, with the detected steady window and "
                     "the arrest.",
    "14_size_series.png": "The size series: the tall drain's headline numbers against the container width, with "
                          "intervals; the study's values dotted and its 50d width dashed.",
}


def _f(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.3e}"


def _interval(e: dict | None, digits=3) -> str:
    if not e or e.get("value") is None:
        return "n/a"
    if e.get("low") is None or e.get("high") is None:
        return f"{_f(e['value'], digits)} (no interval: too few independent samples)"
    n = e.get("n_independent")
    return f"{_f(e['value'], digits)} [{_f(e['low'], digits)}, {_f(e['high'], digits)}]" + \
        (f" (~{n:.0f} indep.)" if n is not None else "")


def _short(e: dict | None, digits=3) -> str:
    """value [low, high], or value (no interval)."""
    if not e or e.get("value") is None:
        return "n/a"
    if e.get("low") is None or e.get("high") is None:
        return f"{_f(e['value'], digits)} (no interval)"
    return f"{_f(e['value'], digits)} [{_f(e['low'], digits)}, {_f(e['high'], digits)}]"


def _inside(e: dict | None, value: float) -> bool | None:
    if not e or e.get("value") is None or e.get("low") is None or e.get("high") is None:
        return None
    return e["low"] <= value <= e["high"]


def _get(record, path):
    """record[path[0]][path[1]]..., None where any step is missing."""
    for step in path:
        if not isinstance(record, dict) or record.get(step) is None:
            return None
        record = record[step]
    return record


def _verdict(agrees: bool | None, why: str = "", estimate: dict | None = None) -> str:
    """"agrees" when the study's value lies in granel's interval ("consistent, within a wide interval"
    when that interval is wider than the value itself), else "differs" and, after it, ``why``: the
    measurements and untested hypotheses that bear on the difference (:func:`_reasons`)."""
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

#: the hypothesis that a size series tests; until numbers["size_series"] exists, it is not tested
SIZE_NOT_TESTED = "container size: not tested (hypothesis: container size; the size series tests it)"


def _not_tested(hypothesis: str) -> str:
    return f"{hypothesis}: not tested (hypothesis)"


def _wide(e: dict | None) -> bool:
    """An interval wider than the value itself: consistent with nearly anything, so not a test."""
    return bool(e and e.get("low") is not None and e["high"] - e["low"] > abs(e["value"] or 0.0))


def _half_width(e: dict | None) -> float | None:
    if not e or e.get("low") is None or e.get("high") is None:
        return None
    return 0.5 * (e["high"] - e["low"])


def _compare(before: dict | None, after: dict | None, study: float) -> str:
    """Whether ``after`` lies closer to the study's value than ``before``, beyond ``before``'s interval:
    "agrees" (the study's value in after's interval), "toward", "away", "no change", or "cannot tell"."""
    if not before or not after or before.get("value") is None or after.get("value") is None:
        return "cannot tell"
    if _inside(after, study):
        return "agrees"
    h = _half_width(before)
    if h is None:
        return "cannot tell"
    gap_before, gap_after = abs(before["value"] - study), abs(after["value"] - study)
    if gap_after < gap_before - h:
        return "toward"
    if gap_after > gap_before + h:
        return "away"
    return "no change"


def _away_rows(record: dict | None) -> dict:
    """{distance: row} of a flow's (or the pooled) wall test."""
    away = (record or {}).get("away_from_walls") or {}
    return {row["distance"]: row for row in away.get("by_distance", [])}


def _headline_distance(record: dict | None) -> float:
    return ((record or {}).get("away_from_walls") or {}).get("headline", 5.0)


def _walls_reason(record: dict | None, path, study: float, all_cells: dict | None = None) -> str:
    """What the wall test measured for the number at ``path`` (in the flow record and in each row of its
    ``away_from_walls``): the number at the headline distance against all cells, compared with the
    study's value. "refuted" where leaving the near-boundary elements out does not move it toward the
    study's value beyond the all-cells interval."""
    rows = _away_rows(record)
    if not rows:
        return "walls and free surface: not tested (no wall test in these numbers)"
    d = _headline_distance(record)
    all_cells = all_cells if all_cells is not None else _get(record, path)
    at = _get(rows.get(d), path)
    trend = "; ".join(f"{k:g}d: {_short(_get(r, path))}" for k, r in sorted(rows.items()) if k != d)
    if not at or at.get("value") is None:
        return (f"walls and free surface: cannot tell at this size (no element lies {d:g}d from every wall, the "
                f"base and the free surface{'; ' + trend if trend else ''})")
    said = {"agrees": f"agrees with {study:g}: the elements near the boundaries explain the difference",
            "toward": f"moves toward {study:g} beyond the all-cells interval: the boundaries explain part of it",
            "away": f"moves away from {study:g}: the walls explanation is refuted",
            "no change": "no change beyond the all-cells interval: the walls explanation is refuted",
            "cannot tell": "cannot tell whether it moved (no interval)"}[_compare(all_cells, at, study)]
    return (f"walls and free surface: measured, {d:g}d from them {_short(at)} against {_short(all_cells)} for all "
            f"elements ({trend}), {said} (the wall column; figure 13_walls.png)")


def _size_reason(numbers: dict, key: str | None, path, study: float) -> str:
    """What the size series measured for the number at ``path`` of flow ``key`` (of the pooled numbers
    where ``key`` is None): ``numbers["size_series"]`` is a list of {"width": w, "flows": {key: record}
    (, "pooled": record)}, each record shaped as numbers["flows"][key] (numbers["pooled"])."""
    series = numbers.get("size_series")
    if not series:
        return SIZE_NOT_TESTED
    points = []
    for entry in series:
        record = entry.get("pooled") if key is None else (entry.get("flows") or {}).get(key)
        e = _get(record, path)
        if e and e.get("value") is not None:
            points.append((float(entry["width"]), e))
    points.sort(key=lambda p: p[0])
    if len(points) < 2:
        return "container size: cannot tell (the size series has this number at fewer than two widths)"
    listed = "; ".join(f"{w:g}d: {_short(e)}" for w, e in points)
    said = {"agrees": f"the widest agrees with {study:g}", "toward": f"toward {study:g} as the width grows",
            "away": f"away from {study:g} as the width grows: the size explanation is refuted",
            "no change": "no trend beyond the narrowest's interval: the size explanation is refuted",
            "cannot tell": "cannot tell (no interval)"}[_compare(points[0][1], points[-1][1], study)]
    return f"container size: measured, {listed}: {said} (size series)"


def _reasons(numbers: dict, key: str | None, path, study: float, untested=(), record=None,
             all_cells: dict | None = None) -> str:
    """The explanations of a difference: the wall test, the size series, then each untested hypothesis."""
    record = record if record is not None else (numbers.get("pooled") if key is None else numbers["flows"][key])
    parts = [_walls_reason(record, path, study, all_cells), _size_reason(numbers, key, path, study)]
    parts += [_not_tested(h) for h in untested]
    return "Why: " + ". ".join(parts) + "."


# ------------------------------------------------------------------ coaxiality readings

#: readings of the coaxiality angle, in the table's order, and the one favoured (granel.study.analysis)
_READINGS, _FAVOURED = READINGS, FAVOURED


def _favoured(numbers: dict) -> dict:
    return {**_FAVOURED, **(numbers.get("favoured_reading") or {})}


def _describe(name: str) -> str:
    window, averaged, windows, plane = _READINGS[name]
    where = "3D" if plane == "3d" else "x-z plane"
    if window == 1:
        return f"instantaneous, {where}"
    what = "tensors averaged, then the angle" if averaged == "tensors" else "snapshots' angles averaged"
    return f"{window}-snapshot window ({what}; {windows} windows), {where}"


def _is_favoured(name: str, numbers: dict) -> bool:
    window, averaged, windows, plane = _READINGS[name]
    fav = _favoured(numbers)
    return plane == fav["plane"] and (window == 1 or (averaged == fav["averaged"] and windows == fav["windows"]))


def _readings_of(co: dict) -> dict:
    """The coaxiality readings of a flow's record; numbers of an earlier granel (no ``readings``) give
    the readings they held."""
    if co.get("readings"):
        return co["readings"]
    old = {"instantaneous_3d": co.get("instantaneous"), "instantaneous_xz": co.get("instantaneous_xz"),
           "window20_tensors_overlapping_3d": co.get("window20"),
           "window20_tensors_overlapping_xz": co.get("window20_xz")}
    return {k: {"estimate": v} for k, v in old.items() if v}


def _study_coaxiality(name: str) -> float:
    return STUDY["coaxiality_instantaneous" if _READINGS[name][0] == 1 else "coaxiality_window20"].value


def _thresholds_text(co: dict, name: str) -> str:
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


def _away_cell(record: dict | None, path, digits=3) -> str:
    """The wall column: the number at the headline distance, then at the others."""
    rows = _away_rows(record)
    if not rows:
        return "-"
    d = _headline_distance(record)
    head = f"{d:g}d: {_short(_get(rows.get(d), path), digits)}"
    rest = "; ".join(f"{k:g}d: {_short(_get(r, path), digits)}" for k, r in sorted(rows.items()) if k != d)
    return head + (f" ({rest})" if rest else "")


def _n_away(record: dict | None, what: str) -> str:
    rows = _away_rows(record)
    if not rows:
        return ""
    d = _headline_distance(record)
    row = rows.get(d) or {}
    return f"; {d:g}d from the boundaries: {row.get(what, 0)} {'cell' if 'cell' in what else 'box'}-frames"


HEADER = ["quantity", "study", "granel (95 % interval)", "granel without the elements near walls, base and free "
          "surface", "verdict", "measured on"]


def numbers_table(numbers: dict) -> list[list[str]]:
    """Rows of quantity | study | granel (95 % interval) | granel away from the boundaries | verdict |
    measured on."""
    rows = []
    thr = numbers["threshold"]
    for key, f in numbers["flows"].items():
        steady = f.get("steady")
        where = (f"{f['label']}, steady t = {steady['t_start']:.1f}-{steady['t_stop']:.1f} tau "
                 f"({steady['stop'] - steady['start']} frames)") if steady else f"{f['label']}: no steady window"
        if key not in FLOW_BY_KEY or FLOW_BY_KEY[key].packing_from is None:  # a packing of its own
            phi = f.get("bulk_phi")
            agrees = None if phi is None else abs(phi - STUDY["bulk_phi"].value) <= 0.005
            verdict = ("cannot tell (the packing has no bulk region to measure)" if agrees is None else
                       "agrees (within 0.005)" if agrees else
                       f"differs. Why: {_not_tested('the fill protocol')}. {SIZE_NOT_TESTED}.")
            rows.append([f"initial bulk phi, {f['label']}", _f(STUDY["bulk_phi"].value), _f(phi, 4), "-", verdict,
                         "the settled packing before the flow (one packing, no interval)"])
        mu = f.get("mu_inside")
        if mu:
            lo, hi = STUDY["mu_range"].value
            q05, q95 = mu["q05"]["value"], mu["q95"]["value"]
            if q05 is None or q95 is None:
                verdict = "cannot tell"
            else:
                spread = f"mu is not constant (5-95 % spread {q95 - q05:.2f}): incipient yield fails"
                shifted = [(name, q, ref) for name, q, ref in (("q05", mu["q05"], lo), ("q95", mu["q95"], hi))
                           if _inside(q, ref) is False and abs(q["value"] - ref) > 0.1]
                verdict = ("agrees: " if q95 - q05 >= 0.2 else "differs: ") + spread
                if shifted:
                    verdict += "; the range differs (" + ", ".join(
                        f"{'5 %' if n == 'q05' else '95 %'} {q['value']:.2f} vs {ref:g}" for n, q, ref in shifted) + \
                        "). " + " ".join(f"{'5 %' if n == 'q05' else '95 %'}: " + _reasons(numbers, key, ("mu_inside", n), ref)
                                         for n, _, ref in shifted)
            rows.append([f"mu inside the packing, {f['label']}: 5 %, median, 95 %", f"{lo:g} to {hi:g}",
                         f"{_interval(mu['q05'])}; {_interval(mu['median'])}; {_interval(mu['q95'])}",
                         "; ".join(f"{name}: {_away_cell(f, ('mu_inside', q))}" for name, q in
                                   (("5 %", "q05"), ("median", "median"), ("95 %", "q95"))),
                         verdict, f"2.5d cells with phi > 0.5, {where}{_n_away(f, 'n_cell_values')}"])
            rows.append([f"fraction of cells with mu within 0.05 of {STUDY['dilation_mu'].value:g}, {f['label']}",
                         "n/a (the study's failure mu)", _f(f.get("near_critical_fraction")), "-", "-",
                         f"2.5d cells with phi > 0.5, {where}"])
        co = f.get("coaxiality")
        if co:
            readings = _readings_of(co)
            for name in _READINGS:
                rec = readings.get(name)
                study = _study_coaxiality(name)
                fav = " (favoured reading)" if _is_favoured(name, numbers) else ""
                label = f"mean T0-D0 angle, {_describe(name)}{fav}, {f['label']}"
                if not rec:
                    rows.append([label, f"{study:g} deg", "n/a (steady window shorter than 20 frames)", "-", "-",
                                 f"5d boxes, {where}"])
                    continue
                e = rec["estimate"]
                path = ("coaxiality", "readings", name, "estimate")
                reasons = _reasons(numbers, key, path, study, untested=(
                    "least-squares gradient noise in 5d boxes",), all_cells=e)
                thresholds = _thresholds_text(co, name)
                verdict = _verdict(_inside(e, study), reasons[:-1] + (f". {thresholds}." if thresholds else "."), e)
                if not verdict.startswith("differs") and thresholds:
                    verdict += f" ({thresholds})"
                samples = rec.get("n_samples")
                rows.append([label, f"{study:g} deg", _interval(e) + " deg", _away_cell(f, path) + " deg", verdict,
                             f"5d boxes, |D0| > {thr:g}/tau, {where}"
                             + (f"; {samples} {'windows' if _READINGS[name][0] > 1 else 'frames'}, "
                                f"{rec.get('n_values')} box values" if samples is not None else "")
                             + _n_away(f, "n_box_values")])
            cd = co["codirectionality"]
            rows.append([f"codirectionality arccos(T0:D0/|T0||D0|), {f['label']}: mean, sd", "not given",
                         f"{_interval(cd['mean'])} deg; sd {_interval(cd['std'])} deg", "-", "-",
                         f"5d boxes, instantaneous, |D0| > {thr:g}/tau, {where}"])
    pooled = numbers.get("pooled")
    if pooled:
        flows = ", ".join(numbers["flows"][k]["label"] for k in numbers["steady_flows"])
        printed = STUDY["phi_I0_slope"].value
        intercept = STUDY["phi_I0_intercept"].value
        for norm, name in (("frobenius", "|D0| (Frobenius)"), ("gamma_dot", "gamma_dot")):
            fit = pooled["phi_I0"][norm]
            a, b = fit["intercept"], fit["slope"]
            path_a, path_b = ("phi_I0", norm, "intercept"), ("phi_I0", norm, "slope")
            rows.append([f"phi-|I0| fit with {name}: intercept", _f(intercept), _interval(a),
                         _away_cell(pooled, path_a),
                         _verdict(_inside(a, intercept), _reasons(numbers, None, path_a, intercept), a),
                         f"2.5d cells, phi > 0.5, steady windows of {flows} ({fit['n_cells']} cell-frames)"])
            target = -printed if fit["reading"].startswith("phi =") else -1.0 / printed
            rows.append([f"phi-|I0| fit with {name}: slope (phi = a + b |I0|)",
                         f"{-printed:g} (reading phi = {intercept:g} - {printed:g} |I0|) or {-1 / printed:.3g} "
                         f"(reading |I0| = {printed:g} ({intercept:g} - phi))",
                         _interval(b), _away_cell(pooled, path_b),
                         _slope_verdict(b, fit["reading"], _reasons(numbers, None, path_b, target)), "as above"])
            second = fit.get("second_reading")
            if second:
                rows.append([f"second reading fitted as written, {name}: |I0| = k (phi_0 - phi), k; phi_0",
                             f"{printed:g}; {intercept:g}", f"{_interval(second['k'])}; {_interval(second['phi_0'])}",
                             "-", _verdict(_inside(second["k"], printed), "The data do not follow this reading "
                                           "(a measurement: the regression as written).", second["k"]),
                             "|I0| regressed on phi, same cells"])
        mi = pooled["mu_I"]
        for k in ("mu_s", "mu_2", "I_0"):
            rows.append([f"mu(I) fit: {k}", f"{JOP_FORTERRE_POULIQUEN_2006[k].value:g} (glass beads, Jop et al. "
                         "2006; context only)", _interval(mi["parameters"][k]), "-", "-",
                         f"2.5d cells, phi > 0.5, steady windows of {flows}; rms residual {_f(mi['rms_residual'])}"])
        lode = pooled["lode"]
        rows.append(["Lode parameter b, median (flowing; static)", "not given (an open question)",
                     f"{_f(lode['flowing']['median'])}; {_f(lode['static']['median'])}", "-", "-",
                     f"2.5d cells, phi > 0.5, flowing |D0| > {thr:g}/tau ({lode['flowing']['n']}; "
                     f"{lode['static']['n']} cells)"])
    lag = numbers.get("lagrangian")
    if lag:
        d = lag["dilation_mu"]
        ref = STUDY["dilation_mu"].value
        why = ("Why: " + ". ".join([_not_tested("few tracers and a short flow"),
                                    "walls and free surface: not tested for tracers", SIZE_NOT_TESTED]) + ".")
        rows.append(["mu at which failing elements start to dilate", f"about {ref:g}",
                     "n/a" if not d else f"{_f(d['value'])} [{_f(d['low'])}, {_f(d['high'])}]", "-",
                     "-" if not d else ("agrees" if d["low"] <= ref <= d["high"] else f"differs. {why}"),
                     "tracers on a 5d lattice from t = 0, up to the arrest; failing: phi 0.01 below its start; "
                     f"largest 3-snapshot mean mu before that ({d['n'] if d else 0} tracers; interval: bootstrap over "
                     "tracers, which are not independent)"])
        rows.append(["spread of the phi-|E| collapse across flows (sd of binned mean phi)", "collapses sharply",
                     _f(lag["phi_E"]["mean_spread"]), "-", "-",
                     "tracers' phi binned in |E|, mean over bins with 2+ flows"])
    sizes = numbers.get("element_size")
    if sizes:
        good = [r["size"] for r in sizes["sizes"] if r["degenerate_fraction"] is not None and r["degenerate_fraction"] < 0.05]
        rows.append(["smallest element with under 5 % degenerate cells", "3-5 d (claimed)",
                     f"{good[0]:g} d" if good else "none", "-", "-",
                     f"cells s x 8 x s d, {len(sizes['flows'])} flows, a few steady frames each"])
        spreads = [(r["phi"]["std"], r["size"]) for r in sizes["sizes"] if r["phi"]["std"] is not None]
        if spreads:
            best, at = min(spreads)
            rows.append(["element size where phi scatters least (noise falls, gradients grow with size)",
                         "3-5 d (claimed)", f"{at:g} d (sd of phi {best:.3f}; no interval)", "-",
                         "agrees (no interval: not a test)" if 3.0 <= at <= 5.0 else
                         f"differs (no interval: not a test). Why: {_not_tested('few frames')}. {SIZE_NOT_TESTED}.",
                         "as above, cells inside the packing"])
    return rows


def _slope_verdict(b: dict, reading: str, why: str) -> str:
    if b.get("value") is None:
        return "cannot tell"
    printed = STUDY["phi_I0_slope"].value
    text = f"closer to the reading {reading}"
    target = -printed if reading.startswith("phi =") else (-1.0 / printed if reading.startswith("|I0|") else None)
    if target is None:
        return text
    inside = _inside(b, target)
    if inside is None:
        return text + " (no interval)"
    return text + ("; its slope agrees" if inside else
                   f"; but the interval excludes {target:.3g} (slope {b['value'] / target:.2g} times the "
                   f"reading's). {why}")


# ------------------------------------------------------------------ verdicts at a glance


def _favoured_coaxiality(numbers: dict, co: dict) -> tuple[str, dict] | None:
    """The reading the glance uses for one flow: the favoured plane, the 20-snapshot window (tensors
    averaged, overlapping) where it has an interval, else the instantaneous angle in that plane."""
    readings = _readings_of(co)
    fav = _favoured(numbers)
    windowed = f"window20_{fav['averaged']}_{fav['windows']}_{fav['plane']}"
    for name in (windowed, f"instantaneous_{fav['plane']}"):
        e = _get(readings, (name, "estimate"))
        if e and e.get("value") is not None and e.get("low") is not None:
            return name, e
    e = _get(readings, (f"instantaneous_{fav['plane']}", "estimate"))
    return (f"instantaneous_{fav['plane']}", e) if e else None


def verdicts_at_a_glance(numbers: dict) -> list[list[str]]:
    """Rows of postulate | verdict | deciding number (95 % interval) | reading used | the study: each
    postulate the study tests, holds / fails / cannot tell at this size."""
    rows = []
    flows = numbers["flows"]
    steady = [k for k in numbers.get("steady_flows", flows) if flows[k].get("mu_inside")]
    # incipient yield: mu constant inside the packing?
    lo, hi = STUDY["mu_range"].value
    found, decided = [], []
    for k in steady:
        mu = flows[k]["mu_inside"]
        q05, q95 = mu["q05"], mu["q95"]
        found.append(f"{flows[k]['label']}: 5 % {_short(q05)}, 95 % {_short(q95)}")
        if q05.get("high") is None or q95.get("low") is None:
            decided.append(None)
        elif q95["low"] - q05["high"] >= 0.1:
            decided.append(True)  # fails
        elif q95["high"] - q05["low"] < 0.1:
            decided.append(False)  # holds
        else:
            decided.append(None)
    verdict = ("cannot tell at this size (no steady flow)" if not decided else
               "fails (mu is not constant), as in the study" if all(d is True for d in decided) else
               "cannot tell at this size (an interval too wide)" if any(d is None for d in decided) else
               "holds (mu's 5 % and 95 % lie within 0.1 of each other)" if not any(decided) else
               "fails in some flows, holds in others")
    rows.append(["incipient yield (is mu constant inside the packing?)", verdict, "; ".join(found) or "n/a",
                 "2.5d cells with phi > 0.5, steady flow; fails when the 95 % quantile's interval lies 0.1 or more "
                 "above the 5 % quantile's, holds when both intervals lie within 0.1",
                 f"fails: mu spans about {lo:g} to {hi:g}"])
    # coaxiality, in the favoured reading
    found, decided, used = [], [], set()
    for k in steady:
        co = flows[k].get("coaxiality")
        picked = _favoured_coaxiality(numbers, co) if co else None
        if not picked:
            continue
        name, e = picked
        study = _study_coaxiality(name)
        used.add(_describe(name))
        other = name.replace("_xz", "_3d") if name.endswith("_xz") else name.replace("_3d", "_xz")
        other_e = _get(_readings_of(co), (other, "estimate"))
        found.append(f"{flows[k]['label']}: {_short(e)} deg (study {study:g}; the other plane "
                     f"{_short(other_e)})")
        decided.append((flows[k]["label"], None if e.get("low") is None or (e["low"] <= study and _wide(e))
                        else e["low"] <= study))
    outcomes = [d for _, d in decided]
    verdict = ("cannot tell at this size (no interval, or one wider than the value)" if not decided or
               all(d is None for d in outcomes) else
               "holds, as in the study (the mean angle is no larger than the study's)" if all(outcomes) else
               "fails in every flow (the mean angle is larger than the study's)" if not any(outcomes) and
               None not in outcomes else
               "; ".join(f"{label}: {'cannot tell (interval too wide)' if d is None else 'holds' if d else 'fails'}"
                         for label, d in decided))
    rows.append(["coaxiality of T0 and D0", verdict, "; ".join(found) or "n/a",
                 f"{' / '.join(sorted(used)) or 'n/a'}; 5d boxes, |D0| > {numbers['threshold']:g}/tau; holds when "
                 "granel's interval reaches down to the study's value",
                 f"holds approximately: {STUDY['coaxiality_instantaneous'].value:g} deg instantaneous, "
                 f"{STUDY['coaxiality_window20'].value:g} deg with a 20-snapshot window"])
    # the phi-|I0| collapse
    pooled = numbers.get("pooled")
    intercept, printed = STUDY["phi_I0_intercept"].value, STUDY["phi_I0_slope"].value
    if pooled:
        fit = pooled["phi_I0"]["frobenius"]
        a, b = fit["intercept"], fit["slope"]
        # the reading the slope is closer to; where it is not negative, the first reading (the nearer to 0)
        target = -1.0 / printed if fit["reading"].startswith("|I0|") else -printed
        checks = [_inside(a, intercept), _inside(b, target)]
        checks = [None if c and _wide(e) else c for c, e in zip(checks, (a, b))]  # a wide interval is no test
        failed = [w for w, c in (("the intercept", checks[0]), ("the slope", checks[1])) if c is False]
        verdict = (f"fails: {' and '.join(failed)} {'differ' if len(failed) > 1 else 'differs'} from the study's line"
                   if failed else
                   "cannot tell at this size (no interval, or one wider than the value)" if None in checks else
                   "holds: intercept and slope agree with the study's line")
        rows.append(["phi-|I0| collapse onto the study's line", verdict,
                     f"intercept {_short(a)} (study {intercept:g}); slope {_short(b)} (reading's {target:.3g}); "
                     f"gamma_dot: slope {_short(pooled['phi_I0']['gamma_dot']['slope'])}",
                     f"phi = a + b |I0|, |D0| Frobenius, all flows pooled; closer to the reading {fit['reading']}; "
                     "whether each flow falls on the same line is not tested separately",
                     f"collapses onto a line through phi = {intercept:g}, slope {printed:g} (as printed)"])
    else:
        rows.append(["phi-|I0| collapse onto the study's line", "cannot tell at this size (no steady flow)", "n/a",
                     "-", f"a line through phi = {intercept:g}"])
    # Lagrangian dilation at critical mu
    lag = (numbers.get("lagrangian") or {}).get("dilation_mu")
    ref = STUDY["dilation_mu"].value
    rows.append(["Lagrangian elements dilate at a critical mu", "cannot tell at this size (fewer than two failing "
                 "tracers)" if not lag else ("holds: the study's value lies in the interval" if lag["low"] <= ref <=
                                             lag["high"] else "fails: the interval excludes the study's value"),
                 "n/a" if not lag else f"median dilation mu {_f(lag['value'])} [{_f(lag['low'])}, {_f(lag['high'])}] "
                 f"({lag['n']} failing tracers)",
                 "tracers on a 5d lattice; failing: phi 0.01 below its start; the largest 3-snapshot mean mu before "
                 "that; interval over tracers, which are not independent",
                 f"failing elements reach mu of about {ref:g} before they dilate"])
    # the element size
    sizes = numbers.get("element_size")
    spreads = [(r["phi"]["std"], r["size"]) for r in (sizes or {}).get("sizes", []) if r["phi"]["std"] is not None]
    if spreads:
        best, at = min(spreads)
        rows.append(["a granular element of 3-5 d", "cannot tell at this size (no interval on the size study)",
                     f"phi scatters least at {at:g} d (sd {best:.3f})", "cells s x 8 x s d, a few steady frames",
                     "3-5 d (claimed)"])
    else:
        rows.append(["a granular element of 3-5 d", "cannot tell (no size study)", "n/a", "-", "3-5 d (claimed)"])
    return rows


# ------------------------------------------------------------------ which reading the evidence favours


def _mean_of(numbers: dict, name: str) -> list[str]:
    out = []
    for k in numbers.get("steady_flows", []):
        co = numbers["flows"][k].get("coaxiality") or {}
        e = _get(_readings_of(co), (name, "estimate"))
        if e and e.get("value") is not None:
            out.append(f"{numbers['flows'][k]['label']} {_short(e)}")
    return out


def readings_paragraphs(numbers: dict) -> list[str]:
    """Which reading of each open definition the evidence favours, and why: the study's text and
    figures, and the measurements of this report."""
    fav = _favoured(numbers)
    thr = numbers["threshold"]
    paras = []
    plane = {"xz": "the x-z plane", "3d": "3D"}[fav["plane"]]
    off = []
    for k in numbers.get("steady_flows", []):
        o = _get(numbers["flows"][k], ("coaxiality", "out_of_plane", "instantaneous"))
        if o and o["T0"]["fraction"] is not None and o["D0"]["fraction"] is not None:
            off.append(f"{numbers['flows'][k]['label']}: T0 {100 * o['T0']['fraction']:.0f} %, D0 "
                       f"{100 * o['D0']['fraction']:.0f} % (either {100 * (o.get('either_fraction') or 0):.0f} %)")
    lode = _get(numbers, ("pooled", "lode_boxes", "flowing", "median"))
    paras.append(
        f"Coaxiality, the plane of the angle: granel favours {plane}. The study's fig. 4 draws the eigenvectors of "
        "both tensors in the x-z plane of its quasi-2D flows (periodic in y, 8d deep, no mean flow along y), and "
        "its text compares \"the angular differential between the maximal eigenvectors\": reading that angle as "
        "the in-plane one, between the major axes of the tensors' x-z blocks, is an interpretation, not a "
        "statement of the study's. What this report measures: the maximal 3D eigenvector leaves the x-z plane "
        f"by more than 30 deg in {'; '.join(off) or 'n/a'} of the deforming boxes (instantaneous, |D0| > {thr:g}/tau)"
        + (f"; the median Lode parameter of the flowing boxes is {_f(lode, 2)} (b near 0 makes the least "
           "compressive direction, T0's maximal, nearly degenerate with the intermediate one)" if lode is not None
           else "")
        + ". Those out-of-plane directions cannot appear in a drawing like the study's, and they set the 3D angle "
        "apart from the in-plane one: instantaneous, 3D " + ("; ".join(_mean_of(numbers, "instantaneous_3d")) or
                                                             "n/a")
        + " deg against x-z " + ("; ".join(_mean_of(numbers, "instantaneous_xz")) or "n/a") + " deg. Both "
        "readings are in the table and in the figures (fig. 04, 07 and 08 in the favoured plane, the files "
        "ending _3d in the other).")
    inst = _mean_of(numbers, f"instantaneous_{fav['plane']}")
    tens = _mean_of(numbers, f"window20_tensors_overlapping_{fav['plane']}")
    angs = _mean_of(numbers, f"window20_angles_overlapping_{fav['plane']}")
    paras.append(
        "Coaxiality, what a 20-snapshot window averages: granel favours the tensors (T and L averaged over the "
        "window, the angle derived after), granel's definition (docs/physics.md). The study reports 12 deg "
        "instantaneous and 6.7 deg with the window. A mean over windows of angles averaged over each window is "
        "the mean of the snapshots' angles again (only which elements count changes), so averaging angles "
        "cannot lower the mean angle much; averaging the tensors removes their noise before the angle is taken, "
        "and can. This is our inference from the study's numbers; the measurement here, in "
        f"{plane}: instantaneous {'; '.join(inst) or 'n/a'}; tensors averaged {'; '.join(tens) or 'n/a (no window)'}"
        f"; angles averaged {'; '.join(angs) or 'n/a (no window)'} deg.")
    paras.append(
        "Coaxiality, overlapping or disjoint windows: the study does not say. Both are in the table. Overlapping "
        "windows (a new one every snapshot) use every snapshot, and their interval accounts for their overlap "
        "(blocks of at least the window plus the instantaneous block length); disjoint windows (a new one every "
        "20 snapshots) are independent but few, and where fewer than two blocks fit the table says \"no "
        "interval\". granel favours overlapping windows for the value; the verdict rests on the interval.")
    paras.append(
        f"Coaxiality, the |D0| threshold: the study gives none. granel uses |D0| > {thr:g}/tau and shows, for every "
        "reading, the thresholds (0.005 to 0.5/tau) at which its verdict holds (the table's verdicts; "
        "flows.*.coaxiality.threshold_verdicts and by_threshold in numbers.json, with intervals at each "
        "threshold; fig. 07).")
    pooled = numbers.get("pooled")
    if pooled:
        readings = {norm: pooled["phi_I0"][norm]["reading"] for norm in ("frobenius", "gamma_dot")}
        paras.append(
            "phi-|I0|: the study's printed fit cannot hold as printed; both readings are fitted (phi regressed on "
            "|I0|, and |I0| regressed on phi as the second reading is written). The slope is closer to the "
            f"reading {readings['frobenius']} with the Frobenius |D0| and to {readings['gamma_dot']} with "
            "gamma_dot = sqrt(2 D0:D0); which norm the study used is not stated, and the two differ by sqrt(2) in "
            "|I0|: both are in the table.")
    return paras


def walls_paragraph(numbers: dict) -> str | None:
    first = next((f.get("away_from_walls") for f in numbers["flows"].values() if f.get("away_from_walls")), None)
    if not first:
        return None
    return (f"Walls and the free surface, measured: every headline number is recomputed without the elements "
            f"within {', '.join(f'{d:g}' for d in first['distances'])} d of a boundary ({first['rule']}). The "
            f"table's wall column gives {first['headline']:g}d first, the others after; fig. 13 draws each number "
            "against the distance. A verdict that blames the walls cites this test: where leaving those elements "
            "out does not move the number toward the study's beyond its all-cells interval, the walls "
            "explanation is refuted.")


def size_series_blocks(numbers: dict) -> list[tuple]:
    series = numbers.get("size_series")
    if not series:
        return [("p", "Container size: no size series in these numbers, so every explanation that appeals to "
                      "the container's size says \"not tested\".")]
    rows = []
    for entry in sorted(series, key=lambda e: e["width"]):
        f = (entry.get("flows") or {}).get("tall-drain") or {}
        mu = f.get("mu_inside") or {}
        co = _readings_of(f.get("coaxiality") or {})
        rows.append([f"{entry['width']:g}", _short(mu.get("q05")), _short(mu.get("median")), _short(mu.get("q95")),
                     _short(_get(co, ("instantaneous_xz", "estimate"))),
                     _short(_get(co, ("instantaneous_3d", "estimate"))),
                     _short(_get(co, ("window20_tensors_overlapping_xz", "estimate"))),
                     _short(_get(co, ("window20_tensors_overlapping_3d", "estimate")))])
    return [("table", ["width (d)", "mu 5 %", "mu median", "mu 95 %", "angle, inst. x-z", "angle, inst. 3D",
                       "angle, window x-z", "angle, window 3D"], rows)]


def _engine_text(numbers: dict, engine: str | None) -> str:
    if engine:
        return engine
    rec = numbers.get("engine")
    name = rec.get("name") if isinstance(rec, dict) else rec
    if not name:
        return "engine not recorded in these numbers"
    from ..simulation.engines import ENGINES

    return ENGINES[name].label if name in ENGINES else name


def report_blocks(numbers: dict, figures: list[str], stage_times: list[tuple[str, float, bool]],
                  engine: str | None = None) -> list[tuple]:
    """The report as blocks: ("h1"|"h2"|"p", text), ("table", header, rows), ("img", file, caption).
    ``engine`` names the simulation engine where numbers.json does not record it (``numbers["engine"]``)."""
    size = numbers["size"]
    blocks: list[tuple] = [("h1", f"granel: reproduction of Rycroft, Kamrin & Bazant (2009), size {size}")]
    blocks.append(("h2", "Verdicts at a glance"))
    blocks.append(("table", ["postulate", "verdict", "deciding number (95 % interval)", "reading used", "the study"],
                   verdicts_at_a_glance(numbers)))
    blocks.append(("p", f"Three flows simulated with the study's contact law ({_engine_text(numbers, engine)}), each "
                        "arrested and left to settle; measured on 2.5d x 8d x 2.5d cells and 5d x 8d x 5d boxes; "
                        "Lagrangian elements on a 5d lattice. Intervals are 95 % block-bootstrap intervals over "
                        "frames (blocks of 6 integrated autocorrelation times), with the number of independent "
                        "samples they rest on."))
    flows = []
    for key, f in numbers["flows"].items():
        s = f.get("steady")
        steady = (f"steady from t = {s['t_start']:.1f} to {s['t_stop']:.1f} tau (rate {s['mean_rate']:.3g}, within "
                  f"{100 * s['max_deviation']:.0f} % of its mean; tolerance {100 * s['tolerance']:.0f} %)") if s else \
            "no steady window found (its statistics are left out)"
        flows.append([f["label"], f"{f['n_particles_start']} to {f['n_particles_end']}", f"{f['t_end']:.1f}",
                      f"{f['arrest_time']:g}", steady,
                      f"{f['shown_time']:.1f} (study: {f['study_time']:g})"])
    blocks.append(("h2", "Numbers: the study against granel"))
    blocks.append(("table", HEADER, numbers_table(numbers)))
    blocks.append(("p", f"Coaxiality counts the boxes with |D0| > {numbers['threshold']:g}/tau; the study gives no "
                        "threshold, so the dependence on it is drawn below (fig. 07) and listed in numbers.json "
                        "(flows.*.coaxiality.by_threshold, with intervals)."))
    blocks.append(("h2", "Which reading the evidence favours"))
    blocks += [("p", text) for text in readings_paragraphs(numbers)]
    blocks.append(("h2", "Explanations, measured"))
    walls = walls_paragraph(numbers)
    if walls:
        blocks.append(("p", walls))
    blocks += size_series_blocks(numbers)
    blocks.append(("h2", "Flows and times used"))
    blocks.append(("table", ["flow", "particles (start to end)", "simulated (tau)", "arrest at (tau)", "steady flow",
                             "time shown (tau)"], flows))
    blocks.append(("p", "The study shows the tall drain at 25 tau, the wide drain at 40 tau and the push at 25 tau. "
                        "At reduced sizes the flows are shorter: each is shown at the steady frame nearest the study's "
                        "time, as the table says."))
    if numbers.get("no_steady_window"):
        blocks.append(("p", f"No steady window was found for {', '.join(numbers['no_steady_window'])}: their "
                            "statistics are missing from the table, not estimated from an unsteady flow."))
    for key, why in (numbers.get("no_tracers") or {}).items():
        blocks.append(("p", f"No Lagrangian element could be followed in the {numbers['flows'][key]['label']} ({why})."))
    blocks.append(("h2", "Figures"))
    for name in figures:
        blocks.append(("img", name, _caption(name)))
    total = sum(t for _, t, _ in stage_times)
    blocks.append(("h2", "Stage times"))
    blocks.append(("table", ["stage", "seconds", "this run"],
                   [[n, f"{t:.0f}", "reused" if reused else "ran"] for n, t, reused in stage_times] +
                   [["total", f"{total:.0f}", ""]]))
    return blocks


def _caption(name: str) -> str:
    if name in FIGURES:
        return FIGURES[name]
    if name.endswith("_3d.png") and name.replace("_3d.png", ".png") in FIGURES:
        return FIGURES[name.replace("_3d.png", ".png")] + " The other reading: principal directions in 3D."
    return name


def write_markdown(blocks, path, figure_dir: str = "figures") -> Path:
    lines = []
    for block in blocks:
        kind = block[0]
        if kind == "h1":
            lines += [f"# {block[1]}", ""]
        elif kind == "h2":
            lines += [f"## {block[1]}", ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "table":
            header, rows = block[1], block[2]
            cell = lambda s: str(s).replace("|", "\\|")  # noqa: E731
            lines.append("| " + " | ".join(cell(h) for h in header) + " |")
            lines.append("|" + "---|" * len(header))
            lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
            lines.append("")
        elif kind == "img":
            lines += [f"![{block[2]}]({figure_dir}/{block[1]})", "", f"*{block[2]}*", ""]
    Path(path).write_text("\n".join(lines))
    return Path(path)


_STYLE = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}td,th{border:1px solid #bbb;padding:4px 8px;
vertical-align:top;text-align:left}th{background:#eee}img{max-width:100%;border:1px solid #ddd}
figure{margin:1.5em 0}figcaption{font-style:italic;color:#444}"""


def write_html(blocks, path, figure_dir) -> Path:
    """A self-contained HTML page: every figure embedded as a base64 PNG."""
    e = html.escape
    parts = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
             f"<title>{e(blocks[0][1])}</title><style>{_STYLE}</style></head><body>"]
    for block in blocks:
        kind = block[0]
        if kind in ("h1", "h2"):
            parts.append(f"<{kind}>{e(block[1])}</{kind}>")
        elif kind == "p":
            parts.append(f"<p>{e(block[1])}</p>")
        elif kind == "table":
            parts.append("<table><thead><tr>" + "".join(f"<th>{e(str(h))}</th>" for h in block[1]) + "</tr></thead><tbody>")
            parts += ["<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in row) + "</tr>" for row in block[2]]
            parts.append("</tbody></table>")
        elif kind == "img":
            data = base64.b64encode((Path(figure_dir) / block[1]).read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt=\"{e(block[2])}\" src=\"data:image/png;base64,{data}\">"
                         f"<figcaption>{e(block[1])}: {e(block[2])}</figcaption></figure>")
    parts.append("</body></html>")
    Path(path).write_text("\n".join(parts))
    return Path(path)
