"""The reproduction's report: the numbers table (study against granel), the figures, the stage times.

:func:`report_blocks` turns ``numbers.json`` (:func:`granel.analysis.analyse`) into a list of blocks
(headings, paragraphs, tables, figures); :func:`write_markdown` and :func:`write_html` render them,
the HTML self-contained (figures embedded as data URIs, no script, no external resource).

Every row of the table says whether granel agrees with the study and, where it does not, the likely
reason; nothing is hidden.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .study import JOP_FORTERRE_POULIQUEN_2006, STUDY

__all__ = ["report_blocks", "numbers_table", "write_markdown", "write_html"]

FIGURES = {
    "01_element.png": "One granular element: the particles whose centres lie in a 2.5d x 8d x 2.5d cell above the slit "
                      "(study fig. 1).",
    "02_maps_cells.png": "mu, phi and |D0| on 2.5d cells at the times shown (study figs. 2 and 3).",
    "03_maps_particles.png": "The same fields, each particle coloured by the value of its cell, as the study draws them.",
    "04_principal_tall-drain.png": "Principal directions on 5d boxes, tall silo drainage: before the flow, during it, "
                                   "after the arrest; and the contact-force network above the slit (study fig. 4, S1-S4).",
    "04_principal_wide-drain.png": "Principal directions on 5d boxes, wide silo drainage (study fig. S2, S4).",
    "04_principal_push.png": "Principal directions on 5d boxes, pushing (study fig. S3, S4); force network above the pusher's edge.",
    "05_phi_I0.png": "phi against |I0| (Frobenius |D0|) for the cells inside the packing during steady flow, with the fit "
                     "(study fig. 5).",
    "05_phi_I0_gamma.png": "phi against |I0| computed with gamma_dot = sqrt(2 D0:D0) instead of |D0|.",
    "06_lagrangian.png": "Lagrangian elements: paths in (phi, mu), and phi against the Hencky strain |E| (study fig. 6).",
    "07_coaxiality.png": "The T0-D0 principal-direction angle on 5d boxes, instantaneous and with a 20-snapshot window, and "
                         "its mean against the |D0| threshold.",
    "08_coaxiality_windows.png": "The mean angle against the window length, and the codirectionality of T0 and D0 as tensors.",
    "09_element_size.png": "Beyond the study: spread of mu, phi and the coaxiality angle, and the fraction of degenerate "
                           "cells, against the element size.",
    "10_lode.png": "Beyond the study: the Lode parameter of the stress, flowing against static cells.",
    "11_mu_I.png": "Beyond the study: mu against the inertial number I, the fitted mu(I) form, its residual, and where "
                   "it fails.",
    "12_steady.png": "The discharge (drains) and the mean speed (push) against time, with the detected steady window and "
                     "the arrest.",
}


def _f(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.3e}"


def _interval(e: dict | None, digits=3) -> str:
    if not e:
        return "n/a"
    if e.get("low") is None or e.get("high") is None:
        return f"{_f(e['value'], digits)} (no interval: too few independent samples)"
    n = e.get("n_independent")
    return f"{_f(e['value'], digits)} [{_f(e['low'], digits)}, {_f(e['high'], digits)}]" + \
        (f" (~{n:.0f} indep.)" if n is not None else "")


def _inside(e: dict | None, value: float) -> bool | None:
    if not e or e.get("low") is None or e.get("high") is None:
        return None
    return e["low"] <= value <= e["high"]


def _verdict(agrees: bool | None, why: str, estimate: dict | None = None) -> str:
    """"agrees" when the study's value lies in granel's interval ("consistent, within a wide interval"
    when that interval is wider than the value itself), else "differs" with the likely reason."""
    if agrees is None:
        return "cannot tell (no interval)"
    if not agrees:
        return f"differs: {why}"
    if estimate and estimate.get("low") is not None and \
            estimate["high"] - estimate["low"] > abs(estimate["value"] or 0.0):
        n = estimate.get("n_independent")
        return (f"consistent, but only within a wide interval ({'~%.0f' % n if n else 'few'} independent samples): "
                "not a test")
    return "agrees"


def _slope_verdict(b: dict, reading: str) -> str:
    if b.get("value") is None:
        return "cannot tell"
    text = f"closer to the reading {reading}"
    if not reading.startswith("phi ="):
        return text
    inside = _inside(b, -0.123)
    if inside is None:
        return text + " (no interval)"
    return text + ("; its slope agrees" if inside else
                   f"; but the interval excludes -0.123 (slope {b['value'] / -0.123:.1f} times the study's): "
                   "small flows, few independent samples, cells near walls and the free surface")


def numbers_table(numbers: dict) -> list[list[str]]:
    """Rows of quantity | study | granel (95 % interval) | verdict | measured on."""
    rows = []
    size = numbers["size"]
    thr = numbers["threshold"]
    small = f"the {size} containers are far smaller than the study's (walls and the free surface are near every cell)"
    for key, f in numbers["flows"].items():
        steady = f.get("steady")
        where = (f"{f['label']}, steady t = {steady['t_start']:.1f}-{steady['t_stop']:.1f} tau "
                 f"({steady['stop'] - steady['start']} frames)") if steady else f"{f['label']}: no steady window"
        if key != "push":
            phi = f.get("bulk_phi")
            agrees = None if phi is None else abs(phi - STUDY["bulk_phi"].value) <= 0.005
            verdict = ("cannot tell (the packing has no bulk region to measure)" if agrees is None else
                       "agrees (within 0.005)" if agrees else
                       "differs: fill protocol (rained and settled frictionless, not poured) and container size")
            rows.append([f"initial bulk phi, {f['label']}", "0.635", _f(phi, 4), verdict,
                         "the settled packing before the flow (one packing, no interval)"])
        mu = f.get("mu_inside")
        if mu:
            lo, hi = STUDY["mu_range"].value
            q05, q95 = mu["q05"]["value"], mu["q95"]["value"]
            if q05 is None or q95 is None:
                verdict = "cannot tell"
            else:
                spread = f"mu is not constant (5-95 % spread {q95 - q05:.2f}): incipient yield fails"
                shifted = [f"{name} {v:.2f} vs {ref:g}" for name, v, ref in (("5 %", q05, lo), ("95 %", q95, hi))
                           if abs(v - ref) > 0.1]
                verdict = (("agrees: " if q95 - q05 >= 0.2 else "differs: ") + spread +
                           (f"; the range differs ({', '.join(shifted)}): {small}" if shifted else ""))
            rows.append([f"mu inside the packing, {f['label']}: 5 %, median, 95 %", "0.2 to 0.6",
                         f"{_interval(mu['q05'])}; {_interval(mu['median'])}; {_interval(mu['q95'])}",
                         verdict, f"2.5d cells with phi > 0.5, {where}"])
            rows.append([f"fraction of cells with mu within 0.05 of 0.6, {f['label']}", "n/a (the study's failure mu)",
                         _f(f.get("near_critical_fraction")), "-", f"2.5d cells with phi > 0.5, {where}"])
        co = f.get("coaxiality")
        if co:
            inst = co["instantaneous"]
            rows.append([f"mean T0-D0 angle, instantaneous, {f['label']}", "about 12 deg", _interval(inst) + " deg",
                         _verdict(_inside(inst, STUDY["coaxiality_instantaneous"].value),
                                  f"noisier least-squares gradients in a small flow; the threshold |D0| > {thr:g}/tau "
                                  "(the study states none)", inst),
                         f"5d boxes, |D0| > {thr:g}/tau, {where}"])
            w20 = co["window20"]
            rows.append([f"mean T0-D0 angle, 20-snapshot window, {f['label']}", "6.7 deg",
                         _interval(w20) + " deg" if w20 else "n/a (steady window shorter than 21 frames)",
                         "-" if not w20 else _verdict(_inside(w20, STUDY["coaxiality_window20"].value),
                                                     "a short steady window and a small flow; threshold", w20),
                         f"5d boxes, overlapping windows, |D0| > {thr:g}/tau, {where}"])
            cd = co["codirectionality"]
            rows.append([f"codirectionality arccos(T0:D0/|T0||D0|), {f['label']}: mean, sd", "not given",
                         f"{_interval(cd['mean'])} deg; sd {_interval(cd['std'])} deg", "-",
                         f"5d boxes, instantaneous, |D0| > {thr:g}/tau, {where}"])
    pooled = numbers.get("pooled")
    if pooled:
        flows = ", ".join(numbers["flows"][k]["label"] for k in numbers["steady_flows"])
        for norm, name in (("frobenius", "|D0| (Frobenius)"), ("gamma_dot", "gamma_dot")):
            fit = pooled["phi_I0"][norm]
            a, b = fit["intercept"], fit["slope"]
            rows.append([f"phi-|I0| fit with {name}: intercept", "0.635", _interval(a),
                         _verdict(_inside(a, 0.635), "the small containers' packings are looser near walls and "
                                  "the free surface", a),
                         f"2.5d cells, phi > 0.5, steady windows of {flows} ({fit['n_cells']} cell-frames)"])
            rows.append([f"phi-|I0| fit with {name}: slope (phi = a + b |I0|)",
                         "-0.123 (reading phi = 0.635 - 0.123 |I0|) or -8.13 (reading |I0| = 0.123 (0.635 - phi))",
                         _interval(b), _slope_verdict(b, fit["reading"]), "as above"])
            second = fit.get("second_reading")
            if second:
                rows.append([f"second reading fitted as written, {name}: |I0| = k (phi_0 - phi), k; phi_0",
                             "0.123; 0.635", f"{_interval(second['k'])}; {_interval(second['phi_0'])}",
                             _verdict(_inside(second["k"], 0.123), "the data do not follow this reading",
                                      second["k"]),
                             "|I0| regressed on phi, same cells"])
        mi = pooled["mu_I"]
        for k in ("mu_s", "mu_2", "I_0"):
            rows.append([f"mu(I) fit: {k}", f"{JOP_FORTERRE_POULIQUEN_2006[k].value:g} (glass beads, Jop et al. "
                         "2006; context only)", _interval(mi["parameters"][k]), "-",
                         f"2.5d cells, phi > 0.5, steady windows of {flows}; rms residual {_f(mi['rms_residual'])}"])
        lode = pooled["lode"]
        rows.append(["Lode parameter b, median (flowing; static)", "not given (an open question)",
                     f"{_f(lode['flowing']['median'])}; {_f(lode['static']['median'])}", "-",
                     f"2.5d cells, phi > 0.5, flowing |D0| > {thr:g}/tau ({lode['flowing']['n']}; "
                     f"{lode['static']['n']} cells)"])
    lag = numbers.get("lagrangian")
    if lag:
        d = lag["dilation_mu"]
        rows.append(["mu at which failing elements start to dilate", "about 0.6",
                     "n/a" if not d else f"{_f(d['value'])} [{_f(d['low'])}, {_f(d['high'])}]",
                     "-" if not d else ("agrees" if d["low"] <= 0.6 <= d["high"] else
                                        "differs: small flows, few tracers, a short flow"),
                     "tracers on a 5d lattice from t = 0, up to the arrest; failing: phi 0.01 below its start; "
                     f"largest 3-snapshot mean mu before that ({d['n'] if d else 0} tracers; interval: bootstrap over "
                     "tracers, which are not independent)"])
        rows.append(["spread of the phi-|E| collapse across flows (sd of binned mean phi)", "collapses sharply",
                     _f(lag["phi_E"]["mean_spread"]), "-", "tracers' phi binned in |E|, mean over bins with 2+ flows"])
    sizes = numbers.get("element_size")
    if sizes:
        good = [r["size"] for r in sizes["sizes"] if r["degenerate_fraction"] is not None and r["degenerate_fraction"] < 0.05]
        rows.append(["smallest element with under 5 % degenerate cells", "3-5 d (claimed)",
                     f"{good[0]:g} d" if good else "none", "-",
                     f"cells s x 8 x s d, {len(sizes['flows'])} flows, a few steady frames each"])
        spreads = [(r["phi"]["std"], r["size"]) for r in sizes["sizes"] if r["phi"]["std"] is not None]
        if spreads:
            best, at = min(spreads)
            rows.append(["element size where phi scatters least (noise falls, gradients grow with size)",
                         "3-5 d (claimed)", f"{at:g} d (sd of phi {best:.3f})",
                         "agrees" if 3.0 <= at <= 5.0 else "differs: small containers, few frames",
                         "as above, cells inside the packing"])
    return rows


def report_blocks(numbers: dict, figures: list[str], stage_times: list[tuple[str, float, bool]]) -> list[tuple]:
    """The report as blocks: ("h1"|"h2"|"p", text), ("table", header, rows), ("img", file, caption)."""
    size = numbers["size"]
    blocks: list[tuple] = [("h1", f"granel: reproduction of Rycroft, Kamrin & Bazant (2009), size {size}")]
    blocks.append(("p", "Three flows simulated with the study's contact law (LAMMPS), each arrested and left to settle; "
                        "measured on 2.5d x 8d x 2.5d cells and 5d x 8d x 5d boxes; Lagrangian elements on a 5d lattice. "
                        "Intervals are 95 % block-bootstrap intervals over frames (blocks of 6 integrated "
                        "autocorrelation times), with the number of independent samples they rest on."))
    flows = []
    for key, f in numbers["flows"].items():
        s = f.get("steady")
        steady = (f"steady from t = {s['t_start']:.1f} to {s['t_stop']:.1f} tau (rate {s['mean_rate']:.3g}, within "
                  f"{100 * s['max_deviation']:.0f} % of its mean; tolerance {100 * s['tolerance']:.0f} %)") if s else \
            "no steady window found (its statistics are left out)"
        flows.append([f["label"], f"{f['n_particles_start']} to {f['n_particles_end']}", f"{f['t_end']:.1f}",
                      f"{f['arrest_time']:g}", steady,
                      f"{f['shown_time']:.1f} (study: {f['study_time']:g})"])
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
    blocks.append(("h2", "Numbers: the study against granel"))
    blocks.append(("table", ["quantity", "study", "granel (95 % interval)", "verdict", "measured on"],
                   numbers_table(numbers)))
    blocks.append(("p", f"Coaxiality counts the boxes with |D0| > {numbers['threshold']:g}/tau; the study gives no "
                        "threshold, so the dependence on it is drawn below (fig. 07) and listed in numbers.json "
                        "(flows.*.coaxiality.by_threshold)."))
    blocks.append(("h2", "Figures"))
    for name in figures:
        blocks.append(("img", name, FIGURES.get(name, name)))
    total = sum(t for _, t, _ in stage_times)
    blocks.append(("h2", "Stage times"))
    blocks.append(("table", ["stage", "seconds", "this run"],
                   [[n, f"{t:.0f}", "reused" if reused else "ran"] for n, t, reused in stage_times] +
                   [["total", f"{total:.0f}", ""]]))
    return blocks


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
