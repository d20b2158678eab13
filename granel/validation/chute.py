"""An inclined chute measured on a run: when its flow became steady, and over the steady window, depth by
depth, the exact momentum balance (the stress ratio against tan(theta), the normal stress against the
weight above), the packing fraction, the velocity profile and its Bagnold fit, and the chute's point of
mu(I), each with a block-bootstrap interval over the frames (:mod:`.chute_profiles` holds the kernels).

    from granel.validation import chute_of_run
    with granel.load("chute.h5") as run:
        chute = chute_of_run(run)         # the scenario the run was simulated with gives theta and the base
    chute.ratio[k]                        # slab k's T_zx / -T_zz: an Estimate, to hold tan(theta)

Steady: the layer's mean velocity along the flow and its kinetic energy per particle are each constant
within :data:`STEADY_TOLERANCE` over a window (:func:`granel.statistics.steady.steady_window`); the window
is where both are. The analysis uses it by default, else the second half of the flow (and says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..statistics.intervals import Estimate, block_bootstrap_sums
from ..statistics.steady import REST_SPEED, at_rest, last_share, steady_window
from .records import estimate_record, scenario_of_run
from .chute_profiles import (SLAB_DZ, acceleration_ratio, bagnold_fit, frame_slab_sums, half_phi_height,
                             profile_statistics, slab_edges)

__all__ = ["ChuteRecord", "chute_of_run", "steady_flow", "flow_regime", "STEADY_TOLERANCE", "BASE_MARGIN",
           "TOP_MARGIN", "ARREST_SPEED"]

STEADY_TOLERANCE = 0.05  #: relative: the mean velocity and kinetic energy stay within it over the window
BASE_MARGIN = 1.0  #: d above the rough base where "away from the base" begins (the balance's check, the fits)
TOP_MARGIN = 2.0  #: d below the free surface where "away from the surface" ends
#: Silbert et al. 2001 found the Bagnold form below the top 5-8 layers: the fit keeps this far from the surface
BAGNOLD_TOP_MARGIN = 3.0
N_BOOT = 1000
#: d/tau: a layer whose mean velocity over the flow's last tenth is below this has stopped
ARREST_SPEED = REST_SPEED


@dataclass
class ChuteRecord:
    """A chute run's steady flow over ``window`` (tau): per slab (centres ``z``, d) Estimates of the
    ``ratio`` T_zx / -T_zz, ``normal`` -T_zz / weight (the contact stress's arms spread along their length,
    the method-of-planes reading; ``ratio_centre``, ``normal_centre``: granel's element stress), ``phi``
    and ``vx`` (d/tau); ``weight`` (the normal stress the balance asks for, m g / d^2, of the whole
    window); ``checked``: the slabs away from the base and the
    surface; the Bagnold fit (``alpha``: the exponent fitted, ``bagnold_A``: the coefficient at 3/2,
    ``bagnold_rms`` its rms residual in d/tau and ``bagnold_vs`` its slip velocity, on the slabs
    ``fitted``); the bulk's ``inertial`` number I
    and ``phi_bulk``; ``steady``: the steady window found (None: none, the window is the flow's second half)."""

    angle: float
    z: np.ndarray
    ratio: list
    normal: list
    phi: list
    vx: list
    weight: np.ndarray
    checked: np.ndarray
    fitted: np.ndarray
    alpha: Estimate
    bagnold_A: Estimate
    bagnold_rms: float
    inertial: Estimate
    phi_bulk: Estimate
    base: float
    height: float
    window: tuple[float, float]
    n_frames: int
    steady: object = None
    kinetic_share: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: per slab, what the ratio loses to the layer speeding up over the window (:func:`acceleration_ratio`)
    unsteady: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: "steady", "unsteady" or "arrested" (:func:`flow_regime`), and the mean velocity over the last tenth
    regime: str = ""
    final_speed: float = math.nan
    bagnold_vs: float = math.nan
    #: the same ratio and normal stress with granel's element stress (arms in the slab of their centre)
    ratio_centre: list = field(default_factory=list)
    normal_centre: list = field(default_factory=list)

    @property
    def tan(self) -> float:
        return math.tan(math.radians(self.angle))

    @property
    def target(self) -> np.ndarray:
        """(n_slabs,) what the ratio T_zx / -T_zz equals by the balance: tan(theta) less what the layer's
        measured acceleration takes (:attr:`unsteady`)."""
        return self.tan - (self.unsteady if len(self.unsteady) else np.zeros(len(self.z)))

    def to_dict(self) -> dict:
        est = estimate_record
        return {"angle": self.angle, "tan": self.tan, "z": self.z.tolist(), "ratio": [est(e) for e in self.ratio],
                "normal": [est(e) for e in self.normal], "phi": [est(e) for e in self.phi],
                "vx": [est(e) for e in self.vx], "weight": self.weight.tolist(), "checked": self.checked.tolist(),
                "fitted": self.fitted.tolist(), "alpha": est(self.alpha), "bagnold_A": est(self.bagnold_A),
                "bagnold_rms": self.bagnold_rms, "bagnold_vs": self.bagnold_vs, "inertial": est(self.inertial), "phi_bulk": est(self.phi_bulk),
                "base": self.base, "height": self.height, "window": list(self.window), "n_frames": self.n_frames,
                "steady": None if self.steady is None else {"t_start": self.steady.t_start,
                                                            "t_stop": self.steady.t_stop},
                "kinetic_share": self.kinetic_share.tolist(), "unsteady": self.unsteady.tolist(),
                "regime": self.regime, "final_speed": self.final_speed,
                "ratio_centre": [est(e) for e in self.ratio_centre],
                "normal_centre": [est(e) for e in self.normal_centre]}


def _scenario_of(run, scenario):
    return scenario_of_run(run, scenario, "chute", "chute", "angle and rough base", "chute_of_run", "inclined-chute")


def steady_flow(times, mean_vx, kinetic, tolerance: float = STEADY_TOLERANCE, window: int = 10):
    """The steady window of a chute (:class:`granel.statistics.steady.SteadyWindow` of the mean velocity,
    cut to where the kinetic energy is steady too), or None where either never is."""
    a = steady_window(times, mean_vx, tolerance=tolerance, window=window, cumulative=False)
    b = steady_window(times, kinetic, tolerance=tolerance, window=window, cumulative=False)
    if a is None or b is None or max(a.start, b.start) >= min(a.stop, b.stop) - 2 * window:
        return None
    from dataclasses import replace

    start, stop = max(a.start, b.start), min(a.stop, b.stop)
    return replace(a, start=start, stop=stop, t_start=float(times[start]), t_stop=float(times[stop - 1]))


def flow_regime(times, mean_vx, steady) -> str:
    """"arrested" (the mean velocity over the last tenth of the flow below :data:`ARREST_SPEED`), "steady" (a
    steady window that lasts into the flow's last fifth), or "unsteady" (neither: still speeding up, or
    slowing)."""
    times = np.asarray(times, float)
    if at_rest(times, mean_vx, ARREST_SPEED):
        return "arrested"
    if steady is not None and steady.t_stop >= times[0] + 0.8 * (times[-1] - times[0]):
        return "steady"
    return "unsteady"


def _layer_series(run, frames, base: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of ``frames``, the mean v_x (d/tau) and the kinetic energy per particle (m g d) of the
    particles above the rough base (centres above ``base``)."""
    mean_vx, kinetic = [], []
    for k in frames:
        f = run[int(k)]
        mobile = f.x[:, 2] > base
        mean_vx.append(float(np.mean(f.v[mobile, 0])) if mobile.any() else np.nan)
        kinetic.append(float(0.5 * np.sum(f.mass[mobile, None] * f.v[mobile] ** 2) / max(mobile.sum(), 1)))
    return np.asarray(mean_vx), np.asarray(kinetic)


def chute_of_run(run, scenario=None, window: tuple[float, float] | None = None, *, dz: float = SLAB_DZ,
                 n_boot: int = N_BOOT, level: float = 0.95) -> ChuteRecord:
    """The steady chute flow of ``run`` (an inclined-chute run granel simulated, or any run with
    ``scenario``) over ``window`` (tau; default the steady window, else the flow's second half)."""
    scenario = _scenario_of(run, scenario)
    g, m = scenario.geometry, scenario.material
    times = np.asarray(run.times if hasattr(run, "times") else [f.time for f in run], dtype=float)
    arrest = float(scenario.flow_protocol().arrest_at(scenario))
    flowing = np.flatnonzero((times >= 0) & (times <= arrest + 1e-9))
    if len(flowing) < 8:
        raise InputError(f"chute: the run has {len(flowing)} frames of flow; at least 8 are needed")
    base = float(g.rough_layer)
    mean_vx, kinetic = _layer_series(run, flowing, base)
    steady = steady_flow(times[flowing], mean_vx, kinetic)
    regime = flow_regime(times[flowing], mean_vx, steady)
    final_speed = float(np.nanmean(mean_vx[last_share(times[flowing])]))
    if window is None:
        window = (steady.t_start, steady.t_stop) if steady else (0.5 * float(times[flowing[-1]]),
                                                                 float(times[flowing[-1]]))
    elif window[0] < -1e-9 or window[1] > arrest + 1e-9:
        raise InputError(f"chute: the window {window[0]:g}-{window[1]:g} tau reaches beyond the flow, 0 to "
                         f"{min(arrest, float(times.max())):g} tau")
    picked = flowing[(times[flowing] >= window[0] - 1e-9) & (times[flowing] <= window[1] + 1e-9)]
    if len(picked) < 8:
        raise InputError(f"chute: {len(picked)} frames in the window {window[0]:g}-{window[1]:g} tau; at least 8 are "
                         "needed (a longer window or more frequent snapshots)")
    first = run[int(picked[0])]
    edges = slab_edges(float(np.max(first.x[:, 2] + first.radius)) + 2.0, dz)
    sums = np.stack([frame_slab_sums(run[int(k)], edges) for k in picked])  # (n_frames, n_slabs, columns)
    box = first.box
    area = float((box.hi[0] - box.lo[0]) * (box.hi[1] - box.lo[1]))
    z = 0.5 * (edges[1:] + edges[:-1])
    whole = profile_statistics(sums.sum(axis=0), g.angle, area)
    phi_whole = whole["phi"]
    inside = (z > base + BASE_MARGIN)
    rough_bulk = float(np.nanmedian(phi_whole[inside])) if inside.any() else float("nan")
    height = half_phi_height(z, phi_whole, rough_bulk)
    if not math.isfinite(height):
        raise InputError("chute: no free surface found in the time-averaged packing fraction")
    checked = (z - 0.5 * dz >= base + BASE_MARGIN) & (z + 0.5 * dz <= height - TOP_MARGIN)
    fitted = (z - 0.5 * dz >= base + BASE_MARGIN) & (z + 0.5 * dz <= height - BAGNOLD_TOP_MARGIN)
    if fitted.sum() < 3:  # a thin layer: the fit keeps the checked slabs
        fitted = checked.copy()
    n = len(z)
    density = float(m.density)

    def statistic(totals):  # (k, n_slabs, columns) -> per slab ratio, normal, phi, vx; then the fits
        p = profile_statistics(totals, g.angle, area)
        vx = p["v"][..., 0]
        if fitted.sum() >= 3:
            alpha, a15, _, _ = bagnold_fit(z[fitted], vx[:, fitted], base, height)
        else:
            alpha = a15 = np.full(len(totals), np.nan)
        rate = np.gradient(vx, z, axis=1)
        pressure = -p["T"][..., 2, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            inertial = rate * m.diameter / np.sqrt(pressure / density)
        bulk_i = np.nanmean(np.where(checked, inertial, np.nan), axis=1)
        bulk_phi = np.nanmean(np.where(checked, p["phi"], np.nan), axis=1)
        return (tuple(p["ratio"][:, s] for s in range(n)) + tuple(p["normal"][:, s] for s in range(n))
                + tuple(p["phi"][:, s] for s in range(n)) + tuple(vx[:, s] for s in range(n))
                + (alpha, a15, bulk_i, bulk_phi)
                + tuple(p["ratio_centre"][:, s] for s in range(n)) + tuple(p["normal_centre"][:, s] for s in range(n)))

    # the resamples' blocks: for the velocities, phi and the fits, on the series of each frame's mean
    # velocity along the flow; for the balance, on each frame's stress ratio over the checked slabs (the
    # stresses decorrelate within a few frames, the layer's speed over tens)
    mobile_slabs = z > base
    import warnings

    def per_frame(slabs):  # each frame's profile statistics over ``slabs`` summed, as one slab
        return profile_statistics(sums[:, slabs].sum(axis=1, keepdims=True), g.angle, area)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # empty slabs above the surface: NaN, as they are
        frame_mv = np.nan_to_num(per_frame(mobile_slabs)["v"][:, 0, 0])
        est = block_bootstrap_sums(frame_mv, sums, statistic, n_boot=n_boot, level=level)
        frame_ratio = np.nan_to_num(per_frame(checked if checked.any() else mobile_slabs)["ratio"][:, 0])
        balance = block_bootstrap_sums(frame_ratio, sums, statistic, n_boot=n_boot, level=level)
    for lo, hi in ((0, 2 * n), (4 * n + 4, 6 * n + 4)):  # ratio, normal; their centre readings
        est[lo:hi] = balance[lo:hi]
    if fitted.sum() >= 3:
        _, _, (vs,), (rms,) = bagnold_fit(z[fitted], whole["v"][None, fitted, 0], base, height)
    else:
        vs = rms = math.nan
    t = whole["T"]
    with np.errstate(invalid="ignore", divide="ignore"):
        share = whole["T_kinetic"][:, 2, 2] / t[:, 2, 2]
    return ChuteRecord(angle=float(g.angle), z=z, ratio=est[:n], normal=est[n:2 * n], phi=est[2 * n:3 * n],
                       vx=est[3 * n:4 * n], weight=np.asarray(whole["weight"]), checked=checked, fitted=fitted,
                       alpha=est[4 * n], bagnold_A=est[4 * n + 1], bagnold_rms=float(rms), inertial=est[4 * n + 2],
                       phi_bulk=est[4 * n + 3], base=base, height=height,
                       window=(float(times[picked[0]]), float(times[picked[-1]])), n_frames=len(picked),
                       steady=steady, kinetic_share=np.asarray(share),
                       unsteady=acceleration_ratio(times[picked], sums, g.angle),
                       ratio_centre=est[4 * n + 4:5 * n + 4], normal_centre=est[5 * n + 4:6 * n + 4],
                       regime=regime, final_speed=final_speed, bagnold_vs=float(vs))
