"""Benchmark the run file: bytes per particle per frame, write and read time.

Builds a synthetic but realistic 100,000-particle frame of the wide silo
(150 d x 8 d, periodic in y, filled to about 69 d at packing fraction 0.635):
jittered-lattice positions, ids in pouring order with the gaps that particles
leaving through the orifice leave, a spatially coherent velocity field of
0.01-1 d/tau with noise, and 2.5 contacts per particle (the nearest
neighbour pairs plus wall contacts) with contact points at the middle of the
pair and forces growing with depth. Then writes ``--frames`` slightly
perturbed frames with each precision and reads them back.

    python benchmarks/bench_runfile.py [--particles 100000] [--frames 5]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import h5py
import numpy as np
from scipy.spatial import cKDTree

import granel
from granel.files.runfile import RunWriter, load

WIDTH, DEPTH, PHI = 150.0, 8.0, 0.635
CONTACTS_PER_PARTICLE = 2.5


def silo_frame(n: int, seed: int = 0) -> granel.Frame:
    """A dense packing of ``n`` unit spheres in the wide silo (see module doc)."""
    rng = np.random.default_rng(seed)
    height = n * (np.pi / 6) / (PHI * WIDTH * DEPTH)
    volume_per_particle = WIDTH * DEPTH * height / n
    ny = round(DEPTH / volume_per_particle ** (1 / 3))
    spacing = np.array([1.0, 0.0, 1.0]) * np.sqrt(volume_per_particle * ny / DEPTH) + [0, DEPTH / ny, 0]
    nx = int((WIDTH - 1) / spacing[0])
    shape = (nx, ny, n // (nx * ny) + 2)
    lattice = np.stack(np.meshgrid(*map(np.arange, shape), indexing="ij"), -1).reshape(-1, 3)
    x = (lattice + 0.5 + rng.uniform(-0.3, 0.3, lattice.shape)) * spacing
    x[:, 0] -= nx * spacing[0] / 2
    x = x[np.argsort(x[:, 2])[:n]]
    # Pouring order: ids grow with height, with noise, and with gaps.
    x = x[np.argsort(x[:, 2] + rng.normal(0, 3, n))]
    ids = np.sort(rng.choice(int(1.1 * n), n, replace=False))
    k = 2 * np.pi / 25
    flow = np.stack([np.sin(k * x[:, 0]) * np.cos(k * x[:, 2]), np.zeros(n), -0.5 - np.cos(k * x[:, 0])], -1)
    v = 0.3 * flow * np.exp(-x[:, 2:] / height) + rng.normal(0, 0.01, (n, 3))
    omega = rng.normal(0, 0.1, (n, 3))

    wall = np.flatnonzero((np.abs(x[:, 0]) > WIDTH / 2 - 1) | (x[:, 2] < 1))
    pairs = cKDTree(x, boxsize=None).query_pairs(1.2, output_type="ndarray")
    gap = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    pairs = pairs[np.argsort(gap)[: int(CONTACTS_PER_PARTICLE * n) - len(wall)]]
    i = np.concatenate([pairs[:, 0], wall])
    j = np.concatenate([pairs[:, 1], np.full(len(wall), -1)])
    order = np.argsort(i, kind="stable")
    i, j = i[order], j[order]
    on_wall = j < 0
    point = (x[i] + x[np.where(on_wall, i, j)]) / 2
    base = on_wall & (x[i, 2] < 1)
    side = on_wall & ~base
    point[base, 2] = 0.0
    point[side, 0] = np.sign(x[i[side], 0]) * WIDTH / 2
    normal = x[i] - np.where(on_wall[:, None], point, x[np.maximum(j, 0)])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    pressure = PHI * (height - x[i, 2]).clip(1)  # weight of the column above, m g per d^2
    force = (rng.exponential(1.0, len(i)) * pressure)[:, None] * (normal + rng.normal(0, 0.2, normal.shape))

    box = granel.Box([-WIDTH / 2, 0, 0], [WIDTH / 2, DEPTH, 160.0], periodic=[False, True, False])
    return granel.Frame(0.0, ids, x, v, omega, np.full(n, 0.5), np.ones(n), box, granel.Contacts(i, j, point, force))


def perturbed(frame: granel.Frame, k: int, dt: float = 0.2) -> granel.Frame:
    """Frame ``k`` of a short run: advected by dt k, with new noise and forces."""
    rng = np.random.default_rng(1000 + k)
    n, nc = len(frame), len(frame.contacts)
    x = frame.x + frame.v * dt * k + rng.normal(0, 1e-3, (n, 3))
    c = frame.contacts
    contacts = granel.Contacts(c.i, c.j, c.point + (x - frame.x)[c.i], c.force * rng.uniform(0.8, 1.2, (nc, 1)))
    v = frame.v + rng.normal(0, 0.01, (n, 3))
    omega = frame.omega + rng.normal(0, 0.01, (n, 3))
    return granel.Frame(dt * k, frame.ids, x, v, omega, frame.radius, frame.mass, frame.box, contacts)


def bench(frames: list[granel.Frame], precision: str, directory: str) -> dict:
    """Write and read ``frames``; times are medians over the frames (the
    machine may be shared), sizes are per particle per frame."""
    path = os.path.join(directory, f"{precision}.h5")
    t_write, t_read = [], []
    with RunWriter(path, precision=precision) as w:
        for frame in frames:
            t0 = time.perf_counter()
            w.append(frame)
            t_write.append(time.perf_counter() - t0)
    with load(path) as run:
        for k in range(len(run)):
            t0 = time.perf_counter()
            frame = run[k]
            t_read.append(time.perf_counter() - t0)
            assert len(frame) == len(frames[k])
    rows = len(frames) * len(frames[0])
    with h5py.File(path, "r") as f:
        per_dataset = {
            f"{g}/{name}": ds.id.get_storage_size() / rows
            for g in ("particles", "contacts")
            for name, ds in f[g].items()
        }
    return dict(
        bytes=os.path.getsize(path) / rows,
        write=float(np.median(t_write)),
        read=float(np.median(t_read)),
        per_dataset=per_dataset,
    )


FILTERS = {
    "none": {},
    "lzf+shuffle": dict(compression="lzf", shuffle=True),
    "gzip1+shuffle": dict(compression="gzip", compression_opts=1, shuffle=True),
    "gzip4+shuffle": dict(compression="gzip", compression_opts=4, shuffle=True),
    "gzip6+shuffle": dict(compression="gzip", compression_opts=6, shuffle=True),
    "gzip4": dict(compression="gzip", compression_opts=4),
}


def compare_filters(frame: granel.Frame, directory: str) -> None:
    """Size and speed of HDF5 filters on one frame's rows as stored with
    precision="mixed" (the evidence for the filters granel.files.runfile uses)."""
    c = frame.contacts
    rows = {
        "id": frame.ids, "x": frame.x, "v": frame.v.astype("f4"), "omega": frame.omega.astype("f4"),
        "radius": frame.radius, "mass": frame.mass, "i": c.i.astype("i4"), "j": c.j.astype("i4"),
        "arm": (c.point - frame.x[c.i]).astype("f4"), "force": c.force.astype("f4"),
    }  # fmt: skip
    path = os.path.join(directory, "filters.h5")
    for name, opts in FILTERS.items():
        with h5py.File(path, "w") as f:
            t0 = time.perf_counter()
            for key, value in rows.items():
                f.create_dataset(key, data=value, chunks=(32768,) + value.shape[1:], **opts)
            f.flush()
            t_write = time.perf_counter() - t0
            size = sum(f[key].id.get_storage_size() for key in rows) / len(frame)
        t0 = time.perf_counter()
        with h5py.File(path, "r") as f:
            for key in rows:
                f[key][:]
        t_read = time.perf_counter() - t0
        print(f"    {name:14s} {size:6.1f} bytes/particle  write {1e3 * t_write:5.0f} ms  read {1e3 * t_read:4.0f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=100_000)
    parser.add_argument("--frames", type=int, default=5)
    args = parser.parse_args()
    t0 = time.perf_counter()
    first = silo_frame(args.particles)
    frames = [perturbed(first, k) for k in range(args.frames)]
    print(
        f"{args.frames} frames of {len(first)} particles, {len(first.contacts)} contacts "
        f"({len(first.contacts) / len(first):.2f} per particle, {int(first.contacts.is_wall.sum())} with walls); "
        f"built in {time.perf_counter() - t0:.1f} s"
    )
    raw = 8 * (1 + 3 * 3 + 2) + CONTACTS_PER_PARTICLE * 8 * (2 + 3 + 3)
    print(f"in memory (Frame, float64/int64): {raw:.0f} bytes per particle")
    with tempfile.TemporaryDirectory() as directory:
        for precision in ("mixed", "double"):
            r = bench(frames, precision, directory)
            print(
                f"precision={precision:6s}  {r['bytes']:6.1f} bytes/particle/frame  "
                f"write {1e3 * r['write']:5.0f} ms/frame  read {1e3 * r['read']:5.0f} ms/frame"
            )
            print("    " + "  ".join(f"{k}={v:.1f}" for k, v in r["per_dataset"].items()))
        print("filters on the rows of one frame, precision=mixed (without the run file's fletcher32):")
        compare_filters(first, directory)


if __name__ == "__main__":
    main()
