"""granel against what a LAMMPS user does today, side by side in one process, on the same packing.

1. **Stress per cell.** A LAMMPS user bins the contact stress with ``compute stress/atom NULL pair``,
   ``compute chunk/atom bin/2d`` (2.5d x 2.5d in x-z, the whole 8d period in y) and ``fix ave/chunk``,
   evaluated by ``run 0``. Timed here: ``run 0`` without those commands (neighbour list and forces
   only), ``run 0`` with them, and granel's measurement of the same state (every field: exact packing
   fraction, stress, velocity gradient, mu, I0...) on 1 thread and on every core, and its contact
   stress alone (the same job as LAMMPS's), after taking the frame from LAMMPS. The per-cell stress sums of the two are compared (equal radii: LAMMPS's half of
   r_ij F_ij per atom is granel's arm to the middle of the overlap).
2. **Import.** A 100,000-particle ``dump custom`` file and its ``dump local`` contacts (three
   snapshots), read into Frames by ``granel.files.importers.read_lammps`` (with every check), against a plain
   numpy loader (``numpy.loadtxt`` of each snapshot's rows, no interpretation): MB/s of each.

The packing is the synthetic 100,000-particle silo of ``synthetic.py`` (random positions at phi 0.6,
so LAMMPS finds about 240,000 overlapping pairs: timing, not physics), monodisperse, d = m = 1.

    python benchmarks/bench_peer.py [--particles N] [--part stress|import|all] [--repeat R]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import granel
from granel.files.importers import read_lammps
from granel.measurement.kernels import assign_cells, contact_stress_sums
from granel.measurement.threads import available_cores
from synthetic import synthetic_silo_frame
from timing import best_of


def best(fn, repeat):
    return best_of(fn, repeat)[0]


def lammps_with(frame):
    """LAMMPS (in process, 1 rank) holding the frame's particles, the study's contact law, no walls."""
    from granel.simulation.engines.lammps_library import new_lammps

    lmp = new_lammps()
    box = frame.box
    lmp.commands_list([
        "units lj", "atom_style sphere", "atom_modify map array", "boundary f p f", "comm_modify vel yes",
        f"region box block {box.lo[0]} {box.hi[0]} {box.lo[1]} {box.hi[1]} {box.lo[2]} {box.hi[2]}",
        "create_box 1 box", "pair_style gran/hooke/history 2e5 NULL 50 NULL 0.5 1", "pair_coeff * *",
        "neighbor 0.1 bin", "neigh_modify delay 0 every 1 check yes", "timestep 1e-4", "fix integrate all nve/sphere",
    ])
    n = len(frame)
    lmp.create_atoms(n, [int(i) for i in frame.ids], [1] * n, frame.x.ravel().tolist(), frame.v.ravel().tolist())
    lmp.commands_list(["set group all diameter 1.0", "set group all density 1.9098593171027443"])
    return lmp


def stress_part(args):
    from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_ARRAY

    from granel.simulation.engines.lammps_extract import define_contact_computes, frame_from_lammps

    synthetic = synthetic_silo_frame(args.particles)
    lmp = lammps_with(synthetic)
    lmp.command("run 0 post no")  # the first: memory, neighbour list set-up
    plain = best(lambda: lmp.command("run 0 post no"), args.repeat)
    lmp.commands_list([
        "compute sa all stress/atom NULL pair",
        "compute cc all chunk/atom bin/2d x lower 2.5 z lower 2.5 units box",
        "fix ac all ave/chunk 1 1 1 cc c_sa[1] c_sa[2] c_sa[3] c_sa[4] c_sa[5] c_sa[6]",
    ])
    lmp.command("run 0 post no")
    binned = best(lambda: lmp.command("run 0 post no"), args.repeat)
    n_chunks = int(lmp.extract_compute("cc", LMP_STYLE_GLOBAL, 0))
    table = np.array([[lmp.extract_fix("ac", LMP_STYLE_GLOBAL, LMP_TYPE_ARRAY, r, c) for c in range(9)]
                      for r in range(n_chunks)])  # x, z, count, then the 6 mean stresses/atom of the bin
    define_contact_computes(lmp, "gpair")
    lmp.command("run 0 post no")
    t0 = time.perf_counter()
    frame = frame_from_lammps(lmp, time=0.0, pair_compute="gpair", wall_fixes=[])
    extract = time.perf_counter() - t0
    lmp.close()
    grid = granel.CellGrid.for_box(frame.box)
    cores = available_cores()
    granel.measure(frame, grid)  # compiled or loaded from the cache
    one = best(lambda: granel.measure(frame, grid, threads=1), args.repeat)
    every = best(lambda: granel.measure(frame, grid, threads=cores), args.repeat)

    def stress_alone():  # the same job as LAMMPS's: each particle's cell, then the contact stress sums
        box = frame.box
        cell_of, _ = assign_cells(frame.x, grid.lo, grid.cell, np.asarray(grid.shape, np.int64), box.lengths,
                                  box.periodic)
        c = frame.contacts
        contact_stress_sums(cell_of, frame.x, c.i, c.j, c.point, c.force, box.lengths, box.periodic, grid.n_cells)

    stress_alone()
    alone = best(stress_alone, args.repeat)

    # the same sums: LAMMPS's bin mean x count against granel's T x cell volume
    ds = granel.measure(frame, grid)
    volume = grid.volume_in_box(frame.box)[:, 0, :]
    T = ds.T.values[:, 0, :] * volume[..., None, None]
    ix = np.floor((table[:, 0] - grid.lo[0]) / grid.cell[0]).astype(int)
    iz = np.floor((table[:, 1] - grid.lo[2]) / grid.cell[2]).astype(int)
    sums = table[:, 3:9] * table[:, 2:3]
    components = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    inside = (ix < T.shape[0]) & (iz < T.shape[1])
    ours = np.stack([T[ix[inside], iz[inside], a, b] for a, b in components], axis=1)
    scale = np.abs(sums[inside]).max()
    difference = np.abs(ours - sums[inside]).max() / scale

    print(f"packing: {len(frame)} particles, {len(frame.contacts)} contacts found by LAMMPS, "
          f"{grid.shape[0]} x {grid.shape[2]} cells of 2.5d x 8d x 2.5d")
    print(f"LAMMPS run 0 (1 rank), neighbour list and forces only:          {plain * 1e3:8.1f} ms")
    print(f"LAMMPS run 0 with stress/atom + chunk/atom + ave/chunk:           {binned * 1e3:8.1f} ms "
          f"(the stress binning: {(binned - plain) * 1e3:.1f} ms)")
    print(f"granel: frame from LAMMPS (positions, contacts through pair/local): {extract * 1e3:8.1f} ms")
    print(f"granel, the contact stress per cell alone, 1 thread:              {alone * 1e3:8.1f} ms "
          f"({alone / (binned - plain):.2f} x LAMMPS's stress binning)")
    print(f"granel measure, every field, 1 thread:                            {one * 1e3:8.1f} ms "
          f"({one / (binned - plain):.2f} x LAMMPS's stress binning, {one / binned:.2f} x its whole run 0)")
    print(f"granel measure, every field, {cores} threads:                           {every * 1e3:8.1f} ms "
          f"({every / (binned - plain):.2f} x, {every / binned:.2f} x)")
    print(f"per-cell stress sums, granel against LAMMPS's bins: largest difference {difference:.1e} of the "
          f"largest sum, over {int(inside.sum())} cells")


def write_dumps(frame, folder: Path, snapshots: int):
    """A dump custom file of the particles and a dump local file of the contacts, ``snapshots`` each."""
    c = frame.contacts
    pairs = ~c.is_wall
    i, j = c.i[pairs], c.j[pairs]
    d = frame.box.minimum_image(frame.x[i] - frame.x[j])
    r = np.linalg.norm(d, axis=1)
    n = d / r[:, None]
    force = c.force[pairs]
    fn = np.einsum("ij,ij->i", force, n)[:, None] * n
    ft = force - fn
    box = frame.box
    bounds = "\n".join(f"{lo:.17g} {hi:.17g}" for lo, hi in zip(box.lo, box.hi))
    particles = np.column_stack([frame.ids, frame.radius, frame.mass, frame.x, frame.v, frame.omega])
    contacts = np.column_stack([frame.ids[i], frame.ids[j], ft, fn, r])
    with open(folder / "part.dump", "w") as fp, open(folder / "pair.dump", "w") as fc:
        for s in range(snapshots):
            fp.write(f"ITEM: TIMESTEP\n{1000 * s}\nITEM: NUMBER OF ATOMS\n{len(frame)}\nITEM: BOX BOUNDS ff pp ff\n"
                     f"{bounds}\nITEM: ATOMS id radius mass x y z vx vy vz omegax omegay omegaz\n")
            np.savetxt(fp, particles, fmt=["%d"] + ["%.17g"] * 11)
            fc.write(f"ITEM: TIMESTEP\n{1000 * s}\nITEM: NUMBER OF ENTRIES\n{len(contacts)}\nITEM: BOX BOUNDS ff pp ff\n"
                     f"{bounds}\nITEM: ENTRIES patom1 patom2 p1 p2 p3 fx fy fz dist\n")
            np.savetxt(fc, contacts, fmt=["%d", "%d"] + ["%.17g"] * 7)


def numpy_loader(path: Path, rows: int, snapshots: int, header: int = 9):
    """What a user writes without granel: each snapshot's rows with numpy.loadtxt."""
    out = []
    with open(path) as fh:
        for _ in range(snapshots):
            out.append(np.loadtxt(fh, skiprows=header, max_rows=rows))
    return out


def import_part(args):
    frame = synthetic_silo_frame(args.particles)
    snapshots = 3
    with tempfile.TemporaryDirectory(prefix="granel-bench-import-") as tmp:
        folder = Path(tmp)
        write_dumps(frame, folder, snapshots)
        size = sum((folder / name).stat().st_size for name in ("part.dump", "pair.dump")) / 1e6
        n_pairs = int((~frame.contacts.is_wall).sum())

        def granel_read():
            frames = list(read_lammps(folder / "part.dump", pairs=folder / "pair.dump", dt=1e-4))
            assert len(frames) == snapshots and len(frames[0].contacts) == n_pairs

        def numpy_read():
            numpy_loader(folder / "part.dump", len(frame), snapshots)
            numpy_loader(folder / "pair.dump", n_pairs, snapshots)

        ours = best(granel_read, args.repeat)
        theirs = best(numpy_read, args.repeat)
    print(f"dumps: {snapshots} snapshots of {len(frame)} particles and {n_pairs} contacts, {size:.0f} MB of text")
    print(f"granel.files.importers.read_lammps (Frames, every check):  {ours:6.2f} s, {size / ours:6.1f} MB/s")
    print(f"numpy.loadtxt of the same rows (arrays only): {theirs:6.2f} s, {size / theirs:6.1f} MB/s "
          f"(granel is {theirs / ours:.1f} x as fast)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--part", choices=("stress", "import", "all"), default="all")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if args.part in ("stress", "all"):
        stress_part(args)
    if args.part in ("import", "all"):
        import_part(args)


if __name__ == "__main__":
    main()
