"""A synthetic silo-sized frame for benchmarks (not physics: timing and sizes only).

Particles are placed at random (uniform) in a quasi-3D silo 150d wide, 8d
deep (periodic) and as tall as a packing fraction of 0.6 needs; every pair
closer than one diameter becomes a contact with its point at the middle of
the overlap and a random force, and particles touching the base or the side
walls get wall contacts. With 100,000 particles this gives about 250,000
contacts, the size of the study's wide silo.
"""

import numpy as np
from scipy.spatial import cKDTree

import granel


def synthetic_silo_frame(n=100_000, width=150.0, depth=8.0, phi=0.6, seed=0, time=0.0):
    rng = np.random.default_rng(seed)
    height = n * (np.pi / 6.0) / (phi * width * depth)
    box = granel.Box([-width / 2, 0.0, 0.0], [width / 2, depth, height + 10.0], (False, True, False))
    x = rng.uniform([-width / 2 + 0.5, 0.0, 0.5], [width / 2 - 0.5, depth, height], (n, 3))
    x = x[np.argsort(x[:, 2], kind="stable")]  # ids in pouring order: bottom first
    v = 0.05 * rng.normal(size=(n, 3)) + np.column_stack([np.zeros(n), np.zeros(n), -0.5 * np.exp(-np.abs(x[:, 0]) / 10)])
    omega = 0.1 * rng.normal(size=(n, 3))
    tree = cKDTree(x, boxsize=None)
    pairs = tree.query_pairs(1.0, output_type="ndarray")
    # periodic neighbours in y through the boundary
    shifted = cKDTree(x + np.array([0.0, depth, 0.0]))
    extra = tree.query_ball_tree(shifted, 1.0)
    wrap = np.array([(i, j) for i, js in enumerate(extra) for j in js if i != j], dtype=np.int64).reshape(-1, 2)
    pairs = np.vstack([pairs, wrap])
    d = box.minimum_image(x[pairs[:, 1]] - x[pairs[:, 0]])
    point = x[pairs[:, 0]] + 0.5 * d
    force = -d * rng.uniform(0.5, 50.0, (len(pairs), 1)) + rng.normal(size=(len(pairs), 3))
    near_base = np.flatnonzero(x[:, 2] < 0.6)
    near_wall = np.flatnonzero(np.abs(x[:, 0]) > width / 2 - 0.6)
    wall_i = np.concatenate([near_base, near_wall])
    wall_point = x[wall_i].copy()
    wall_point[: len(near_base), 2] = 0.0
    wall_point[len(near_base) :, 0] = np.sign(x[near_wall, 0]) * width / 2
    wall_force = rng.normal(size=(len(wall_i), 3))
    contacts = granel.Contacts(
        np.concatenate([pairs[:, 0], wall_i]),
        np.concatenate([pairs[:, 1], np.full(len(wall_i), -1)]),
        np.vstack([point, wall_point]),
        np.vstack([force, wall_force]),
    )
    ids = np.arange(1, n + 1)
    return granel.Frame(time, ids, x, v, omega, np.full(n, 0.5), np.ones(n), box, contacts)
