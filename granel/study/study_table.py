"""The numbers table's rows of the study's numbers (section ``study``): each number beside the study's,
with its interval, the reading used and a verdict whose reason is measured in the same report."""

from __future__ import annotations

from .numbers import Numbers
from .readings import READINGS
from .plans import FLOW_BY_KEY
from .published import JOP_FORTERRE_POULIQUEN_2006, STUDY
from .reasons import (SIZE_NOT_TESTED, away_cell, describe_reading, fmt, get_path, interval_text, is_favoured, n_away,
                      not_tested,
                      readings_of, reasons_text, study_coaxiality, study_value_inside, thresholds_text, verdict_text)
from .collapse_test import shared_line_verdict
from .table import table_rows

__all__: list[str] = []


@table_rows(per_flow=True)
def _bulk_phi_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    if key in FLOW_BY_KEY and FLOW_BY_KEY[key].packing_from is not None:  # the packing of another flow
        return []
    phi = f.bulk_phi
    agrees = None if phi is None else abs(phi - STUDY["bulk_phi"].value) <= 0.005
    verdict = ("cannot tell (the packing has no bulk region to measure)" if agrees is None else
               "agrees (within 0.005)" if agrees else
               f"differs. Why: {not_tested('the fill protocol')}. {SIZE_NOT_TESTED}.")
    return [[f"initial bulk phi, {f.label}", fmt(STUDY["bulk_phi"].value), fmt(phi, 4), "-", verdict,
             "the settled packing before the flow (one packing, no interval)"]]


@table_rows(per_flow=True)
def _mu_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    mu = f.mu_inside
    if not mu:
        return []
    lo, hi = STUDY["mu_range"].value
    q05, q95 = mu["q05"]["value"], mu["q95"]["value"]
    if q05 is None or q95 is None:
        verdict = "cannot tell"
    else:
        spread = f"mu is not constant (5-95 % spread {q95 - q05:.2f}): incipient yield fails"
        shifted = [(name, q, ref) for name, q, ref in (("q05", mu["q05"], lo), ("q95", mu["q95"], hi))
                   if study_value_inside(q, ref) is False and abs(q["value"] - ref) > 0.1]
        verdict = ("agrees: " if q95 - q05 >= 0.2 else "differs: ") + spread
        if shifted:
            verdict += "; the range differs (" + ", ".join(
                f"{'5 %' if n == 'q05' else '95 %'} {q['value']:.2f} vs {ref:g}" for n, q, ref in shifted) + \
                "). " + " ".join(f"{'5 %' if n == 'q05' else '95 %'}: " + reasons_text(numbers, key, ("mu_inside", n), ref)
                                 for n, _, ref in shifted)
    return [[f"mu inside the packing, {f.label}: 5 %, median, 95 %", f"{lo:g} to {hi:g}",
             f"{interval_text(mu['q05'])}; {interval_text(mu['median'])}; {interval_text(mu['q95'])}",
             "; ".join(f"{name}: {away_cell(f, ('mu_inside', q))}" for name, q in
                       (("5 %", "q05"), ("median", "median"), ("95 %", "q95"))),
             verdict, f"2.5d cells with phi > 0.5, {where}{n_away(f, 'n_cell_values')}"],
            [f"fraction of cells with mu within 0.05 of {STUDY['dilation_mu'].value:g}, {f.label}",
             "n/a (the study's failure mu)", fmt(f.near_critical_fraction), "-", "-",
             f"2.5d cells with phi > 0.5, {where}"]]


def _reading_rows(numbers: Numbers, key: str, f, where: str, names) -> list[list[str]]:
    """One row per coaxiality reading in ``names`` of one flow."""
    co = f.coaxiality
    rows, thr = [], numbers.threshold
    readings = readings_of(co)
    for name in names:
        rec = readings.get(name)
        study = study_coaxiality(name)
        fav = " (favoured reading)" if is_favoured(name, numbers) else ""
        label = f"mean T0-D0 angle, {describe_reading(name)}{fav}, {f.label}"
        if not rec:
            rows.append([label, f"{study:g} deg", "n/a (steady window shorter than 20 frames)", "-", "-",
                         f"5d boxes, {where}"])
            continue
        e = rec["estimate"]
        path = ("coaxiality", "readings", name, "estimate")
        reasons = reasons_text(numbers, key, path, study, untested=(
            "least-squares gradient noise in 5d boxes",), all_cells=e)
        thresholds = thresholds_text(co, name)
        verdict = verdict_text(study_value_inside(e, study), reasons[:-1] + (f". {thresholds}." if thresholds else "."), e)
        if not verdict.startswith("differs") and thresholds:
            verdict += f" ({thresholds})"
        samples = rec.get("n_samples")
        rows.append([label, f"{study:g} deg", interval_text(e) + " deg", away_cell(f, path) + " deg", verdict,
                     f"5d boxes, |D0| > {thr:g}/tau, {where}"
                     + (f"; {samples} {'windows' if READINGS[name][0] > 1 else 'frames'}, "
                        f"{rec.get('n_values')} box values" if samples is not None else "")
                     + n_away(f, "n_box_values")])
    return rows


def _favoured_names(numbers: Numbers) -> list[str]:
    return [name for name in READINGS if is_favoured(name, numbers)]


@table_rows(per_flow=True, section="readings")
def _other_coaxiality_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    """Every reading of the coaxiality that the glance does not use (they fold away in the report)."""
    if not f.coaxiality:
        return []
    return _reading_rows(numbers, key, f, where, [n for n in READINGS if not is_favoured(n, numbers)])


@table_rows(per_flow=False, section="readings")
def _pooled_other_coaxiality_rows(numbers: Numbers) -> list[list[str]]:
    return _pooled_coaxiality_rows(numbers, [n for n in READINGS if not is_favoured(n, numbers)])


@table_rows(per_flow=False)
def _pooled_favoured_coaxiality_rows(numbers: Numbers) -> list[list[str]]:
    return _pooled_coaxiality_rows(numbers, _favoured_names(numbers))


def _pooled_coaxiality_rows(numbers: Numbers, names) -> list[list[str]]:
    """The coaxiality readings pooled over the flows (each flow weighted by its box values, the
    intervals combined as independent)."""
    pooled = get_path(numbers, ("pooled", "coaxiality"))
    if not pooled:
        return []
    rows = []
    for name in names:
        rec = pooled["readings"].get(name)
        study = study_coaxiality(name)
        fav = " (favoured reading)" if is_favoured(name, numbers) else ""
        label = f"mean T0-D0 angle, {describe_reading(name)}{fav}, the flows pooled"
        if not rec:
            rows.append([label, f"{study:g} deg", "n/a (no flow has this reading)", "-", "-", "5d boxes"])
            continue
        e = rec["estimate"]
        v = (pooled.get("threshold_verdicts") or {}).get(name) or {}
        inside = [f"{t:g}" for t in v.get("inside", [])]
        verdict = verdict_text(study_value_inside(e, study), "", e).rstrip(". ")
        rows.append([label, f"{study:g} deg", interval_text(e) + " deg", "-",
                     verdict + (f" (the study's value inside the interval for |D0| > {', '.join(inside)}/tau)"
                                if inside else " (at no |D0| threshold inside the interval)"),
                     f"5d boxes, |D0| > {numbers.threshold:g}/tau, {rec['flows']} flows, {rec['n_values']} box "
                     "values; each flow weighted by its values, the flows' intervals combined as independent"
                     + (f"; left out, without an interval of their own: {', '.join(rec['left_out'])}"
                        if rec.get("left_out") else "")])
    return rows


@table_rows(per_flow=True)
def _coaxiality_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    co = f.coaxiality
    if not co:
        return []
    thr = numbers.threshold
    rows = _reading_rows(numbers, key, f, where, _favoured_names(numbers))
    cd = co["codirectionality"]
    rows.append([f"codirectionality arccos(T0:D0/|T0||D0|), {f.label}: mean, sd", "not given",
                 f"{interval_text(cd['mean'])} deg; sd {interval_text(cd['std'])} deg", "-", "-",
                 f"5d boxes, instantaneous, |D0| > {thr:g}/tau, {where}"])
    return rows


@table_rows(per_flow=True)
def _kinematics_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    """The tests that need no contact forces, and, where the run has none, why the stress tests are missing."""
    rows = []
    if f.more.get("stress_tests"):
        rows.append([f"stress tests (mu, coaxiality, phi-|I0|), {f.label}", "-", "n/a", "-",
                     "cannot tell: " + f.more["stress_tests"], where])
    k = f.more.get("kinematics")
    if k:
        rows.append([f"median |D0| inside the packing; fraction of cells deforming (|D0| > {numbers.threshold:g}/tau), "
                     f"{f.label}", "not given", f"{interval_text(k['D0_median'])} /tau; "
                     f"{interval_text(k['deforming_fraction'])}", "-", "-",
                     f"2.5d cells with phi > 0.5 and a velocity gradient, {where} ({k['n_cell_values']} cell values)"])
    return rows


@table_rows(per_flow=False)
def _pooled_rows(numbers: Numbers) -> list[list[str]]:
    pooled = numbers.pooled
    if not pooled:
        return []
    rows, thr = [], numbers.threshold
    flows = ", ".join(numbers.flows[k].label for k in numbers.steady_flows)
    printed = STUDY["phi_I0_slope"].value
    intercept = STUDY["phi_I0_intercept"].value
    for norm, name in (("frobenius", "|D0| (Frobenius)"), ("gamma_dot", "gamma_dot")):
        fit = pooled["phi_I0"][norm]
        a, b = fit["intercept"], fit["slope"]
        path_a, path_b = ("phi_I0", norm, "intercept"), ("phi_I0", norm, "slope")
        rows.append([f"phi-|I0| fit with {name}: intercept", fmt(intercept), interval_text(a),
                     away_cell(pooled, path_a),
                     verdict_text(study_value_inside(a, intercept), reasons_text(numbers, None, path_a, intercept), a),
                     f"2.5d cells, phi > 0.5, steady windows of {flows} ({fit['n_cells']} cell-frames)"])
        target = -printed if fit["reading"].startswith("phi =") else -1.0 / printed
        rows.append([f"phi-|I0| fit with {name}: slope (phi = a + b |I0|)",
                     f"{-printed:g} (reading phi = {intercept:g} - {printed:g} |I0|) or {-1 / printed:.3g} "
                     f"(reading |I0| = {printed:g} ({intercept:g} - phi))",
                     interval_text(b), away_cell(pooled, path_b),
                     _slope_verdict(b, fit["reading"], reasons_text(numbers, None, path_b, target)), "as above"])
        second = fit.get("second_reading")
        if second:
            rows.append([f"second reading fitted as written, {name}: |I0| = k (phi_0 - phi), k; phi_0",
                         f"{printed:g}; {intercept:g}", f"{interval_text(second['k'])}; {interval_text(second['phi_0'])}",
                         "-", verdict_text(study_value_inside(second["k"], printed), "The data do not follow this reading "
                                       "(a measurement: the regression as written).", second["k"]),
                         "|I0| regressed on phi, same cells"])
    mi = pooled["mu_I"]
    for k in ("mu_s", "mu_2", "I_0"):
        rows.append([f"mu(I) fit: {k}", f"{JOP_FORTERRE_POULIQUEN_2006[k].value:g} (glass beads, Jop et al. "
                     "2006; context only)", interval_text(mi["parameters"][k]), "-", "-",
                     f"2.5d cells, phi > 0.5, steady windows of {flows}; rms residual {fmt(mi['rms_residual'])}"])
    lode = pooled["lode"]
    rows.append(["Lode parameter b, median (flowing; static)", "not given (an open question)",
                 f"{fmt(lode['flowing']['median'])}; {fmt(lode['static']['median'])}", "-", "-",
                 f"2.5d cells, phi > 0.5, flowing |D0| > {thr:g}/tau ({lode['flowing']['n']}; "
                 f"{lode['static']['n']} cells)"])
    return rows


@table_rows(per_flow=True)
def _arrested_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    """The arrested state against the steady flow (granel.study.arrested): the stress axes and mu."""
    a = f.more.get("arrested")
    if not a:
        return []
    after, null = a["axes_after_vs_flow"], a["axes_flow_halves"]
    if after["median"] is None:
        return []
    span = f"t = {a['t_after'][0]:.1f}-{a['t_after'][1]:.1f} tau ({a['n_frames_after']} frames)"
    closer = ("as close as the steady flow's two halves to each other" if null["median"] is not None and
              after["median"] <= null["median"] else "farther than the steady flow's two halves from each other")
    mu = lambda values: ", ".join("n/a" if v is None else f"{v:.3f}" for v in values)  # noqa: E731
    return [[f"stress axes after the arrest against the steady flow's: angle, median [quartiles], {f.label}",
             "closely resemble (S4, drawn)",
             f"{after['median']:.1f} [{after['q25']:.1f}, {after['q75']:.1f}] deg ({after['n_boxes']} boxes); the "
             f"flow's two halves: {null['median']:.1f} [{null['q25']:.1f}, {null['q75']:.1f}] deg", "-",
             f"measured, no interval (not a test): {closer}",
             f"5d boxes inside the packing in both states, x-z major axes of T0 averaged over the steady window "
             f"and over the arrested frames, {span}"],
            [f"mu quantiles ({', '.join(f'{q:.0%}' for q in a['mu_quantiles'])}) after the arrest; during the steady "
             f"flow, {f.label}", "not given", f"{mu(a['mu_after'])}; {mu(a['mu_flow'])}", "-", "-",
             f"2.5d cells with phi > 0.5, {span}; the steady window"]]


@table_rows(per_flow=False)
def _collapse_rows(numbers: Numbers) -> list[list[str]]:
    """The phi-|I0| collapse tested as a collapse (granel.study.collapse_test): one line per flow, the
    shared-line test, and the other readings of the fit."""
    test = (numbers.pooled or {}).get("phi_I0_collapse")
    if not test:
        return []
    labels = {k: numbers.flows[k].label if k in numbers.flows else k for k in test["per_flow"]}
    printed = STUDY["phi_I0_slope"].value
    readings = f"{-printed:g} or {-1 / printed:.3g} (the two readings)"
    where = "2.5d cells, phi > 0.5, each flow's steady window, |D0| Frobenius"
    rows = [["phi-|I0| slope, one fit per flow", "one line for all flows",
             "; ".join(f"{labels[k]} {interval_text(v['slope'])}" for k, v in test["per_flow"].items()), "-",
             shared_line_verdict(test, labels.get)[1],
             f"{where} ({', '.join(str(v['n_cells']) for v in test['per_flow'].values())} cell-frames)"]]
    if test["pairs"]:
        level = test["pairs"][0]["level"]
        rows.append([f"pairwise differences: slope; phi at |I0| = {test['reference_I0']:.3g} (the pooled median)",
                     "0; 0 (one line)",
                     "; ".join(f"{labels[p['flows'][0]]} - {labels[p['flows'][1]]}: {interval_text(p['slope'])}; "
                               f"{interval_text(p['at_reference'])}" for p in test["pairs"]), "-",
                     "; ".join(f"{labels[p['flows'][0]]} - {labels[p['flows'][1]]} "
                               f"{'agree' if p['slope_holds_zero'] and p['at_reference_holds_zero'] else 'differ'}"
                               for p in test["pairs"]),
                     f"intervals at {level:.2%} each (Bonferroni: 95 % over {2 * len(test['pairs'])} comparisons); "
                     "frames resampled in blocks"])
    fixed = test["fixed_intercept"]
    rows.append([f"phi-|I0| slope with the intercept fixed at {fixed['phi0']:g} (all flows)", readings,
                 interval_text(fixed["slope"]), "-", "-", f"{where}, pooled; phi - {fixed['phi0']:g} = b |I0|"])
    rows.append(["phi-|I0| slope over the cells with |I0| at least 0, 0.01, 0.05 (all flows)", readings,
                 "; ".join(f"{c}: {interval_text(v['slope'])} ({v['n_cells']})" for c, v in test["cutoffs"].items()),
                 "-", "-", f"{where}, pooled (cell-frames in brackets)"])
    rows.append([f"phi-|I0| slope through {test['binned']['bins']} bins of equal count in |I0| (all flows)", readings,
                 interval_text(test["binned"]["slope"]), "-", "-", f"{where}, pooled; the line through the bins' mean phi"])
    return rows


@table_rows(per_flow=False)
def _mu_by_rate_rows(numbers: Numbers) -> list[list[str]]:
    """Mean mu binned by |D0| (granel.study.mu_by_rate): a peak at intermediate rates?"""
    m = (numbers.pooled or {}).get("mu_by_rate")
    if not m:
        return []
    edges, k = m["edges"], m["peak_bin"]
    means = "; ".join(f"{lo:.2g}-{hi:.2g}: {interval_text(e)}" for lo, hi, e in zip(edges[:-1], edges[1:], m["mean_mu"]))
    verdict = ("cannot tell (no interval)" if m["interior_peak"] is None else
               f"a peak at |D0| {edges[k]:.2g}-{edges[k + 1]:.2g}/tau, above both end bins" if m["interior_peak"] else
               f"no interior peak: the largest mean is in the {'lowest' if k == 0 else 'highest'} rates' bin"
               if k in (0, m["bins"] - 1) else "the largest mean is interior, but not above both end bins")
    if any(e["low"] is None for e in m["mean_mu"]):
        verdict += " (point estimates: the bins' means carry no interval at this size)"
    return [["mean mu binned by |D0| (bins of equal count, /tau): a peak at intermediate rates?",
             "higher mu at the plug's edge (intermediate rates; not measured)", means, "-",
             f"measured: {verdict}", f"2.5d cells, phi > 0.5, the steady windows of every flow pooled "
                                     f"({m['n_cells']} cell-frames); frames resampled in blocks"]]


@table_rows(per_flow=False)
def _element_size_rows(numbers: Numbers) -> list[list[str]]:
    sizes = numbers.element_size
    if not sizes:
        return []
    good = [r["size"] for r in sizes["sizes"] if r["degenerate_fraction"] is not None and r["degenerate_fraction"] < 0.05]
    rows = [["smallest element with under 5 % degenerate cells", "3-5 d (claimed)",
             f"{good[0]:g} d" if good else "none", "-", "-",
             f"cells s x 8 x s d, {len(sizes['flows'])} flows, a few steady frames each"]]
    spreads = [(r["phi"]["std"], r["size"]) for r in sizes["sizes"] if r["phi"]["std"] is not None]
    if spreads:
        best, at = min(spreads)
        rows.append(["element size where phi scatters least (noise falls, gradients grow with size)",
                     "3-5 d (claimed)", f"{at:g} d (sd of phi {best:.3f}; no interval)", "-",
                     "agrees (no interval: not a test)" if 3.0 <= at <= 5.0 else
                     f"differs (no interval: not a test). Why: {not_tested('few frames')}. {SIZE_NOT_TESTED}.",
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
    inside = study_value_inside(b, target)
    if inside is None:
        return text + " (no interval)"
    return text + ("; its slope agrees" if inside else
                   f"; but the interval excludes {target:.3g} (slope {b['value'] / target:.2g} times the "
                   f"reading's). {why}")
