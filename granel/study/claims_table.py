"""The numbers table's rows of the Lagrangian elements and of the claims the study states without a
number: the dilation mu (headline, across its readings, each reading folded away, the converse), the
recompaction at low mu, strain against rate, incipient yield on averaged mu and the deforming boxes
against the window (:mod:`granel.study.dilation`, :mod:`granel.study.claims`)."""

from __future__ import annotations

from .dilation import sampling_text
from .numbers import Numbers
from .published import STUDY
from .reasons import SIZE_NOT_TESTED, fmt, get_path, incipient_yield_fails, interval_text, not_tested, short_text
from .table import table_rows

__all__: list[str] = []


@table_rows(per_flow=False)
def _lagrangian_rows(numbers: Numbers) -> list[list[str]]:
    lag = numbers.lagrangian
    if not lag:
        return []
    d = lag["dilation_mu"]
    ref = STUDY["dilation_mu"].value
    why = ("Why: " + ". ".join([not_tested("few tracers and a short flow"),
                                "walls and free surface: not tested for tracers", SIZE_NOT_TESTED]) + ".")
    unresolved = sampling_text(lag)
    return [["mu at which failing elements start to dilate", f"about {ref:g}",
             "n/a" if not d else f"{fmt(d['value'])} [{fmt(d['low'])}, {fmt(d['high'])}]", "-",
             f"cannot tell: {unresolved}" if unresolved else
             "-" if not d else ("agrees" if d["low"] <= ref <= d["high"] else f"differs. {why}"),
             "tracers on a 5d lattice from t = 0, up to the arrest; failing: phi 0.01 below its start; "
             f"largest 3-snapshot mean mu before that ({d['n'] if d else 0} tracers; interval: bootstrap over "
             "tracers, which are not independent)"],
            ["spread of the phi-|E| collapse across flows (sd of binned mean phi)", "collapses sharply",
             fmt(lag["phi_E"]["mean_spread"]), "-", "-",
             "tracers' phi binned in |E|, mean over bins with 2+ flows"]]


def _dilation_family(numbers: Numbers) -> dict | None:
    return get_path(numbers, ("lagrangian", "dilation_readings"))


def _q(rec: dict) -> str:
    """Median [interval], quartiles and the 90 % point of a dilation summary."""
    if not rec or rec.get("median") is None:
        return "n/a (no failing tracer)"
    interval = f" [{fmt(rec['low'])}, {fmt(rec['high'])}]" if rec.get("low") is not None else " (no interval)"
    return (f"median {fmt(rec['median'])}{interval}; quartiles {fmt(rec['q25'])}-{fmt(rec['q75'])}; 90 % "
            f"{fmt(rec['q90'])} ({rec['n']} tracers)")


@table_rows(per_flow=False)
def _dilation_family_rows(numbers: Numbers) -> list[list[str]]:
    """The dilation claim across its readings, and its converse (the tracers that never dilate)."""
    fam = _dilation_family(numbers)
    if not fam:
        return []
    ref = fam["reference"]
    spread, n = fam["spread"]["all"], fam["spread"]["all"]["n_readings"]
    inside = spread["reference_inside"]
    by_est = "; ".join(f"{est}: {len([k for k in inside if k.endswith('_' + est)])} of "
                       f"{fam['spread'][est]['n_readings']}" for est in ("max_before", "changepoint", "apex"))
    med = spread["median"]
    unresolved = sampling_text(numbers.lagrangian)
    rows = [[f"dilation mu across its {n} readings (mu raw or smoothed over 3 or 5 snapshots; a fall of "
             "0.005, 0.01 or 0.02 from the start, from 0.635 or from the running maximum; the largest mu "
             "before it, the mean over 1 tau before phi's change point, or the (phi, mu) path's apex)",
             f"about {ref:g}",
             "n/a" if not med else f"medians {fmt(med[0])} to {fmt(med[1])}; upper quartiles "
             f"{fmt(spread['q75'][0])} to {fmt(spread['q75'][1])}; 90 % points {fmt(spread['q90'][0])} to "
             f"{fmt(spread['q90'][1])}", "-",
             f"cannot tell: {unresolved}" if unresolved else
             (f"depends on the reading: {ref:g} inside the median's interval in {len(inside)} of {n} readings "
              f"({by_est})" if inside and len(inside) < spread["with_failures"] else
              f"agrees in every reading with failing tracers ({len(inside)})" if inside else
              f"differs in every reading: {ref:g} lies in no median's interval"),
             "all failing tracers of the flows pooled; intervals: bootstrap over tracers, which are not "
             "independent (each reading's row in the folded table)"]]
    conv = fam["readings"][fam["default"]]["converse"]
    failing = fam["readings"][fam["default"]]["all"]
    rows.append(["peak mu of the tracers that never dilate (the converse: they stay below the critical mu)",
                 f"below about {ref:g} (\"only if\")", _q(conv), "-",
                 "n/a" if conv.get("median") is None or failing.get("median") is None else
                 (f"{100 * conv['above_failing_median']:.0f} % of them peak above the failing tracers' median "
                  f"{fmt(failing['median'])}, {100 * conv['above_reference']:.0f} % above {ref:g}: "
                  + ("the converse holds" if conv["above_failing_median"] <= 0.1 else
                     "the converse fails (a high mu without a fall)")),
                 "headline reading (mu over 3 snapshots, a fall of 0.01 from the start); tracers with 3+ "
                 "samples in the material that never fall"])
    return rows


@table_rows(per_flow=False, section="readings")
def _dilation_reading_rows(numbers: Numbers) -> list[list[str]]:
    """Every reading of the dilation mu, each subset of tracers."""
    fam = _dilation_family(numbers)
    if not fam:
        return []
    ref = fam["reference"]
    rows = []
    for key, rec in fam["readings"].items():
        r = rec["all"]
        med = lambda sub: fmt(rec[sub]["median"]) if rec[sub]["median"] is not None else "n/a"  # noqa: E731
        rows.append([f"dilation mu, {key.replace('_', ' ')}", f"about {ref:g}", _q(r),
                     f"{med('away')} (median; {rec['away']['n']} tracers at least 5 d from the side walls and the "
                     "base)", "-" if r.get("low") is None else ("agrees" if r.get("inside") else "differs"),
                     f"tracers of the flows pooled; without the start-up's failures {med('no_startup')} "
                     f"({rec['no_startup']['n']}), without either {med('no_startup_away')} "
                     f"({rec['no_startup_away']['n']}); interval: bootstrap over tracers"])
    return rows


@table_rows(per_flow=True)
def _claims_rows(numbers: Numbers, key: str, f, where: str) -> list[list[str]]:
    """Incipient yield on 20-snapshot mu, and how many boxes deform at each window length."""
    claims = f.more.get("claims")
    if not claims:
        return []
    rows = []
    w = claims.get("mu_window20")
    inst = f.mu_inside or {}
    if w:
        spread = (w["q95"]["value"] - w["q05"]["value"]) if w["q95"]["value"] is not None and \
            w["q05"]["value"] is not None else None
        inst_spread = (inst["q95"]["value"] - inst["q05"]["value"]) if inst.get("q95") and \
            inst["q95"].get("value") is not None else None
        fails = incipient_yield_fails(w["q05"], w["q95"])
        rows.append([f"mu's 5 % and 95 % on {w['window']}-snapshot averages (tensors first), {f.label}",
                     "spread blamed partly on noise in a ratio", f"5 % {interval_text(w['q05'])}; 95 % "
                     f"{interval_text(w['q95'])}", "-",
                     f"the spread {fmt(spread)} against {fmt(inst_spread)} instantaneous: "
                     + ("incipient yield still fails (the 95 % lies 0.1 or more above the 5 %)" if fails else
                        "the averaged spread no longer decides (intervals within 0.1 or too wide)"),
                     f"2.5d cells with phi > 0.5, {where}; {w['n_windows']} {w['windows']} windows"])
    by_w = [r for r in claims.get("deforming_by_window") or [] if r.get("fraction") is not None]
    if by_w:
        said = "; ".join(f"{r['window']}: {100 * r['fraction']:.0f} %" for r in by_w)
        w20 = next((r for r in by_w if r["window"] == 20), by_w[-1])  # the study's window, else the longest
        rows.append([f"boxes deforming (|D0| > {numbers.threshold:g}/tau) against the window length, {f.label}",
                     "not given", said, "-",
                     "-" if len(by_w) < 2 else (f"over {w20['window']} snapshots {100 * w20['fraction']:.0f} % of the box "
                                                f"values deform, against {100 * by_w[0]['fraction']:.0f} % instantaneous"),
                     f"5d boxes, {where}; windows of that many snapshots, a new one every quarter window"])
    return rows


@table_rows(per_flow=False)
def _lagrangian_claims_rows(numbers: Numbers) -> list[list[str]]:
    """Recompaction at low mu; strain against rate for the tracers' phi."""
    lag = numbers.lagrangian or {}
    rows = []
    rec = lag.get("recompaction")
    if rec:
        diff = rec.get("difference")
        verdict = ("cannot tell (fewer than 4 failing tracers with a history after their lowest phi)"
                   if not diff else
                   "holds: low-mu tracers recompact more" if diff.get("low") is not None and diff["low"] > 0 and
                   (rec["low_mu"].get("low") or 0) > 0 else
                   "fails: low-mu tracers do not recompact more" if diff.get("high") is not None and diff["high"] < 0
                   else "cannot tell (the difference's interval holds 0)")
        rows.append(["recompaction of dilated tracers at low mu (phi's rise after its minimum)", "\"slightly\"",
                     "n/a" if not diff else f"low mu (< {fmt(rec['mu_split'])}): {short_text(rec['low_mu'], 2)}; high mu: "
                     f"{short_text(rec['high_mu'], 2)}; difference {short_text(diff, 2)}; recompacting by "
                     f"{rec['recompacted']:g}+: {short_text(rec['fraction_recompacting'], 2)}", "-", verdict,
                     f"{rec['n_failing']} failing tracers (headline reading) of the flows pooled; mean 3-snapshot mu "
                     "after the minimum; intervals: bootstrap over tracers"])
    sr = lag.get("strain_and_rate")
    if sr:
        parts, verdict = [], "cannot tell (too few tracers)"
        for name, words in (("all", "all samples"), ("developed", f"|E| > {sr['developed_strain']:g}")):
            r = sr.get(name)
            if r:
                parts.append(f"{words}: phi-|E| given |I0| {short_text(r['phi_E_given_I0'], 2)}, phi-|I0| given |E| "
                             f"{short_text(r['phi_I0_given_E'], 2)}")
        dev = sr.get("developed")
        gap = (dev or {}).get("rate_over_strain") or {}
        if gap.get("low") is not None:
            verdict = ("holds: past the strain, phi follows |I0| more than |E| (the gap's interval above 0)"
                       if gap["low"] > 0 and dev["phi_I0_given_E"]["value"] < 0 else
                       "fails: past the strain, |E| sets phi at least as much as |I0|" if gap["high"] < 0 else
                       f"cannot tell: |r(phi, I0 | E)| - |r(phi, E | I0)| = {short_text(gap, 2)} holds 0")
        rows.append(["strain against rate: partial rank correlations of the tracers' phi",
                     "strain instrumental, rate sets the final phi", "; ".join(parts) or "n/a", "-", verdict,
                     f"{sr['n_tracers']} tracers of the flows pooled, samples before the arrest; Spearman partial "
                     "correlations; intervals: bootstrap over whole tracers"])
    return rows
