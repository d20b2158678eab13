"""The report's paragraphs beside the numbers table: which reading of each open definition the evidence
favours and why (:func:`readings_paragraphs`), the walls test (:func:`walls_paragraph`) and the container
size series (:func:`size_series_blocks`)."""

from __future__ import annotations

from ..measurement.coaxiality import CoaxialityPlane
from .numbers import Numbers
from .reasons import favoured_reading, fmt, get_path, readings_of, short_text

__all__ = ["readings_paragraphs", "walls_paragraph", "size_series_blocks"]


def _mean_of(numbers: Numbers, name: str) -> list[str]:
    out = []
    for k in numbers.steady_flows:
        co = numbers.flows[k].coaxiality or {}
        e = get_path(readings_of(co), (name, "estimate"))
        if e and e.get("value") is not None:
            out.append(f"{numbers.flows[k].label} {short_text(e)}")
    return out


def readings_paragraphs(numbers: Numbers) -> list[str]:
    """Which reading of each open definition the evidence favours, and why: the study's text and
    figures, and the measurements of this report."""
    numbers = Numbers.of(numbers)
    fav = favoured_reading(numbers)
    thr = numbers.threshold
    paras = []
    favoured = CoaxialityPlane.of(fav["plane"])
    plane = favoured.where.removeprefix("in ")  # e.g. "3D (compressive axes)" or "the x-z plane"
    off = []
    for k in numbers.steady_flows:
        o = get_path(numbers.flows[k], ("coaxiality", "out_of_plane", "instantaneous"))
        if not o:
            continue
        said = []
        for suffix, what in (("", "tensile"), ("_compressive", "compressive")):
            t, d = o.get(f"T0{suffix}") or {}, o.get(f"D0{suffix}") or {}
            if t.get("fraction") is not None and d.get("fraction") is not None:
                said.append(f"{what} axes T0 {100 * t['fraction']:.0f} %, D0 {100 * d['fraction']:.0f} %")
        if said:
            off.append(f"{numbers.flows[k].label}: {', '.join(said)}")
    lode = get_path(numbers, ("pooled", "lode_boxes", "flowing", "median"))
    means = "; ".join(f"{p.short} " + (", ".join(_mean_of(numbers, f"instantaneous_{p}")) or "n/a")
                      for p in CoaxialityPlane)
    paras.append(
        f"Coaxiality, which axes: granel favours {plane}. The study's own words: its mu is "
        "\"(lambda3 - lambda1)/(lambda3 + lambda1)\" with lambda1 < lambda2 < lambda3, positive only when "
        "compression counts positive, so its \"maximal stress eigenvector\" is the most compressive axis; its "
        "fig. 4 draws \"the maximal stress eigenvector ... with the other two eigenvectors\", three axes, the 3D "
        "eigenvectors drawn on the x-z plane, not the two axes of an x-z block; and it compares \"the angular "
        "differential between the maximal eigenvectors\", which with the same sign convention for the "
        "deformation rate pairs the most compressive axes of both (a most compressive stress axis against the "
        "most extensional rate axis would be near 90 deg for a coaxial flow, not the 12 deg it reports). The "
        "study does not say that it projects the axes before taking the angle: the projected reading is what "
        "its drawing shows, the 3D one what it names. The tensile pair and the x-z block are readings of "
        "granel's earlier defaults. What this report measures: the 3D axes leave the x-z plane by more than "
        f"30 deg in {'; '.join(off) or 'n/a'} of the deforming boxes (instantaneous, |D0| > {thr:g}/tau)"
        + (f"; the median Lode parameter of the flowing boxes is {fmt(lode, 2)} (b near 0 makes the least "
           "compressive direction, T0's most tensile, nearly degenerate with the intermediate one, so the "
           "tensile axis is the ill-defined one and the compressive one the study's)" if lode is not None
           else "")
        + ". The mean angle, instantaneous, in each reading: " + means + " deg. All four readings are in the "
        "table, numbers.json and the figures (fig. 04, 07 and 08 in the favoured reading, the files ending "
        "_3d, _3d_compressive, _projected or _xz in the others; fig. 04 draws the compressive 3D and projected "
        "readings as one file).")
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
    pooled = numbers.pooled
    if pooled:
        readings = {norm: pooled["phi_I0"][norm]["reading"] for norm in ("frobenius", "gamma_dot")}
        paras.append(
            "phi-|I0|: the study's printed fit cannot hold as printed; both readings are fitted (phi regressed on "
            "|I0|, and |I0| regressed on phi as the second reading is written). The slope is closer to the "
            f"reading {readings['frobenius']} with the Frobenius |D0| and to {readings['gamma_dot']} with "
            "gamma_dot = sqrt(2 D0:D0); which norm the study used is not stated, and the two differ by sqrt(2) in "
            "|I0|: both are in the table.")
    return paras


def walls_paragraph(numbers: Numbers) -> str | None:
    numbers = Numbers.of(numbers)
    first = next((f.away_from_walls for f in numbers.flows.values() if f.away_from_walls), None)
    if not first:
        return None
    return (f"Walls and the free surface, measured: every headline number is recomputed without the elements "
            f"within {', '.join(f'{d:g}' for d in first['distances'])} d of a boundary ({first['rule']}). The "
            f"table's wall column gives {first['headline']:g}d first, the others after; fig. 13 draws each number "
            "against the distance. A verdict that blames the walls cites this test: where leaving those elements "
            "out does not move the number toward the study's beyond its all-cells interval, the walls "
            "explanation is refuted.")


def size_series_blocks(numbers: Numbers) -> list[tuple]:
    numbers = Numbers.of(numbers)
    series = numbers.size_series
    if not series:
        return [("p", "Container size: no size series in these numbers, so every explanation that appeals to "
                      "the container's size says \"not tested\".")]
    rows = []
    for entry in sorted(series, key=lambda e: e.width):
        f = entry.flows.get("tall-drain")
        mu = (f.mu_inside if f else None) or {}
        co = readings_of((f.coaxiality if f else None) or {})
        rows.append([f"{entry.width:g}", short_text(mu.get("q05")), short_text(mu.get("median")), short_text(mu.get("q95")),
                     short_text(get_path(co, ("instantaneous_xz", "estimate"))),
                     short_text(get_path(co, ("instantaneous_3d", "estimate"))),
                     short_text(get_path(co, ("window20_tensors_overlapping_xz", "estimate"))),
                     short_text(get_path(co, ("window20_tensors_overlapping_3d", "estimate"))),
                     short_text(get_path(f, ("fluidity", "solution", "A")) if f else None),
                     _ratio_text(get_path(f, ("fluidity", "solution")) if f else None)])
    return [("table", ["width (d)", "mu 5 %", "mu median", "mu 95 %", "angle, inst. x-z", "angle, inst. 3D",
                       "angle, window x-z", "angle, window 3D", "fluidity A", "nonlocal / local rms"], rows),
            ("p", "The last two columns: the nonlocal fluidity model fitted on each width (docs/fluidity.md). Its "
                  "effects should weaken as the container widens relative to xi = A d / sqrt(|mu - mu_s|): the "
                  "ratio of its residual to the local law's then rises toward 1.")]


def _ratio_text(fit: dict | None) -> str:
    if not fit or fit.get("rms_nonlocal") is None or not fit.get("rms_local"):
        return "n/a"
    return f"{fit['rms_nonlocal'] / fit['rms_local']:.2f}"
