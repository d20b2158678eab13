"""The native engine on the CPU: state in host arrays, the loops of :mod:`.cpu` on ``threads`` cores."""

from __future__ import annotations

import numba
import numpy as np

from . import cpu
from .cells import cell_grid

__all__ = ["CpuKernels", "rebuild_lists"]


def rebuild_lists(s, build) -> None:
    """Re-sort the particles into cell order and build their neighbour lists, carrying every pair's
    history over by partner id. ``build(s, lo, inv, n_cells, cut, old_row, cell_start)`` fills
    ``s.nbr``/``s.nnbr``/``s.hist`` and returns the most neighbours any particle has."""
    period = float(s.params[9])
    if s.n:
        s.x[:, 1] -= period * np.floor(s.x[:, 1] / period)  # wrap into the period, as LAMMPS does here
    lo, inv, n_cells, cut = cell_grid(s.x, s.radius, s.wall_geom[0, 2], period, s.skin)
    order, cell_start = cpu.sort_into_cells(s.x, lo, inv, n_cells, period)
    old = (s.nbr, s.nnbr, s.hist, s.list_ids)
    s.take(order)
    old_row = s.list_row
    while True:
        s.nbr = np.zeros((s.n, s.cap), np.int32)
        s.nnbr = np.zeros(s.n, np.int32)
        s.hist = np.zeros((s.n, s.cap, 3))
        most = build(s, lo, inv, n_cells, cut, old_row, cell_start, old)
        if most <= s.cap:
            break
        s.cap = int(most) + 4
    s.list_ids = s.ids.copy()
    s.list_row = np.arange(s.n, dtype=np.int64)
    s.x_built = s.x.copy()


def _build_cpu(s, lo, inv, n_cells, cut, old_row, cell_start, old):
    old_nbr, old_nnbr, old_hist, old_ids = old
    return cpu.build_neighbours(s.x, s.radius, s.ids, lo, inv, n_cells, float(s.params[9]), s.skin, s.cap,
                                old_row, old_nbr, old_nnbr, old_hist, old_ids, cell_start, s.nbr, s.nnbr, s.hist)


class CpuKernels:
    """Host-array backend: upload/download are no-ops; the loops run with ``threads`` numba threads."""

    def __init__(self, threads: int | None = None):
        self.threads = threads if threads is not None else numba.config.NUMBA_NUM_THREADS

    def _threads(self):
        numba.set_num_threads(self.threads)

    def describe(self) -> dict:
        return {"threads": self.threads}

    def upload(self, s, record: bool = False):
        pass

    def download(self, s, record: bool = False):
        pass

    def release(self):
        pass

    def rebuild(self, s):
        self._threads()
        rebuild_lists(s, _build_cpu)

    def _record_buffers(self, s):
        n, cap, nw = s.n, s.cap, s.wall_geom.shape[0]
        if s.cforce.shape != (n, cap, 3):
            s.cforce = np.zeros((n, cap, 3))
            s.ctouch = np.zeros((n, cap), np.bool_)
            s.wforce = np.zeros((n, nw, 3))
            s.wtouch = np.zeros((n, nw), np.bool_)

    def evaluate(self, s, update: bool, record: bool):
        self._threads()
        if record:
            self._record_buffers(s)
        cpu.evaluate_forces(s.x, s.v, s.omega, s.radius, s.mass, s.kind, s.nbr, s.nnbr, s.hist, s.whist,
                            s.wall_geom, s.wall_active, s.params, update, record, s.cforce, s.ctouch, s.wforce,
                            s.wtouch, s.f, s.torque)

    def advance(self, s, n_steps: int) -> int:
        """``n_steps`` velocity-Verlet steps from a full-step state to a full-step state, recording the
        last evaluation's contacts; returns how many times the lists were rebuilt."""
        self._threads()
        done, rebuilds, first_has_final = 0, 0, False
        while done < n_steps:
            remaining = n_steps - done
            self._record_buffers(s)
            k, rebuild = cpu.advance_block(s, remaining, first_has_final, True)
            if rebuild:
                rebuild_lists(s, _build_cpu)
                rebuilds += 1
                if s.cforce.shape[:2] != (s.n, s.cap):
                    self._record_buffers(s)
                self.evaluate(s, update=True, record=(done + k + 1 == n_steps))
                done += k + 1
            else:
                done += k
            first_has_final = True
        cpu.final_kick(s.v, s.omega, s.f, s.torque, s.radius, s.mass, s.kind, s.dt)
        return rebuilds

    def kinetic_energy(self, s) -> float:
        self._threads()
        return float(cpu.kinetic_energy(s.v, s.mass)) if s.n else 0.0
