"""Wall contacts of ``fix wall/gran/region``: a silo base built of pieces, with a slit that opens.

The base of a drainage is three block regions with ``side out`` (left of the
slit, the slit |x| < 3, right of it), one ``fix wall/gran/region`` each; the
slit opens by ``unfix`` of its piece (``fix wall/gran`` planes cannot do it:
they refuse dynamic groups).  Side walls are planes.  Model and protocol as in
``lammps_packing.py`` (docs/physics.md's contact law, a loose random gas that
falls, a quench, then relaxation until static), at a smaller size.

What is checked:

* after settling, the frame's wall contacts (base pieces and side walls)
  carry the weight, every wall contact point lies on the base top (z = 0) or
  on a side wall, each piece's contacts lie on that piece, and LAMMPS's
  per-atom force is explained by the frame's contacts and gravity for every
  particle (no contact lost: a ``side out`` block gives one contact at most);
* after ``unfix`` of the slit piece and 1.5 tau, particles have fallen
  through the slit (centres below z = 0), no contact lies on the removed
  piece, the removed fix is no longer listed, contacts on the slit's edge
  faces (x = -3 or 3, z <= 0) come from the pieces that own them, and the
  force residual still vanishes to within the pair re-evaluation error;
* on a hand-made state, the limitation of region walls (one stored contact
  per particle per fix, the last) shows in :func:`wall_force_residual`: a
  particle in the corner of a ``side in`` box touches two faces, LAMMPS
  applies both forces but stores one.

Runs in about 15-20 s on one core (settling: 180,000 steps of 300 spheres).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granel.model.geometry import Block, SlitSilo
from granel.files.lammps_convert import LammpsFrameError
from granel.simulation.engines.lammps_extract import (
    define_contact_computes,
    frame_from_lammps,
    wall_force_residual,
    wall_gran_fix_ids,
    wall_gran_fixes,
)
from granel.simulation.engines.lammps_input import (
    BASE_PIECES,
    base_region_commands,
    block_region,
    box_commands,
    pair_commands,
    particle_commands,
    wall_commands,
    wall_law,
)
from granel.simulation.engines.lammps_library import new_lammps

pytestmark = pytest.mark.lammps

from tests.helpers import skip_without_lammps  # noqa: E402

skip_without_lammps()

from tests.lammps_packing import DENSITY, DT, GAMMA_N, GAMMA_T, KN, LAW, MU_P  # noqa: E402

N = 300
WIDTH = 10.0
DEPTH = 8.0
SLIT = 3.0  # half-width of the slit
HALF = 0.5 * WIDTH
SILO = SlitSilo(WIDTH, DEPTH, 2 * SLIT)
BOX_BOTTOM = -4.0  # the box reaches below the base so that particles can fall through
PIECES = BASE_PIECES  # ("base_left", "base_slit", "base_right"): left of the slit, the slit, right of it


def _ke_per_particle(lmp, n):
    v = lmp.numpy.extract_atom("v")[:n]
    w = lmp.numpy.extract_atom("omega")[:n]
    m = lmp.numpy.extract_atom("rmass")[:n]
    r = lmp.numpy.extract_atom("radius")[:n]
    return float(
        (0.5 * np.sum(m * np.einsum("ij,ij->i", v, v)) + 0.5 * np.sum(0.4 * m * r**2 * np.einsum("ij,ij->i", w, w)))
        / n
    )


WALL_LAW = wall_law(LAW)


def _settled_on_pieces(seed=2, ke_tol=1e-6, f_tol=1e-3, quench_ke=1e-5, requench=10, chunk=2000, max_steps=400_000):
    """Settle N spheres on the three base pieces; returns the live LAMMPS instance and the steps run.

    ``lammps_packing.settled_packing``'s protocol on a base of region pieces:
    a loose random gas (no lattice) falls under gravity with docs/physics.md's
    model; once the kinetic energy per particle is below ``quench_ke`` the
    velocities and spins are zeroed (a quench, repeated every ``requench``
    chunks if needed) until LAMMPS's net force on every particle is below
    ``f_tol`` m g and the kinetic energy per particle below ``ke_tol``.  The
    kinetic-energy bound is looser than there: in a packing only 3-4 layers
    deep a few surface spheres keep rolling without dissipation (no rolling
    resistance), and the test needs the forces, not their stillness.  Seed 2
    settles in about 180,000 steps (8 s); other seeds take up to 290,000.
    """
    fill_height = 2.0 * N * (math.pi / 6.0) / (0.6 * WIDTH * DEPTH) + 1.0
    eps = 1e-3
    lmp = new_lammps()
    fill = Block((-HALF + 0.5 + eps, 0.0, 0.5 + eps), (HALF - 0.5 - eps, DEPTH, fill_height))
    lmp.commands_list(
        box_commands(SILO, BOX_BOTTOM, fill_height + 2.0)
        + [block_region("fill", fill), f"create_atoms 1 random {N} {seed} fill overlap 1.0 maxtry 10000"]
        + particle_commands("all", 1.0, DENSITY)
        + ["velocity all set 0 0 0"]
        + pair_commands(LAW)
        + ["neighbor 0.2 bin", "neigh_modify delay 0 every 1 check yes", f"timestep {DT!r}",
           "fix integrate all nve/sphere", "fix gravity all gravity 1.0 vector 0 0 -1", "thermo 0"]
        + base_region_commands(SILO)
        + wall_commands(SILO, LAW)
    )
    define_contact_computes(lmp)
    assert lmp.get_natoms() == N
    steps, since = 0, None
    while True:
        lmp.command(f"run {chunk}")
        steps += chunk
        ke = _ke_per_particle(lmp, N)
        fmax = float(np.max(np.linalg.norm(lmp.numpy.extract_atom("f")[:N], axis=1)))
        if since is not None:
            since += 1
            if ke < ke_tol and fmax < f_tol:
                return lmp, steps
        if (since is None and ke < quench_ke) or (since is not None and since >= requench):
            lmp.command("velocity all set 0.0 0.0 0.0")
            lmp.command("set group all omega 0.0 0.0 0.0")
            since = 0
        if steps >= max_steps:
            lmp.close()
            raise RuntimeError(f"not settled after {steps} steps: KE {ke:.3g}, max |f| {fmax:.3g}")


@pytest.fixture(scope="module")
def silo():
    """The LAMMPS instance: settled, then the slit opened; frames of both states."""
    lmp, steps = _settled_on_pieces()
    try:
        out = {"steps": steps}
        out["fixes_before"] = wall_gran_fixes(lmp)
        out["closed"] = frame_from_lammps(lmp)
        out["closed_res"] = wall_force_residual(lmp, out["closed"], 1.0)
        out["closed_by_piece"] = {p: frame_from_lammps(lmp, pair_compute=None, wall_fixes=(p,)) for p in PIECES}

        lmp.command("unfix base_slit")  # open the slit
        lmp.command(f"run {int(round(1.5 / DT))}")
        out["fixes_after"] = wall_gran_fix_ids(lmp)
        out["open"] = frame_from_lammps(lmp)
        out["open_res"] = wall_force_residual(lmp, out["open"], 1.0)
        n = len(out["open"])
        out["open_f"] = np.array(lmp.numpy.extract_atom("f")[:n], copy=True)
        out["open_torque"] = np.array(lmp.numpy.extract_atom("torque")[:n], copy=True)
        out["open_by_piece"] = {
            p: frame_from_lammps(lmp, pair_compute=None, wall_fixes=(p,)) for p in ("base_left", "base_right")
        }
        with pytest.raises(LammpsFrameError, match="no fix"):
            frame_from_lammps(lmp, wall_fixes=("base_slit",))
    finally:
        lmp.close()
    return out


def _contact_force_scale(frame):
    """Per particle: the sum of |F_k| over its contacts."""
    c = frame.contacts
    mag = np.zeros(len(frame))
    np.add.at(mag, c.i, np.linalg.norm(c.force, axis=1))
    pp = ~c.is_wall
    np.add.at(mag, c.j[pp], np.linalg.norm(c.force[pp], axis=1))
    return mag


def test_region_fixes_are_found(silo):
    assert silo["fixes_before"] == {
        "walls": "wall/gran",
        "base_left": "wall/gran/region",
        "base_slit": "wall/gran/region",
        "base_right": "wall/gran/region",
    }
    assert silo["fixes_after"] == ["walls", "base_left", "base_right"]


def test_settled_walls_carry_the_weight(silo):
    frame = silo["closed"]
    c = frame.contacts
    w = c.is_wall
    weight = frame.mass.sum() * 1.0
    lift = c.force[w, 2].sum()
    by_piece = {p: float(f.contacts.force[:, 2].sum() / weight) for p, f in silo["closed_by_piece"].items()}
    print(
        f"\nsettled after {silo['steps']} steps: wall contacts carry {lift / weight:.6f} of the weight; "
        "by piece " + ", ".join(f"{p} {v:.4f}" for p, v in by_piece.items())
    )
    assert lift == pytest.approx(weight, rel=1e-2)
    assert abs(c.force[w, 0].sum()) < 1e-2 * weight
    # the three pieces together carry the weight (side walls carry friction only)
    assert sum(by_piece.values()) == pytest.approx(lift / weight, rel=0.05)
    assert all(v > 0.1 for v in by_piece.values()), "each piece carries part of the packing"


def test_settled_contact_points_lie_on_the_walls(silo):
    frame = silo["closed"]
    c = frame.contacts
    w = c.is_wall
    p = c.point[w]
    on_side = np.isclose(np.abs(p[:, 0]), HALF, rtol=0, atol=1e-12)
    on_base = np.isclose(p[:, 2], 0.0, rtol=0, atol=1e-12) & (np.abs(p[:, 0]) <= HALF)
    assert np.all(on_side | on_base)
    assert on_base.sum() > 0.5 * WIDTH * DEPTH * 0.5, "a settled layer touches the base everywhere"
    dist = np.linalg.norm(p - frame.x[c.i[w]], axis=1)
    assert np.all(dist < frame.radius[c.i[w]])
    # each piece's contacts lie on its own top face (its edges included)
    lims = {"base_left": (-np.inf, -SLIT), "base_slit": (-SLIT, SLIT), "base_right": (SLIT, np.inf)}
    for piece, f in silo["closed_by_piece"].items():
        pc = f.contacts.point
        lo, hi = lims[piece]
        assert len(pc) > 0
        assert np.allclose(pc[:, 2], 0.0, rtol=0, atol=1e-12), piece
        assert np.all((pc[:, 0] >= lo - 1e-12) & (pc[:, 0] <= hi + 1e-12)), piece
        assert np.all(f.contacts.force[:, 2] > 0), f"{piece}: the base pushes up"


def test_settled_no_contact_is_lost(silo):
    """LAMMPS's f = frame contacts + m g, particle by particle (side-out blocks: one contact at most)."""
    frame, res = silo["closed"], silo["closed_res"]
    scale = _contact_force_scale(frame)
    rel = np.linalg.norm(res, axis=1) / np.maximum(scale, 1.0)
    print(f"\nclosed base: max |f - contacts - m g| = {np.abs(res).max():.2e} m g; max relative {rel.max():.2e}")
    assert rel.max() < 1e-6


def test_open_slit_particles_fall_through(silo):
    frame = silo["open"]
    c = frame.contacts
    w = c.is_wall
    p = c.point[w]
    below = frame.x[:, 2] < 0.0
    print(
        f"\nafter 1.5 tau: {below.sum()} centres below z = 0 (lowest {frame.x[:, 2].min():.3f}); "
        f"{w.sum()} wall contacts, {np.sum(np.isclose(np.abs(p[:, 0]), SLIT, atol=1e-12))} on the slit's edges"
    )
    assert below.sum() >= 5
    assert np.all(np.abs(frame.x[below, 0]) < SLIT), "only through the slit"
    # nothing touches the removed piece: no contact point inside the slit
    assert not np.any(np.abs(p[:, 0]) < SLIT - 1e-12)
    on_side = np.isclose(np.abs(p[:, 0]), HALF, rtol=0, atol=1e-12)
    on_base = np.isclose(p[:, 2], 0.0, rtol=0, atol=1e-12)
    on_edge_face = np.isclose(np.abs(p[:, 0]), SLIT, rtol=0, atol=1e-12) & (p[:, 2] <= 1e-12)
    assert np.all(on_side | on_base | on_edge_face)
    for piece, sign in (("base_left", -1.0), ("base_right", 1.0)):
        pc = silo["open_by_piece"][piece].contacts.point
        assert np.all(sign * pc[:, 0] >= SLIT - 1e-12), f"{piece}'s contacts lie on its side of the slit"


def test_open_slit_no_contact_is_lost(silo):
    """In the flow, the residual is the pair re-evaluation error, not a missing contact.

    ``compute pair/local`` evaluates the damping with the full-step velocities
    v_n = v_(n-1/2) + (dt/2) f_n/m, the step with v_(n-1/2); per contact the
    difference is at most m_eff gamma (dt/2) (|a_i - a_j| + |R_i alpha_i +
    R_j alpha_j|) (gamma_n = gamma_t; a = f/m, alpha = torque/I from LAMMPS),
    times (1 + mu) where the Coulomb limit follows the changed normal force.
    A lost wall contact would leave its whole force, some 1e2-1e3 times more.
    """
    frame, res, f, torque = silo["open"], silo["open_res"], silo["open_f"], silo["open_torque"]
    c = frame.contacts
    pp = ~c.is_wall
    i, j = c.i[pp], c.j[pp]
    m, R = frame.mass, frame.radius
    a = f / m[:, None]
    alpha = torque / (0.4 * m * R**2)[:, None]
    meff = m[i] * m[j] / (m[i] + m[j])
    assert GAMMA_N == GAMMA_T
    dv = np.linalg.norm(a[i] - a[j], axis=1) + np.linalg.norm(R[i, None] * alpha[i] + R[j, None] * alpha[j], axis=1)
    per_contact = (1.0 + MU_P) * meff * GAMMA_N * 0.5 * DT * dv
    bound = np.zeros(len(frame))
    np.add.at(bound, i, per_contact)
    np.add.at(bound, j, per_contact)
    r = np.linalg.norm(res, axis=1)
    scale = _contact_force_scale(frame)
    touching = bound > 0
    print(
        f"\nopen slit: |f - contacts - m g| max {r.max():.2e} m g; "
        f"max of residual / bound {np.max(r[touching] / bound[touching]):.2f}; "
        f"max relative to max(sum |F_k|, m g) {np.max(r / np.maximum(scale, 1.0)):.1e}; "
        f"particles without pair contacts: max {r[~touching].max() if (~touching).any() else 0.0:.1e}"
    )
    assert np.all(r <= bound + 1e-9)
    assert np.all(r[~touching] < 1e-9), "wall-only and free particles: stored wall forces are the applied ones"


# --------------------------------------------------------------------------
# the documented limitation on a hand-made state


def test_side_in_corner_loses_a_contact():
    """A particle in the corner of a ``side in`` box touches two faces; the fix stores only one."""
    lmp = new_lammps()
    try:
        lmp.commands_list(
            [
                "units lj",
                "atom_style sphere",
                "boundary f f f",
                "comm_modify vel yes",
                "region box block -6 6 -6 6 -1 6 units box",
                "create_box 1 box",
                "create_atoms 1 single -4.505 0.0 0.495 units box",  # overlaps x = -5 and z = 0 by 0.005
                "create_atoms 1 single 1.0 0.0 0.498 units box",  # on the floor only, overlap 0.002
                *particle_commands("all", 1.0, DENSITY),
                *pair_commands(LAW),
                f"timestep {DT!r}",
                "fix integrate all nve/sphere",
                "region cage block -5 5 -5 5 0 10 side in units box",
                f"fix cage all wall/gran/region {WALL_LAW} region cage contacts",
            ]
        )
        define_contact_computes(lmp)
        lmp.command("run 0")
        frame = frame_from_lammps(lmp)
        res = wall_force_residual(lmp, frame, gravity=0.0)
        with pytest.raises(ValueError, match="gravity"):
            wall_force_residual(lmp, frame, gravity=(0.0, 1.0))
        lmp.command("run 0")
        assert np.allclose(wall_force_residual(lmp, frame, gravity=(0.0, 0.0, 0.0)), res)
    finally:
        lmp.close()
    row = {int(k): r for r, k in enumerate(frame.ids)}
    c = frame.contacts
    assert len(c) == 2 and np.all(c.is_wall)
    # the frame holds one contact per particle; the corner particle's applied force is KN * 0.005 on
    # each of the two faces, one of which is missing from the frame and shows up in the residual
    corner, floor = row[1], row[2]
    assert np.count_nonzero(c.i == corner) == 1
    missing = KN * 0.005
    assert np.linalg.norm(res[corner]) == pytest.approx(missing, rel=1e-9)
    assert np.linalg.norm(res[floor]) < 1e-9 * KN * 0.002
