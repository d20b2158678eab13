"""Peak memory and time of each part of the fluidity analysis on the paper tall silo's element grid.

No paper-size run file is kept on this machine, and making one takes over an hour (docs/reproduce.md), so
this benchmark builds the steady cells of a paper-size tall drain directly (:func:`paper_cells`): the grid
that ``granel reproduce --size paper`` measures the tall silo on (``CellGrid.for_box`` of its box,
x -25..25, z -10..330: 20 x 1 x 136 cells of 2.5 x 8 x 2.5 d), the steady window of the paper run that
docs/reproduce.md records (185 frames), and fields shaped like a silo (a packing 112.5 d high, Janssen
pressure, mu high over the slit, a dilated slit's mouth below the base) with the fluidity the model itself
gives, and time-correlated noise on every frame. The fields are synthetic (not physics); their sizes, the
number of elements the model is fitted on (about 900) and the bootstrap's work are those of the study's
size. Every variable of a measured cells dataset is present (``derive`` of the synthetic T and L).

Each part runs in turn with tracemalloc (Python allocations, numpy's included) and the process's resident
memory sampled every 10 ms in a thread; printed per part: seconds, the peak of traced allocations above
the part's start, and the peak resident memory of the process during the part.

    python benchmarks/bench_analysis_memory.py                 # the paper size, 100 resamples
    python benchmarks/bench_analysis_memory.py --frames 40 --boot 10   # a short check
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
import tracemalloc

import numpy as np
import xarray as xr

#: the paper tall silo's box (granel.simulation.fill: BOX_BOTTOM -10, the fast fill's gas top + 2 d)
PAPER_BOX = ((-25.0, 0.0, -10.0), (25.0, 8.0, 329.25))
#: steady frames of the paper tall drain (docs/reproduce.md: t = 3.0-39.8 tau, 185 frames)
PAPER_FRAMES = 185
PACKING_TOP = 112.5


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class Peak:
    """Peak resident memory (bytes) of the process, sampled every ``every`` s in a thread, and the peak of
    tracemalloc's traced memory above the start, while the ``with`` block runs."""

    def __init__(self, every: float = 0.01):
        self.every, self.rss, self.traced, self.seconds = every, 0, 0, 0.0

    def __enter__(self):
        self._stop = threading.Event()
        self.rss = _rss()

        def sample():
            while not self._stop.wait(self.every):
                self.rss = max(self.rss, _rss())

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        tracemalloc.reset_peak()
        self._traced0 = tracemalloc.get_traced_memory()[0]
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self._t0
        self.traced = tracemalloc.get_traced_memory()[1] - self._traced0
        self._stop.set()
        self._thread.join()
        self.rss = max(self.rss, _rss())
        return False


def paper_cells(n_frames: int = PAPER_FRAMES, box=PAPER_BOX, top: float = PACKING_TOP, seed: int = 0,
                A: float = 0.8, mu_s: float = 0.38, b: float = 0.9, noise: float = 0.3) -> xr.Dataset:
    """Synthetic steady cells of a tall drain on the 2.5 x 8 x 2.5 d grid of ``box`` (a silo-shaped flow,
    not physics; see the module's docstring): a cells dataset as ``granel.Measurement`` makes it."""
    import granel
    from granel.measurement import CellGrid
    from granel.measurement.principal import derive
    from granel.rheology.fluidity import solve_fluidity

    grid = CellGrid.for_box(granel.Box(box[0], box[1], (False, True, False)))
    nx, _, nz = grid.shape
    xs = grid.lo[0] + grid.cell[0] * (np.arange(nx) + 0.5)
    zs = grid.lo[2] + grid.cell[2] * (np.arange(nz) + 0.5)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    packed = (Z > 0) & (Z < top)
    slit = (Z < 0) & (Z > -5) & (np.abs(X) < 3.0)
    phi = np.where(packed, 0.63 - 0.05 * np.exp(-(X / 5) ** 2), np.where(slit, 0.46, 0.0))
    p = np.where(packed | slit, 0.3 + 25.0 * (1 - np.exp(-np.clip(top - Z, 0, None) / 30.0)), 0.0)
    mu = np.where(packed | slit, 0.22 + 0.4 * np.exp(-(X / 6) ** 2 - np.clip(Z, 0, None) / 35.0)
                  + 0.15 * (np.abs(X) / 25) ** 4, np.nan)
    inside = phi > 0.5
    g = solve_fluidity(np.where(inside, mu, 0.3), np.where(inside, p, 1.0), inside, grid.cell[0], grid.cell[2],
                       A, mu_s, b, rho_s=6 / np.pi)
    g = np.where(slit, 1.5 * np.nanmax(g), g)
    rng = np.random.default_rng(seed)
    eps = np.zeros((nx, nz, 3))
    T = np.zeros((n_frames, nx, 1, nz, 3, 3))
    L = np.full((n_frames, nx, 1, nz, 3, 3), np.nan)
    dv = np.full((n_frames, nx, 1, nz), np.nan)
    has = packed | slit
    shear = np.zeros((3, 3))
    shear[0, 2] = shear[2, 0] = 1.0
    for t in range(n_frames):  # AR(1) noise, coefficient 0.8: blocks of several frames, as in a real run
        eps = 0.8 * eps + 0.6 * rng.normal(size=eps.shape)
        gd = np.abs(mu * g * (1 + noise * eps[..., 0]))
        pt = p * (1 + 0.05 * eps[..., 1])
        Tt = -pt[..., None, None] * np.eye(3) + (mu * pt * (1 + 0.1 * eps[..., 2]))[..., None, None] * shear
        Lt = np.zeros((nx, nz, 3, 3))
        Lt[..., 2, 0] = 2 * gd
        Lt += 0.05 * gd[..., None, None] * rng.normal(size=(nx, nz, 3, 3))
        T[t, :, 0] = np.where(has[..., None, None], Tt, 0.0)
        L[t, :, 0] = np.where(has[..., None, None], Lt, np.nan)
        dv[t, :, 0] = np.where(has, np.abs(g) * 2.0 * (0.66 - phi) * np.exp(0.2 * eps[..., 0]), np.nan)
    derived = derive(T, L, 1.0, 6 / np.pi)
    dims4, dims6 = ("time", "x", "y", "z"), ("time", "x", "y", "z", "i", "j")
    data = {"phi": (dims4, np.broadcast_to(phi[None, :, None], T.shape[:4]).copy()),
            "n_particles": (dims4, np.broadcast_to(np.where(has, 50, 0)[None, :, None], T.shape[:4]).copy()),
            "T": (dims6, T), "L": (dims6, L), "dv": (dims4, dv)}
    for name, value in derived.items():
        dims = dims4 + ("i", "j")[: value.ndim - 4]
        data[name] = (dims, value)
    coords = {"time": 3.0 + 0.2 * np.arange(n_frames), "x": xs, "y": [4.0], "z": zs, "i": list("xyz"),
              "j": list("xyz")}
    return xr.Dataset(data, coords, attrs={"diameter": 1.0, "rho_s": 6 / np.pi, "element_size": [2.5, 8.0, 2.5]})


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=PAPER_FRAMES)
    parser.add_argument("--boot", type=int, default=None, help="resamples (default: the study's N_BOOT)")
    parser.add_argument("--no-trace", action="store_true", help="without tracemalloc (its overhead), RSS only")
    parser.add_argument("--whole", action="store_true",
                        help="also fluidity_of_flow whole, as the analysis calls it (the fits a second time)")
    args = parser.parse_args(argv)

    from granel.rheology.fluidity import BOUNDARY_READINGS, FIT_METHODS, material_faces
    from granel.study import fluidity as study

    n_boot = study.N_BOOT if args.boot is None else args.boot
    if not args.no_trace:
        tracemalloc.start()
    rows = []

    def part(name, fn):
        with Peak() as peak:
            out = fn()
        rows.append((name, peak))
        print(f"{name:<44} {peak.seconds:8.1f} s  traced peak {peak.traced / 2**20:9.1f} MiB  "
              f"RSS peak {peak.rss / 2**30:6.2f} GiB", flush=True)
        return out

    print(f"start: RSS {_rss() / 2**30:.2f} GiB", flush=True)
    cells = part(f"synthetic paper cells ({args.frames} frames)", lambda: paper_cells(args.frames))
    print(f"  cells {dict(cells.sizes)}, {cells.nbytes / 2**20:.0f} MiB", flush=True)
    series, shape = part("steady rows (_series)", lambda: study._series(cells))
    fields = part("steady average", lambda: study.steady_average(cells, series))
    print(f"  {int(fields['mask'].sum())} elements inside the packing; rows {series.nbytes / 2**20:.0f} MiB", flush=True)
    part("test 1: the collapse", lambda: study.collapse(fields, 1.0))
    d, rho_s = 1.0, float(cells.attrs["rho_s"])
    readings = [(m, "zero-gradient") for m in FIT_METHODS] + [("solution", b) for b in BOUNDARY_READINGS
                                                                 if b != "zero-gradient"]
    faces = {kind for *_, kind in material_faces(fields["mask"], fields["g"])}
    record = {}
    prepared = part("rows for weighted means (_Rows)", lambda: study._Rows(series, shape))
    for method, boundary in readings:
        if boundary == "outflow" and "opening" not in faces:
            continue
        entry = part(f"fit + bootstrap: {method}, {boundary}",
                     lambda: study._fit_entry(fields, series, prepared, method, boundary, d, rho_s, n_boot))
        record[f"{method}/{boundary}"] = entry
    if args.whole:
        part(f"fluidity_of_flow, whole ({n_boot} resamples)",
             lambda: study.fluidity_of_flow(cells, n_boot=n_boot))
    part("cross prediction and pooled collapse",
         lambda: (study.cross_prediction({"a": (cells, record.get("solution/zero-gradient", record)),
                                          "b": (cells, record.get("solution/zero-gradient", record))}),
                  study.collapse_across({"a": cells, "b": cells})))
    print(f"whole process: peak RSS {max(p.rss for _, p in rows) / 2**30:.2f} GiB, "
          f"{sum(p.seconds for _, p in rows):.0f} s", flush=True)
    for key, entry in record.items():
        if isinstance(entry, dict) and "A" in entry and isinstance(entry["A"], dict):
            print(f"  {key}: " + ", ".join(f"{n} {entry[n]['value']:.4g} [{entry[n]['low']}, {entry[n]['high']}]"
                                          for n in ("A", "mu_s", "b")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
