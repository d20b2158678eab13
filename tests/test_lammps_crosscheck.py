"""Cross-checks of granel against LAMMPS on a packing settled by LAMMPS itself.

One packing (about 600 spheres, 10d wide, periodic depth 8d) is settled once
per module by ``lammps_packing.settled_packing`` (about 25-40 s on one core)
and converted with ``granel.simulation.engines.lammps_extract.frame_from_lammps``.  The
tests then check, each independently of granel's own contact model:

* the walls carry the weight;
* every particle is in force balance with its stored contacts;
* the stored contacts reproduce LAMMPS's own per-atom force ``f``;
* Coulomb's limit holds contact by contact;
* ``granel.measure``'s contact stress obeys the static virial identity, and
  the bulk packing fraction is that of a random packing.

Figures measured when this was written (seed 1, LAMMPS 22Jul2025 wheel):
walls carry 1.000005 of the weight; max per-particle residual 9.9e-5 m g
(median 1.1e-5); contacts vs LAMMPS f: max 9.4e-8 m g, i.e. 1e-7 of the
per-particle contact-force sum; stress identity within 1e-5 of |zz|.
"""

from __future__ import annotations

import numpy as np
import pytest

from granel import Box
from granel.model.geometry import SlitSilo
from granel.files.lammps_convert import LammpsFrameError
from granel.simulation.engines.lammps_extract import define_contact_computes, frame_from_lammps
from granel.simulation.engines.lammps_input import box_commands, pair_commands, particle_commands, wall_commands
from granel.simulation.engines.lammps_library import new_lammps

pytestmark = pytest.mark.lammps

from tests.helpers import net_contact_force, skip_without_lammps  # noqa: E402

skip_without_lammps()

from tests.lammps_packing import DENSITY, KN, LAW, MU_P, MU_W, settled_packing  # noqa: E402


@pytest.fixture(scope="module")
def packing():
    frame, info = settled_packing(n=600, width=10.0, depth=8.0, seed=1)
    return frame, info


def _weight(frame, info):
    return frame.mass[:, None] * info["g_vec"][None, :]


# --------------------------------------------------------------------------
# the frame itself


def test_frame_structure(packing):
    frame, info = packing
    c = frame.contacts
    assert len(frame) == info["n"] == 600
    assert np.unique(frame.ids).size == len(frame)
    assert np.all(frame.box.periodic == [False, True, False])
    assert np.allclose(frame.box.lengths[:2], [10.0, 8.0])
    pp = ~c.is_wall
    assert pp.sum() > 2 * len(frame), "a settled packing has mean coordination above 4"
    # each pair once
    key = np.sort(np.stack([c.i[pp], c.j[pp]], 1), axis=1)
    assert np.unique(key, axis=0).shape[0] == key.shape[0]
    # contact point: middle of the overlap, R_i - delta/2 from centre i (minimum image)
    d = frame.box.minimum_image(frame.x[c.i[pp]] - frame.x[c.j[pp]])
    r = np.linalg.norm(d, axis=1)
    delta = frame.radius[c.i[pp]] + frame.radius[c.j[pp]] - r
    assert np.all(delta > 0) and np.all(delta < 0.01), "touching pairs only, small overlaps"
    arm = np.linalg.norm(c.point[pp] - frame.x[c.i[pp]], axis=1)
    assert np.allclose(arm, frame.radius[c.i[pp]] - delta / 2, rtol=0, atol=1e-12)
    # the pair contact point lies between the centres
    dx_j = frame.box.minimum_image(c.point[pp] - frame.x[c.j[pp]])
    assert np.allclose(np.linalg.norm(dx_j, axis=1), frame.radius[c.j[pp]] - delta / 2, atol=1e-12)
    # wall contact points lie on a wall, at most one radius from the centre
    w = c.is_wall
    on_side = np.isclose(np.abs(c.point[w, 0]), 5.0, atol=1e-12)
    on_base = np.isclose(c.point[w, 2], 0.0, atol=1e-12)
    assert np.all(on_side | on_base)
    assert np.all(np.linalg.norm(c.point[w] - frame.x[c.i[w]], axis=1) < frame.radius[c.i[w]])
    assert info["ke_per_particle"] < 1e-8


def test_walls_carry_the_weight(packing):
    frame, info = packing
    c = frame.contacts
    weight = frame.mass.sum() * info["gravity"]
    lift = c.force[c.is_wall, 2].sum()
    print(f"\nwall contacts carry {lift / weight:.7f} of the weight ({lift:.4f} of {weight:.1f} m g)")
    assert lift == pytest.approx(weight, rel=1e-2)
    # and the side walls push equally from both sides
    fx = c.force[c.is_wall, 0].sum()
    assert abs(fx) < 1e-2 * weight


def test_each_particle_is_in_force_balance(packing):
    """Sum of contact forces + m g on every particle nearly cancels.

    Tolerance 1e-3 m g: the packing is settled until LAMMPS's own per-atom
    force is below 1e-4 m g everywhere, and the stored contacts equal that
    force to ~1e-7 m g (next test), so 1e-3 leaves a 10x margin; a missing
    contact, a missing wall force, a wrong sign or the normal part without
    the tangential one each leaves a residual of the order of a contact force,
    0.1-30 m g here.
    """
    frame, info = packing
    res = np.linalg.norm(net_contact_force(frame) + _weight(frame, info), axis=1) / (frame.mass * info["gravity"])
    print(
        f"\nper-particle residual |sum F + m g| / m g: max {res.max():.2e}, "
        f"99% {np.quantile(res, 0.99):.2e}, median {np.median(res):.2e}"
    )
    assert res.max() < 1e-3
    assert np.quantile(res, 0.9) < 1e-4


def test_contacts_reproduce_lammps_total_force(packing):
    """Sum over contacts and walls, plus gravity, equals LAMMPS's per-atom ``f``.

    compute pair/local re-evaluates the pair forces with full-step velocities
    while ``f`` holds the ones computed with half-step velocities; the
    difference is m_eff gamma dt |a| / 2, ~1e-9 m g at the accelerations
    (< 1e-4 g) of this packing.  Measured: ~1e-7 of the contact-force sum.
    """
    frame, info = packing
    contact_sum = net_contact_force(frame)
    lammps_contacts = info["f"] - _weight(frame, info)  # LAMMPS's force minus gravity
    diff = np.linalg.norm(contact_sum - lammps_contacts, axis=1)
    rel = diff / np.linalg.norm(lammps_contacts, axis=1)
    # scale of the individual contact forces acting on each particle
    c = frame.contacts
    mag = np.zeros(len(frame))
    np.add.at(mag, c.i, np.linalg.norm(c.force, axis=1))
    np.add.at(mag, c.j[~c.is_wall], np.linalg.norm(c.force[~c.is_wall], axis=1))
    print(
        f"\ncontacts vs LAMMPS f: max |diff| {diff.max():.2e} m g, max relative {rel.max():.2e}, "
        f"max relative to sum |F_k| {np.max(diff / mag):.2e}"
    )
    assert rel.max() < 1e-6
    assert np.max(diff / mag) < 1e-6
    # the total (with gravity) too: LAMMPS's residual force equals granel's
    assert np.max(np.abs(contact_sum + _weight(frame, info) - info["f"])) < 1e-6


def test_coulomb_limit(packing):
    frame, info = packing
    c = frame.contacts
    pp = ~c.is_wall
    d = frame.box.minimum_image(frame.x[c.i[pp]] - frame.x[c.j[pp]])
    n = d / np.linalg.norm(d, axis=1)[:, None]
    fn = np.einsum("ij,ij->i", c.force[pp], n)
    ft = np.linalg.norm(c.force[pp] - fn[:, None] * n, axis=1)
    assert np.all(fn > 0), "a static packing has repulsive normal forces only"
    ratio = ft / np.abs(fn)
    print(
        f"\n|F_t|/|F_n| particle pairs: max {ratio.max():.6f} (mu = {MU_P}), "
        f"{np.mean(ratio > MU_P * (1 - 1e-6)):.1%} at the limit"
    )
    assert np.all(ft <= MU_P * np.abs(fn) * (1 + 1e-9) + 1e-12)
    # walls: normal along x for the side walls, z for the base
    w = c.is_wall
    normal_axis = np.where(np.isclose(c.point[w, 2], 0.0, atol=1e-12), 2, 0)
    fw = c.force[w]
    fnw = np.abs(fw[np.arange(w.sum()), normal_axis])
    ftw = np.sqrt(np.sum(fw**2, axis=1) - fnw**2)
    assert np.all(ftw <= MU_W * fnw * (1 + 1e-9) + 1e-12)


# --------------------------------------------------------------------------
# measurement against a static identity


def _measure_api():
    """granel's measurement API (a missing one fails the tests that use it, never skips them)."""
    import granel

    return granel.measure, granel.CellGrid


def test_contact_stress_obeys_the_static_virial_identity(packing):
    """Sum over cells of T V = sum_walls x_c (x) F + sum_particles m x (x) g.

    Sum over cells of V T = sum_l sum_k (x_c - x_l) (x) F_k.  A contact between
    particles appears twice, with the same point and opposite forces, so its
    x_c (x) F terms cancel; what is left of sum_l sum_k x_c (x) F_k is the wall
    contacts'.  In equilibrium sum_k F_k = -m_l g for each particle l, so
    -sum_l x_l (x) sum_k F_k = sum_l m_l x_l (x) g.  Rows x and z only: across
    the periodic y boundary the two copies of a contact point differ by the
    period in y, which adds L e_y (x) F to row y.
    """
    measure, CellGrid = _measure_api()
    frame, info = packing
    grid = CellGrid.for_box(frame.box, cell=(2.5, 8.0, 2.5))
    ds = measure(frame, grid)
    T = ds["T"].transpose("x", "y", "z", "i", "j").values
    assert np.all(np.isfinite(T)), "every cell of this grid lies inside the box"
    total = np.sum(T, axis=(0, 1, 2)) * grid.cell_volume

    c = frame.contacts
    w = c.is_wall
    expected = np.einsum("ki,kj->ij", c.point[w], c.force[w]) + np.einsum(
        "k,ki,j->ij", frame.mass, frame.x, info["g_vec"]
    )
    zz = abs(expected[2, 2])
    err = {name: abs(total[a, b] - expected[a, b]) / zz for name, (a, b) in
           {"xx": (0, 0), "zz": (2, 2), "xz": (0, 2), "zx": (2, 0)}.items()}
    print(
        f"\nsum T V (xx, zz, xz) = ({total[0, 0]:.3f}, {total[2, 2]:.3f}, {total[0, 2]:.3f}); identity "
        f"({expected[0, 0]:.3f}, {expected[2, 2]:.3f}, {expected[0, 2]:.3f}); "
        + ", ".join(f"{k} {v:.1e}" for k, v in err.items())
        + " of |zz|"
    )
    assert total[2, 2] < 0 and total[0, 0] < 0, "a packing under gravity is compressed"
    for name, e in err.items():
        assert e < 1e-2, f"{name}: {e:.3g} of |zz|"


def test_bulk_packing_fraction(packing):
    measure, CellGrid = _measure_api()
    frame, info = packing
    grid = CellGrid.for_box(frame.box, cell=(2.5, 8.0, 2.5))
    ds = measure(frame, grid)
    phi = ds["phi"].transpose("x", "y", "z").values
    xc = ds["x"].values
    zc = ds["z"].values
    half_x, half_z = 1.25, 1.25
    top = frame.x[:, 2].max() + 0.5
    xwall = info["walls"]["x"]
    inner_x = (xc - half_x >= xwall[0] + 1.5) & (xc + half_x <= xwall[1] - 1.5)
    inner_z = (zc - half_z >= 1.5) & (zc + half_z <= top - 1.5)
    bulk = phi[np.ix_(inner_x, np.ones(phi.shape[1], bool), inner_z)]
    print(f"\nbulk phi ({bulk.size} cells): {np.round(bulk.ravel(), 4).tolist()}; packing top z = {top:.2f}")
    assert bulk.size >= 2
    assert np.all((bulk > 0.55) & (bulk < 0.70))
    # phi over the whole grid counts every sphere's volume once, less the caps
    # that poke through the walls (overlaps of ~1e-5 d: ~5e-7 d^3 in all)
    vin = grid.volume_in_box(frame.box) if hasattr(grid, "volume_in_box") else grid.cell_volume
    solid = np.nansum(phi * vin)
    c = frame.contacts
    w = c.is_wall
    R = frame.radius[c.i[w]]
    h = R - np.linalg.norm(frame.x[c.i[w]] - c.point[w], axis=1)
    caps = np.sum(np.pi * h**2 * (3 * R - h) / 3)
    assert solid == pytest.approx(np.sum(4 / 3 * np.pi * frame.radius**3) - caps, rel=1e-11)


# --------------------------------------------------------------------------
# the converter on hand-made states


def _two_sphere_lammps():
    """Three spheres: a pair across the periodic y boundary, one on the base."""
    lmp = new_lammps()
    silo = SlitSilo(6.0, 4.0)  # side walls at x = -3, 3 (no sphere touches them), base at z = 0
    lmp.commands_list(
        box_commands(silo, 0.0, 4.0)
        + [
            "create_atoms 1 single 0.0 0.2 2.0 units box",  # id 1
            "create_atoms 1 single 0.0 3.21 2.0 units box",  # id 2: 0.99 from id 1 across y = 0
            "create_atoms 1 single 1.5 2.0 0.495 units box",  # id 3: on the base, overlap 0.005
        ]
        + particle_commands("all", 1.0, DENSITY)
        + pair_commands(LAW)
        + ["timestep 1e-4", "fix integrate all nve/sphere"]
        + wall_commands(silo, LAW)
    )
    define_contact_computes(lmp)
    lmp.command("run 0")
    return lmp


def test_converter_on_a_pair_across_the_periodic_boundary():
    lmp = _two_sphere_lammps()
    try:
        frame = frame_from_lammps(lmp, time=1.5)
        f = np.array(lmp.numpy.extract_atom("f")[: len(frame)], copy=True)
    finally:
        lmp.close()
    assert frame.time == 1.5
    assert isinstance(frame.box, Box) and np.all(frame.box.periodic == [False, True, False])
    c = frame.contacts
    assert len(c) == 2 and c.is_wall.sum() == 1
    row = {int(k): r for r, k in enumerate(frame.ids)}
    k = int(np.flatnonzero(~c.is_wall)[0])
    assert {int(c.i[k]), int(c.j[k])} == {row[1], row[2]}
    # overlap 0.01: normal force kn delta, repulsive, along the minimum-image line
    i = int(c.i[k])
    n = frame.box.minimum_image(frame.x[i] - frame.x[int(c.j[k])])
    n /= np.linalg.norm(n)
    assert np.allclose(c.force[k], KN * 0.01 * n, rtol=1e-9)
    # contact point at R - delta/2 = 0.495 from centre i, near i (not wrapped)
    assert np.allclose(c.point[k], frame.x[i] - 0.495 * n, atol=1e-12)
    # base contact of id 3: kn delta upward, at the foot of the perpendicular
    kw = int(np.flatnonzero(c.is_wall)[0])
    assert c.i[kw] == row[3] and c.j[kw] == -1
    assert np.allclose(c.force[kw], [0, 0, KN * 0.005], rtol=1e-9)
    assert np.allclose(c.point[kw], [1.5, 2.0, 0.0])
    # without gravity the per-atom f is the contacts' sum
    F = net_contact_force(frame)
    assert np.allclose(F, f, rtol=1e-12, atol=1e-9)


def test_converter_reports_missing_pieces():
    lmp = _two_sphere_lammps()
    try:
        with pytest.raises(LammpsFrameError, match="no compute"):
            frame_from_lammps(lmp, pair_compute="nope")
        with pytest.raises(LammpsFrameError, match="no fix"):
            frame_from_lammps(lmp, wall_fixes=("nope",))
        lmp.command("fix plain all wall/gran hooke 2e5 NULL 50 NULL 0.5 1 xplane -3 3")
        with pytest.raises(LammpsFrameError, match="contacts"):
            frame_from_lammps(lmp)  # auto-detected wall fix without the contacts keyword
        lmp.command("unfix plain")
        assert len(frame_from_lammps(lmp, pair_compute=None).contacts) == 1  # walls only
        assert len(frame_from_lammps(lmp, wall_fixes=()).contacts) == 1  # pairs only
    finally:
        lmp.close()


def test_import_error_names_the_fix(monkeypatch):
    import importlib.util

    from granel.simulation.engines import lammps_library

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "lammps" else real(name, *a))
    with pytest.raises(ImportError, match=r"pip install -e \.\[lammps\]"):
        lammps_library.import_lammps()
