"""The study's dilation claim read every way its text allows: failing Lagrangian elements "first attain a
value of mu of approximately 0.6 before starting to decrease in packing fraction" (read by eye from
raw 2.5d cells), and only those.

A reading is (smoothing, drop, reference, estimator):

* ``smoothing``: mu raw, or a centred running mean over 3 or 5 snapshots (:data:`SMOOTHINGS`); phi is
  always smoothed over :data:`PHI_SMOOTHING` snapshots to find the fall (a single noisy snapshot is no
  dilation);
* a tracer *fails* once its phi has fallen ``drop`` (:data:`DROPS`) below its ``reference``
  (:data:`REFERENCES`): its value at the start, the random close packing 0.635, or its running maximum;
* the critical mu (:data:`ESTIMATORS`): the largest mu before the fall; the mean mu over
  :data:`CHANGEPOINT_WINDOW` tau before the change point of phi(t) (a flat-then-falling hinge fitted
  by least squares); the apex of the (phi, mu) path (its point farthest from the chord between the
  path's ends, each axis scaled by its range: the knee of "up in mu, then down in phi").

For each reading: the median, the quartiles and the 90 % point of the failing tracers' critical mu, a
bootstrap interval of the median (over tracers), with and without the failures during the start-up
(before the steady window) and the tracers near a side wall or the base; and the converse, the peak mu
of the tracers that never fail. Kernels take arrays (tracers, times) and return arrays; the study's
wiring is :func:`dilation_readings`.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np

from .records import finite_or_none

__all__ = ["SMOOTHINGS", "DROPS", "REFERENCES", "ESTIMATORS", "PHI_SMOOTHING", "CHANGEPOINT_WINDOW",
           "DEFAULT_READING", "NEAR_BOUNDARY", "RANDOM_CLOSE", "reading_key", "running_mean", "failure_index",
           "critical_mu", "changepoint_index", "apex_index", "dilation_readings", "summary", "tracer_inputs", "flow_inputs",
           "lagrangian", "DILATION_DROP", "tracer_sampling", "MAX_TRACER_STEP",
           "sampling_text"]

SMOOTHINGS = (1, 3, 5)
DROPS = (0.005, 0.01, 0.02)
REFERENCES = ("start", "random_close", "running_max")
ESTIMATORS = ("max_before", "changepoint", "apex")
#: snapshots of phi's running mean that find the fall
PHI_SMOOTHING = 3
#: tau: the change-point estimator averages mu over this long before the change point
CHANGEPOINT_WINDOW = 1.0
#: the random close packing fraction a "from 0.635" reading falls from
RANDOM_CLOSE = 0.635
#: d: a tracer is near a boundary when it comes this close to a side wall or the base before it fails
NEAR_BOUNDARY = 5.0
#: a tracer fails (dilates) once its phi has fallen this far below its value at the start (the headline)
DILATION_DROP = 0.01
#: granel's reading before the family (kept as the headline): mu over 3 snapshots, a fall of 0.01 from
#: the start, the largest mu before it
DEFAULT_READING = (3, 0.01, "start", "max_before")


def reading_key(smoothing: int, drop: float, reference: str, estimator: str) -> str:
    """The key of a reading in numbers.json, e.g. ``mu3_drop0.01_start_max_before``."""
    return f"mu{smoothing}_drop{drop:g}_{reference}_{estimator}"


def running_mean(a: np.ndarray, n: int) -> np.ndarray:
    """Centred running mean over ``n`` snapshots along the last axis, NaN-aware (the finite values in
    each window; NaN where none), the ends over the shorter windows that fit."""
    a = np.asarray(a, dtype=np.float64)
    if n <= 1:
        return a.copy()
    half = n // 2
    finite = np.isfinite(a)
    values = np.where(finite, a, 0.0)
    pad = [(0, 0)] * (a.ndim - 1) + [(half, half)]
    cs = np.cumsum(np.pad(values, pad), axis=-1)
    cn = np.cumsum(np.pad(finite.astype(float), pad), axis=-1)
    zero = np.zeros(a.shape[:-1] + (1,))
    cs, cn = np.concatenate([zero, cs], -1), np.concatenate([zero, cn], -1)
    total = cs[..., n:] - cs[..., :-n]
    count = cn[..., n:] - cn[..., :-n]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.where(count > 0, count, 1.0), np.nan)


def failure_index(phi: np.ndarray, drop: float, reference: str) -> np.ndarray:
    """(tracers,) the first snapshot at which phi (already smoothed) lies ``drop`` below the reference
    (its first finite value, :data:`RANDOM_CLOSE`, or its running maximum) after an earlier snapshot at
    or above it; -1 where it never does (a tracer below the reference from its first snapshot has no
    history before a fall)."""
    phi = np.asarray(phi, dtype=np.float64)
    if reference == "start":
        first = np.argmax(np.isfinite(phi), axis=1)
        ref = np.take_along_axis(phi, first[:, None], axis=1)
    elif reference == "random_close":
        ref = np.full((phi.shape[0], 1), RANDOM_CLOSE)
    elif reference == "running_max":
        ref = np.fmax.accumulate(np.where(np.isfinite(phi), phi, -np.inf), axis=1)
    else:
        raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")
    with np.errstate(invalid="ignore"):
        below = np.isfinite(phi) & (phi < ref - drop)
        above = np.isfinite(phi) & (phi >= ref - drop)
    # a fall is a crossing: below after having been above (a tracer that starts below 0.635 - drop has
    # not fallen from it)
    was_above = np.concatenate([np.zeros((phi.shape[0], 1), bool), np.logical_or.accumulate(above, axis=1)[:, :-1]],
                               axis=1)
    fallen = below & was_above
    return np.where(fallen.any(axis=1), np.argmax(fallen, axis=1), -1)


def changepoint_index(t: np.ndarray, phi: np.ndarray, last: int) -> int:
    """The change point of one tracer's phi(t) up to snapshot ``last``: the hinge time t_c (a snapshot)
    minimising the squared residual of phi = a + b max(0, t - t_c), b <= 0, over the finite samples up
    to ``last`` (closed-form least squares at every candidate); -1 with fewer than 4 of them."""
    ok = np.flatnonzero(np.isfinite(phi[: last + 1]))
    if ok.size < 4:
        return -1
    tt, pp = t[ok], phi[ok]
    cand = ok[1:-1]
    h = np.maximum(0.0, tt[None, :] - t[cand][:, None])  # (candidates, points)
    n = float(tt.size)
    sh, shh, shp = h.sum(1), (h * h).sum(1), (h * pp).sum(1)
    sp, spp = pp.sum(), (pp * pp).sum()
    det = n * shh - sh * sh
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(det > 0, (n * shp - sh * sp) / np.where(det > 0, det, 1.0), np.nan)
    a = (sp - b * sh) / n
    sse = spp - a * sp - b * shp
    sse = np.where(np.isfinite(b) & (b <= 0), sse, np.inf)
    if not np.isfinite(sse).any():
        return -1
    return int(cand[np.argmin(sse)])


def apex_index(phi: np.ndarray, mu: np.ndarray) -> int:
    """The apex of one tracer's (phi, mu) path: the finite point farthest from the chord between the
    path's first and last finite points, each axis scaled by its range; -1 with fewer than 3 points."""
    ok = np.flatnonzero(np.isfinite(phi) & np.isfinite(mu))
    if ok.size < 3:
        return -1
    p, m = phi[ok], mu[ok]
    sp, sm = np.ptp(p) or 1.0, np.ptp(m) or 1.0
    p, m = (p - p[0]) / sp, (m - m[0]) / sm
    ex, ez = p[-1], m[-1]
    norm = math.hypot(ex, ez)
    if norm == 0:
        return int(ok[np.argmax(m)])
    dist = np.abs(ex * m - ez * p) / norm
    return int(ok[np.argmax(dist)])


def critical_mu(t: np.ndarray, phi: np.ndarray, mu: np.ndarray, fall: np.ndarray, estimator: str,
                cache: dict | None = None) -> np.ndarray:
    """(tracers,) the critical mu of each failing tracer (``fall`` >= 0, from :func:`failure_index`), NaN
    for the others: the largest mu up to the fall, the mean mu over :data:`CHANGEPOINT_WINDOW` before
    the change point of phi (sought up to the fall), or mu at the apex of the whole (phi, mu) path (the
    path turns after the fall). ``cache``: a dict kept between calls on the same phi, for the change
    points (keyed by tracer and fall) and apexes (keyed by tracer and ``id(mu)``)."""
    cache = {} if cache is None else cache
    out = np.full(phi.shape[0], np.nan)
    for e in np.flatnonzero(fall >= 0):
        k = int(fall[e])
        if estimator == "max_before":
            seg = mu[e, : k + 1]
            out[e] = np.nanmax(seg) if np.isfinite(seg).any() else np.nan
        elif estimator == "changepoint":
            c = cache.get(("c", e, k))
            if c is None:
                c = cache[("c", e, k)] = changepoint_index(t, phi[e], k)
            if c < 0:
                continue
            sel = (t >= t[c] - CHANGEPOINT_WINDOW - 1e-9) & (t <= t[c] + 1e-9) & np.isfinite(mu[e])
            out[e] = float(np.mean(mu[e, sel])) if sel.any() else np.nan
        elif estimator == "apex":
            a = cache.get(("a", e, id(mu)))
            if a is None:
                a = cache[("a", e, id(mu))] = apex_index(phi[e], mu[e])
            out[e] = mu[e, a] if a >= 0 else np.nan
        else:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    return out


def summary(values: np.ndarray, n_boot: int = 1000, seed: int = 0, reference: float | None = None) -> dict:
    """Median, quartiles and 90 % point of the finite ``values``, a percentile-bootstrap 95 % interval
    of the median (over the values, which are not independent: a lower bound on the width), and where
    ``reference`` is given whether it lies in that interval."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    out = {"n": int(v.size), "median": None, "low": None, "high": None, "q25": None, "q75": None, "q90": None}
    if v.size == 0:
        return out
    out.update(median=float(np.median(v)), q25=float(np.quantile(v, 0.25)), q75=float(np.quantile(v, 0.75)),
               q90=float(np.quantile(v, 0.9)))
    if v.size >= 2:
        rng = np.random.default_rng(seed)
        boots = np.median(rng.choice(v, (n_boot, v.size)), axis=1)
        out.update(low=float(np.quantile(boots, 0.025)), high=float(np.quantile(boots, 0.975)))
        if reference is not None:
            out["inside"] = bool(out["low"] <= reference <= out["high"])
    return out


def tracer_inputs(history, walls: tuple[float, float], base, startup_end: float | None,
                  arrest_time: float) -> dict:
    """The input of :func:`dilation_readings` for one flow's tracer histories (restricted to the
    material, :func:`granel.study.analysis.material_tracers`): the snapshots before the arrest, raw phi
    and mu, and ``near``: within :data:`NEAR_BOUNDARY` d of a side wall (x = ``walls``) or the base
    (z = ``base``, a number or one per snapshot of the history) at that snapshot."""
    t = history.time.values
    before = t < arrest_time - 1e-9
    x, z = history.x.values[:, before], history.z.values[:, before]
    base = np.broadcast_to(np.asarray(base, float), t.shape)[before]
    near = (np.minimum(x - walls[0], walls[1] - x) < NEAR_BOUNDARY) | (z - base[None, :] < NEAR_BOUNDARY)
    return {"t": t[before], "phi": history.phi.values[:, before], "mu": history.mu.values[:, before],
            "startup_end": startup_end, "near": near & np.isfinite(x)}


def flow_inputs(flow, history, steady, arrest_time: float) -> dict:
    """:func:`tracer_inputs` of a study flow (:class:`granel.study.products.FlowData`): its side walls
    and base (:func:`granel.study.boundaries.flow_boundaries`, the base interpolated to the tracers'
    times), the start-up ending where the steady window starts (``steady``: the numbers' record, or
    None)."""
    from .boundaries import flow_boundaries

    walls, base = flow_boundaries(flow, flow.cells, arrest_time)
    base_t = np.interp(history.time.values, flow.cells.time.values, np.asarray(base, float))
    return tracer_inputs(history, (float(walls[0]), float(walls[1])), base_t,
                         steady.t_start if steady else None, arrest_time)


#: the subsets of failing tracers each reading is summarised over
SUBSETS = ("all", "no_startup", "away", "no_startup_away")


def dilation_readings(flows: dict, reference: float, n_boot: int = 1000) -> dict:
    """Every reading of the dilation claim over the tracers of several flows.

    ``flows``: key -> dict with ``t`` (times, tau), ``phi`` and ``mu`` (tracers, times, raw, NaN where
    the tracer is not in the material), ``startup_end`` (tau: a failure before it is one of the
    start-up; None: no steady window, no failure counts as start-up) and ``near`` (tracers, times: the
    tracer within :data:`NEAR_BOUNDARY` of a side wall or the base). ``reference``: the study's
    critical mu (0.6). Returns {"readings": {key: {subset: summary, "converse": ..., "per_flow": ...}},
    "default": key, "spread": ...}."""
    prepared = {}
    for key, f in flows.items():
        phi_s = running_mean(f["phi"], PHI_SMOOTHING)
        prepared[key] = (np.asarray(f["t"], float), phi_s, {s: running_mean(f["mu"], s) for s in SMOOTHINGS},
                         f.get("startup_end"), np.asarray(f["near"], bool), {})
    readings = {}
    for smoothing, drop, ref_name, estimator in itertools.product(SMOOTHINGS, DROPS, REFERENCES, ESTIMATORS):
        pools = {s: [] for s in SUBSETS}
        never, per_flow = [], {}
        for key, (t, phi_s, mus, startup_end, near, cache) in prepared.items():
            mu = mus[smoothing]
            fall = failure_index(phi_s, drop, ref_name)
            crit = critical_mu(t, phi_s, mu, fall, estimator, cache)
            failing = fall >= 0
            startup = failing & (startup_end is not None) & \
                (t[np.maximum(fall, 0)] < (startup_end if startup_end is not None else -np.inf))
            upto = np.arange(t.size)[None, :] <= np.where(failing, fall, t.size - 1)[:, None]
            was_near = np.any(near & upto, axis=1)
            masks = {"all": failing, "no_startup": failing & ~startup, "away": failing & ~was_near,
                     "no_startup_away": failing & ~startup & ~was_near}
            for s in SUBSETS:
                pools[s].append(crit[masks[s] & np.isfinite(crit)])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a tracer with no finite mu
                peak = np.nanmax(np.where(np.isfinite(mu), mu, -np.inf), axis=1)
            alive = np.isfinite(phi_s).sum(axis=1) >= 3
            never.append(peak[~failing & alive & np.isfinite(peak)])
            per_flow[key] = {"failing": int(failing.sum()), "tracers": int(phi_s.shape[0]),
                             "median": finite_or_none(np.nanmedian(crit[failing])) if np.isfinite(crit[failing]).any() else None}
        rec = {s: summary(np.concatenate(pools[s]), n_boot=n_boot, reference=reference) for s in SUBSETS}
        peaks = np.concatenate(never) if never else np.array([])
        critical = rec["all"]["median"]
        rec["converse"] = {**summary(peaks, n_boot=n_boot),
                           "above_failing_median": (finite_or_none(np.mean(peaks > critical))
                                                    if peaks.size and critical is not None else None),
                           "above_reference": finite_or_none(np.mean(peaks > reference)) if peaks.size else None}
        rec["per_flow"] = per_flow
        readings[reading_key(smoothing, drop, ref_name, estimator)] = rec
    return {"readings": readings, "default": reading_key(*DEFAULT_READING), "reference": reference,
            "spread": _spread(readings, reference),
            "definition": {"smoothings": list(SMOOTHINGS), "drops": list(DROPS), "references": list(REFERENCES),
                           "estimators": list(ESTIMATORS), "phi_smoothing": PHI_SMOOTHING,
                           "changepoint_window": CHANGEPOINT_WINDOW, "near_boundary": NEAR_BOUNDARY}}


def _spread(readings: dict, reference: float) -> dict:
    """Across the readings, per estimator and in all: the range of the medians, the upper quartiles and
    the 90 % points, and the readings whose interval holds the reference."""
    out = {}
    for estimator in ESTIMATORS + ("all",):
        recs = {k: r["all"] for k, r in readings.items() if estimator == "all" or k.endswith(f"_{estimator}")}
        med = [r["median"] for r in recs.values() if r["median"] is not None]
        q75 = [r["q75"] for r in recs.values() if r["q75"] is not None]
        q90 = [r["q90"] for r in recs.values() if r["q90"] is not None]
        inside = sorted(k for k, r in recs.items() if r.get("inside"))
        out[estimator] = {"n_readings": len(recs), "with_failures": len(med),
                          "median": [min(med), max(med)] if med else None,
                          "q75": [min(q75), max(q75)] if q75 else None, "q90": [min(q90), max(q90)] if q90 else None,
                          "reference_inside": inside}
    return out




#: d: the tracers are advected through the 2.5d cells' velocities between snapshots; a step longer than
#: half a cell (in the 95th percentile of the tracers' steps) skips the velocity's variation, and the
#: element's history is not resolved
MAX_TRACER_STEP = 1.25


def tracer_sampling(x: np.ndarray, z: np.ndarray, t: np.ndarray) -> dict:
    """Whether the snapshots are close enough for tracers: the 95th percentile and the largest of the
    tracers' displacements (d) between consecutive snapshots, against :data:`MAX_TRACER_STEP`."""
    step = np.hypot(np.diff(x, axis=1), np.diff(z, axis=1))
    step = step[np.isfinite(step)]
    dt = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    if step.size == 0:
        return {"dt": finite_or_none(dt), "step_q95": None, "step_max": None, "limit": MAX_TRACER_STEP, "ok": True}
    q95 = float(np.quantile(step, 0.95))
    return {"dt": finite_or_none(dt), "step_q95": q95, "step_max": float(step.max()), "limit": MAX_TRACER_STEP,
            "ok": q95 <= MAX_TRACER_STEP}


def sampling_text(lagrangian: dict) -> str | None:
    """Why the tracers are not resolved, where the snapshots are too far apart; None where they are."""
    bad = {k: v for k, v in (lagrangian.get("sampling") or {}).items() if not v["ok"]}
    if not bad:
        return None
    return ("snapshots too far apart for tracers: " + "; ".join(
        f"{k}: 95 % of the steps {_fmt(v['step_q95'])} d (largest {_fmt(v['step_max'])} d) between snapshots "
        f"{_fmt(v['dt'])} tau apart" for k, v in bad.items())
        + f", above half a 2.5d cell ({bad[next(iter(bad))]['limit']:g} d); write snapshots more often")


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def lagrangian(tracers: dict, arrest_time: float) -> dict:
    """Dilation mu of failing elements in the headline reading (:data:`DEFAULT_READING`), and the spread of
    the phi-|E| collapse across flows, from histories already restricted to the material
    (:func:`granel.study.analysis.material_tracers`)."""
    peaks, per_flow = [], {}
    curves, sampling = {}, {}
    edges = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0])
    for key, history in tracers.items():
        t = history.time.values
        before = t < arrest_time - 1e-9
        sampling[key] = tracer_sampling(history.x.values[:, before], history.z.values[:, before], t[before])
        # 3-snapshot running means (a fluctuation is not a fall), over the whole history, then cut at the arrest
        smooth = lambda name: running_mean(history[name].values, PHI_SMOOTHING)[:, before]  # noqa: E731
        phi, mu = smooth("phi"), smooth("mu")
        # the headline reading of the family: a fall of DILATION_DROP from the start, the largest mu before it;
        # a tracer needs 3 samples and a first one in the material
        fall = failure_index(phi, DILATION_DROP, "start")
        fall = np.where((np.isfinite(phi).sum(axis=1) >= 3) & np.isfinite(phi[:, 0]), fall, -1)
        crit = critical_mu(t[before], phi, mu, fall, "max_before")
        flow_peaks = [float(v) for v in crit[np.isfinite(crit)]]
        per_flow[key] = {"failing": len(flow_peaks), "tracers": int(phi.shape[0]),
                         "median_dilation_mu": finite_or_none(np.median(flow_peaks)) if flow_peaks else None}
        peaks += flow_peaks
        e_norm = history.E_norm.values[:, before].ravel()
        phis = history.phi.values[:, before].ravel()
        ok = np.isfinite(e_norm) & np.isfinite(phis)
        means = []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = ok & (e_norm >= a) & (e_norm < b)
            means.append(float(np.mean(phis[sel])) if sel.sum() >= 5 else np.nan)
        curves[key] = means
    table = np.array(list(curves.values()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bin no flow reaches: NaN, left out below
        spread = np.nanstd(table, axis=0) if table.size else np.array([])
    counted = np.sum(np.isfinite(table), axis=0) >= 2 if table.size else np.array([], bool)
    dilation = None
    if len(peaks) >= 2:
        rng = np.random.default_rng(0)
        boots = [np.median(rng.choice(peaks, len(peaks))) for _ in range(1000)]
        dilation = {"value": float(np.median(peaks)), "low": float(np.quantile(boots, 0.025)),
                    "high": float(np.quantile(boots, 0.975)), "n": len(peaks)}
    return {"dilation_mu": dilation, "per_flow": per_flow, "sampling": sampling,
            "sampling_ok": all(v["ok"] for v in sampling.values()),
            "phi_E": {"E_edges": edges.tolist(), "mean_phi": {k: [finite_or_none(v) for v in c] for k, c in curves.items()},
                      "spread_across_flows": [finite_or_none(s) if c else None for s, c in zip(spread, counted)],
                      "mean_spread": finite_or_none(np.nanmean(spread[counted])) if counted.any() else None}}
