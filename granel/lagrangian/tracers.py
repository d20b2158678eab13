"""Lagrangian granular elements: tracers advected with the measured flow, their fields and their strain.

docs/physics.md, "Lagrangian granular elements". Tracers start on a lattice in
the x-z plane (default spacing 5d) at a chosen snapshot, inside the packing
(phi > ``min_phi`` in their cell). Between snapshots t_k and t_k+1 they are
advected with the cell-average velocity v0, bilinearly interpolated in x-z
from the grid of cell centres, by Heun's second-order scheme

    x* = x + dt v0(x, t_k),    x_k+1 = x + dt/2 [v0(x, t_k) + v0(x*, t_k+1)].

A tracer ends (``alive`` false from then on, its history kept) when it
reaches a place where v0 is not measured: out of the packing through the free
surface, through the orifice, or off the grid.

Along each tracer the measured fields are interpolated bilinearly at every
snapshot (over the cell centres whose values are finite), optionally
averaged over a centred window of snapshots first.

Strain: at the start the particles whose centres lie in the 5d x 8d x 5d box
centred on the tracer (all of the periodic depth) are labelled; at every
later snapshot the labelled particles still present (matched by id,
positions unwrapped across the periodic axes by following each particle
from snapshot to snapshot) give the least-squares deformation gradient of
x(t) = F x(0) + c, its polar decomposition F = R U, and the Hencky strain
E = log U, |E| = sqrt(E:E) (``granel.lagrangian.strain``). The element ends when fewer
than ``min_particles`` of its particles remain.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from .strain import fit_deformation, hencky_strain, polar_decomposition, strain_norm, unwrap_step

from ..errors import InputError
from ..files.fields import check_fields_match_run
from ..measurement.registry import FIELD, sampled_by_tracers

__all__ = ["Tracers", "bilinear"]

#: most tracers one computation seeds (a spacing far below a cell gives millions)
MAX_TRACERS = 100_000
#: bytes of the seeds x particles distance matrix labelled at a time
LABEL_CHUNK_BYTES = 64 * 2**20

#: the fields each tracer samples along its path (the registry's tracer column)
SAMPLED = sampled_by_tracers()


def bilinear(xc, zc, values, px, pz):
    """Bilinear interpolation of ``values`` (nx, nz, ...) given at cell centres (xc, zc) at points (px, pz).

    Corners whose values are NaN are left out and the weights of the others
    renormalised; NaN where no corner is finite, the point is outside the
    centres' hull by more than half a cell, or the point itself is not finite
    (a tracer whose velocity could not be interpolated).
    """
    values = np.asarray(values, dtype=np.float64)
    px = np.asarray(px, dtype=np.float64)
    pz = np.asarray(pz, dtype=np.float64)
    lost = ~(np.isfinite(px) & np.isfinite(pz))
    if lost.any():
        px, pz = np.where(lost, xc[0], px), np.where(lost, zc[0], pz)
    dx = xc[1] - xc[0] if len(xc) > 1 else 1.0
    dz = zc[1] - zc[0] if len(zc) > 1 else 1.0
    fx = np.clip((px - xc[0]) / dx, 0.0, max(len(xc) - 1, 0))
    fz = np.clip((pz - zc[0]) / dz, 0.0, max(len(zc) - 1, 0))
    i0 = np.minimum(np.floor(fx).astype(int), max(len(xc) - 2, 0))
    k0 = np.minimum(np.floor(fz).astype(int), max(len(zc) - 2, 0))
    i1 = np.minimum(i0 + 1, len(xc) - 1)
    k1 = np.minimum(k0 + 1, len(zc) - 1)
    tx = fx - i0
    tz = fz - k0
    tail = values.shape[2:]
    trailing = tuple(range(1, 1 + len(tail)))
    num = np.zeros(px.shape + tail)
    den = np.zeros(px.shape)
    for ii, kk, w in ((i0, k0, (1 - tx) * (1 - tz)), (i1, k0, tx * (1 - tz)), (i0, k1, (1 - tx) * tz), (i1, k1, tx * tz)):
        v = values[ii, kk]
        ok = np.isfinite(v).all(axis=trailing) if tail else np.isfinite(v)
        w = np.where(ok, w, 0.0)
        num += np.where(ok.reshape(ok.shape + (1,) * len(tail)), v, 0.0) * w.reshape(w.shape + (1,) * len(tail))
        den += w
    den = den.reshape(den.shape + (1,) * len(tail))
    outside = (
        lost | (px < xc[0] - dx / 2) | (px > xc[-1] + dx / 2) | (pz < zc[0] - dz / 2) | (pz > zc[-1] + dz / 2)
    ).reshape(px.shape + (1,) * len(tail))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where((den > 1e-12) & ~outside, num / np.where(den > 0, den, 1.0), np.nan)
    return out


class Tracers:
    """Lagrangian tracers over a run and its measured fields (freud-style compute object).

    Parameters
    ----------
    spacing : lattice spacing of the seeds in x and z (d), default 5.
    start : index of the snapshot where tracers start and particles are labelled (default 0).
    element : (dx, dz) of the labelled box around each tracer (d), default (5, 5); it spans all of y.
    min_particles : an element ends when fewer of its labelled particles remain (default 8).
    min_phi : seeds only where the cell's packing fraction exceeds this (default 0.5).
    window : average the sampled fields over this many snapshots (centred) before sampling (default 1).

    Results (after :meth:`compute`): ``history``, an xarray.Dataset with dims
    (tracer, time, i, j) and variables x, z, alive, phi, mu, p, D0_norm, I0,
    F, R, U, E, E_norm, n_labelled, fit_residual.
    """

    def __init__(self, spacing=5.0, start=0, element=(5.0, 5.0), min_particles=8, min_phi=0.5, window=1):
        if not (isinstance(spacing, (int, float, np.number)) and math.isfinite(spacing) and spacing > 0):
            raise InputError(f"spacing must be a finite number of d > 0, got {spacing!r}")
        if isinstance(start, bool) or not isinstance(start, (int, np.integer)):
            raise InputError(f"start must be a record number (an integer), got {start!r}")
        if min_particles < 4:
            raise InputError(f"min_particles must be at least 4 (a 3D affine fit), got {min_particles}")
        if window < 1:
            raise InputError(f"window must be at least 1 snapshot, got {window}")
        self.spacing = float(spacing)
        self.start = int(start)
        self.element = tuple(float(e) for e in element)
        self.min_particles = int(min_particles)
        self.min_phi = float(min_phi)
        self.window = int(window)
        self._history = None

    @property
    def history(self) -> xr.Dataset:
        if self._history is None:
            raise AttributeError("Tracers.history is available after compute(run, fields)")
        return self._history

    def _frame_indices(self, run, fields):
        """The run frame of every fields record, after checking the fields are this run's, one per snapshot."""
        frames = check_fields_match_run(fields, run)
        windowed = int(np.asarray(fields.attrs.get("window", 1)).ravel()[0]) != 1
        if "time_first" in fields and "time_last" in fields:
            windowed |= not np.array_equal(fields.time_first.values, fields.time_last.values)
        if windowed or len(frames) != fields.sizes["time"]:
            raise InputError(
                "the fields were measured with a time window (window = "
                f"{fields.attrs.get('window', '?')}): tracers need the fields of every snapshot they visit; "
                "measure the run without --window (Tracers(window=N) averages along the tracers instead)"
            )
        if len(frames) > 1 and np.any(np.diff(frames) <= 0):
            raise InputError("the fields' records are not in the order of the run's frames; measure the run again")
        return frames

    def compute(self, run, fields: xr.Dataset, progress: bool = False) -> "Tracers":
        """Follow the tracers through ``run`` (a granel Run) using ``fields`` (from ``granel measure``)."""
        _check_fields(fields)
        self._run_id = getattr(run, "run_id", None)
        self._fields_run = {key: str(fields.attrs.get(key, "")) for key in ("run_index_sha256", "run_particles_sha256")}
        frames = self._frame_indices(run, fields)
        n_t = len(frames)
        if not 0 <= self.start < n_t:
            raise InputError(f"start {self.start} is outside the fields file's {n_t} records")
        xc, zc = fields.x.values, fields.z.values
        v0 = fields.v0.mean("y").transpose("time", "x", "z", "i").values[..., [0, 2]]
        sampled = {name: fields[name].mean("y") for name in SAMPLED if name in fields}
        if self.window > 1:
            sampled = {k: v.rolling(time=self.window, center=True, min_periods=1).mean() for k, v in sampled.items()}
        sampled = {k: v.transpose("time", "x", "z").values for k, v in sampled.items()}
        sx, sz = self._seeds(xc, zc, sampled["phi"][self.start], v0[self.start])
        n_tr = sx.size
        times = fields.time.values
        out = _empty_history(n_tr, n_t, sampled)
        f0 = run[frames[self.start]]
        box = f0.box
        label_ids, X0, counts = self._labelled(f0, sx, sz)
        x_prev = X0.copy()  # unwrapped positions, followed snapshot by snapshot
        element_alive = counts >= self.min_particles

        px, pz = sx.copy(), sz.copy()
        tracer_alive = np.ones(n_tr, bool)
        bar = tqdm(total=n_t - self.start, unit="snapshot", desc="tracers", disable=not progress, file=sys.stderr)
        try:
            for k in range(self.start, n_t):
                if k > self.start:
                    px, pz, tracer_alive = _advected(xc, zc, v0[k - 1], v0[k], times[k] - times[k - 1], px, pz,
                                                     tracer_alive)
                out["alive"][:, k] = tracer_alive
                out["x"][:, k] = np.where(tracer_alive, px, np.nan)
                out["z"][:, k] = np.where(tracer_alive, pz, np.nan)
                for name, vals in sampled.items():
                    out[name][:, k] = np.where(tracer_alive, bilinear(xc, zc, vals[k], px, pz), np.nan)
                x_prev, element_alive = self._strain_into(out, k, run[frames[k]], box, label_ids, X0, x_prev,
                                                          element_alive)
                bar.update(1)
        finally:
            bar.close()
        self._history = _history_dataset(out, times, sx, sz, self)
        return self

    def _seeds(self, xc, zc, phi, v0):
        """The tracers' start: a lattice of ``spacing`` over the grid (from z = 0 up), kept where the packing
        is (``phi`` above ``min_phi``) and its velocity ``v0`` is measured, at the start."""
        n_seeds = math.ceil((xc[-1] - xc[0] + (xc[1] - xc[0])) / self.spacing) * \
            math.ceil((zc[-1] - zc[0] + (zc[1] - zc[0])) / self.spacing)
        if n_seeds > MAX_TRACERS:
            raise InputError(f"spacing {self.spacing:g} d would seed {n_seeds:,} tracers on this grid, more than the "
                             f"limit of {MAX_TRACERS:,}; use a larger spacing (the study's is 5 d)")
        lo_x, hi_x = xc[0] - (xc[1] - xc[0]) / 2, xc[-1] + (xc[1] - xc[0]) / 2
        lo_z, hi_z = zc[0] - (zc[1] - zc[0]) / 2, zc[-1] + (zc[1] - zc[0]) / 2
        gx = np.arange(lo_x + self.spacing / 2, hi_x, self.spacing)
        gz = np.arange(max(lo_z, 0.0) + self.spacing / 2, hi_z, self.spacing)
        sx, sz = (a.ravel() for a in np.meshgrid(gx, gz, indexing="ij"))
        phi0 = bilinear(xc, zc, phi, sx, sz)
        keep = np.isfinite(phi0) & (phi0 > self.min_phi)
        keep &= np.all(np.isfinite(bilinear(xc, zc, v0, sx, sz)), axis=-1)
        sx, sz = sx[keep], sz[keep]
        if sx.size == 0:
            raise InputError("no tracer seed lies inside the packing at the start (phi > min_phi)")
        return sx, sz

    def _labelled(self, f0, sx, sz):
        """The particles of each tracer's element in the first frame ``f0``: their ids (rows padded with -1),
        their wrapped positions (NaN for the padding) and how many each element holds."""
        box = f0.box
        x0 = box.wrap(f0.x)
        hx, hz = self.element[0] / 2, self.element[1] / 2
        members = []
        # seeds x particles distances, a chunk of seeds at a time: the whole matrix was 77 GB at spacing 0.5
        # on the paper-size wide silo (issue 22); the chunks give the same rows
        chunk = max(1, int(LABEL_CHUNK_BYTES // (8 * max(len(x0), 1))))
        for a in range(0, sx.size, chunk):
            dxp = x0[None, :, 0] - sx[a:a + chunk, None]
            if box.periodic[0]:
                dxp -= box.lengths[0] * np.round(dxp / box.lengths[0])
            inside = (np.abs(dxp) <= hx) & (np.abs(x0[None, :, 2] - sz[a:a + chunk, None]) <= hz)
            members += [np.flatnonzero(row) for row in inside]
        counts = np.array([m.size for m in members], dtype=np.int64)
        width = int(counts.max()) if counts.size else 0
        label_rows = np.full((sx.size, max(width, 1)), -1)
        for e, rows in enumerate(members):
            label_rows[e, : rows.size] = rows
        label_ids = np.where(label_rows >= 0, f0.ids[np.maximum(label_rows, 0)], -1)
        X0 = np.where((label_rows >= 0)[..., None], x0[np.maximum(label_rows, 0)], np.nan)
        return label_ids, X0, counts

    def _strain_into(self, out, k, frame, box, label_ids, X0, x_prev, element_alive):
        """The strain of the labelled elements at snapshot ``k`` (``frame``) into ``out``: the particles still
        there, matched by id and unwrapped from ``x_prev`` across ``box``'s periodic axes, fitted against
        their start ``X0``; returns the positions followed to ``frame`` and the elements still alive."""
        order = np.argsort(frame.ids)
        sorted_ids = frame.ids[order]
        pos = np.searchsorted(sorted_ids, np.maximum(label_ids, 0))
        pos = np.clip(pos, 0, max(len(sorted_ids) - 1, 0))
        present = (label_ids >= 0) & (len(sorted_ids) > 0)
        present &= sorted_ids[pos] == label_ids if len(sorted_ids) else False
        x_now = np.where(present[..., None], frame.x[order[pos]], np.nan)
        x_prev = np.where(present[..., None], unwrap_step(x_prev, x_now, box.lengths, box.periodic), np.nan)
        n_present = present.sum(axis=1)
        element_alive = element_alive & (n_present >= self.min_particles)
        F, _, residual, _ = fit_deformation(X0, x_prev, present & element_alive[:, None])
        R, U = polar_decomposition(F)
        E = hencky_strain(U)
        out["n_labelled"][:, k] = np.where(element_alive, n_present, 0)
        for name, val in (("F", F), ("R", R), ("U", U), ("E", E)):
            out[name][:, k] = np.where(element_alive[:, None, None], val, np.nan)
        out["fit_residual"][:, k] = np.where(element_alive, residual, np.nan)
        out["E_norm"][:, k] = np.where(element_alive, strain_norm(E), np.nan)
        return x_prev, element_alive


def _check_fields(fields: xr.Dataset) -> None:
    """Refuse fields that tracers cannot follow: no time, no v0 or phi, fewer than 2 x 2 cells in x-z."""
    if "time" not in fields.dims:
        raise InputError("fields must have a time dimension (a fields file written by `granel measure`)")
    missing = [name for name in ("v0", "phi", "x", "z") if name not in fields.variables]
    if missing:
        raise InputError(f"the fields lack {', '.join(missing)}; give fields measured by `granel measure`")
    if fields.sizes.get("x", 0) < 2 or fields.sizes.get("z", 0) < 2:
        raise InputError(f"tracers need a grid of at least 2 x 2 cells in x and z, the fields have "
                         f"{fields.sizes.get('x', 0)} x {fields.sizes.get('z', 0)}; measure with smaller cells")


def _empty_history(n_tr: int, n_t: int, sampled) -> dict:
    """Every variable of a history of ``n_tr`` tracers over ``n_t`` snapshots, not yet known (NaN, False, 0)."""
    out = {
        "x": np.full((n_tr, n_t), np.nan),
        "z": np.full((n_tr, n_t), np.nan),
        "alive": np.zeros((n_tr, n_t), bool),
        "n_labelled": np.zeros((n_tr, n_t), np.int32),
        "fit_residual": np.full((n_tr, n_t), np.nan),
        "F": np.full((n_tr, n_t, 3, 3), np.nan),
        "R": np.full((n_tr, n_t, 3, 3), np.nan),
        "U": np.full((n_tr, n_t, 3, 3), np.nan),
        "E": np.full((n_tr, n_t, 3, 3), np.nan),
        "E_norm": np.full((n_tr, n_t), np.nan),
    }
    for name in sampled:
        out[name] = np.full((n_tr, n_t), np.nan)
    return out


def _advected(xc, zc, v_before, v_after, dt, px, pz, alive):
    """One step of Heun's scheme in the velocity fields ``v_before`` and ``v_after`` (x-z, on the cell centres)
    ``dt`` apart: the new positions, and which tracers are still alive (a tracer whose velocity is not
    measured at either stage ends where it is)."""
    va = bilinear(xc, zc, v_before, px, pz)
    qx, qz = px + dt * va[:, 0], pz + dt * va[:, 1]
    vb = bilinear(xc, zc, v_after, qx, qz)
    nx, nz = px + 0.5 * dt * (va[:, 0] + vb[:, 0]), pz + 0.5 * dt * (va[:, 1] + vb[:, 1])
    moved = np.all(np.isfinite(va), axis=1) & np.all(np.isfinite(vb), axis=1)
    alive = alive & moved & np.isfinite(nx) & np.isfinite(nz)
    return np.where(alive, nx, px), np.where(alive, nz, pz), alive


#: units and descriptions of a history's variables other than the sampled fields (whose rows in
#: granel.measurement.registry say theirs)
_UNITS = {
    "x": ("d", "tracer position x"),
    "z": ("d", "tracer position z"),
    "alive": ("1", "1 while the tracer is inside the measured flow"),
    "F": ("1", "deformation gradient of the labelled element since the start, x(t) = F x(0) + c"),
    "R": ("1", "rotation of the polar decomposition F = R U"),
    "U": ("1", "right stretch of the polar decomposition F = R U"),
    "E": ("1", "Hencky strain log U"),
    "E_norm": ("1", "|E| = sqrt(E:E)"),
    "n_labelled": ("1", "labelled particles still present (0 once the element has ended)"),
    "fit_residual": ("d", "rms distance of the labelled particles from the affine fit"),
}


def _history_dataset(out, times, sx, sz, tracers) -> xr.Dataset:
    data = {}
    for name, values in out.items():
        dims = ("tracer", "time") + (("i", "j") if values.ndim == 4 else ())
        if name in _UNITS:
            units, description = _UNITS[name]
        else:  # a sampled field: its registry row
            units, description = FIELD[name].units, f"{FIELD[name].long_name}, at the tracer"
        if values.dtype == bool:
            values = values.astype(np.int8)
        data[name] = xr.Variable(dims, values, attrs={"units": units, "long_name": description})
    coords = {
        "tracer": np.arange(len(sx)),
        "time": ("time", times, {"units": "tau"}),
        "x_start": ("tracer", sx, {"units": "d", "long_name": "seed position x"}),
        "z_start": ("tracer", sz, {"units": "d", "long_name": "seed position z"}),
        "i": ("i", np.array(["x", "y", "z"])),
        "j": ("j", np.array(["x", "y", "z"])),
    }
    attrs = {
        "spacing": tracers.spacing,
        "start_index": tracers.start,
        "element": list(tracers.element),
        "min_particles": tracers.min_particles,
        "window": tracers.window,
        "source": "granel tracers",
        "run_id": getattr(tracers, "_run_id", None) or "",
        # the run the fields were measured from (their provenance), so that an export can pair them
        **{f"fields_{key}": value for key, value in getattr(tracers, "_fields_run", {}).items()},
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)
