"""Hard-particle Monte Carlo (pyrmb.bodies.packing).

Hard-particle Monte Carlo (pyrmb.bodies.packing): overlap tests checked by independent geometry,
overlap-free and reproducible packings, option errors, and the hard-sphere contact value.
"""

import math

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import cKDTree

from pyrmb.bodies import quaternion
from pyrmb.bodies.packing import (
    CUBE_SIDE,
    HardParticleMC,
    HardShape,
    PackingError,
    box_side,
    equilibrium_configuration,
    overlaps,
)

SPHERE = HardShape.sphere()
CUBE = HardShape.cube()
H = CUBE_SIDE


# ---------------------------------------------------------------- independent geometry


def lp_slack(ca, Ra, cb, Rb, e):
    """The largest depth of a point inside both cubes, by linear programming.

    max t such that a point lies at depth >= t inside both cubes (half-side e); > 0 iff the
    interiors intersect.  Linear program in (x, t), independent of the separating-axis test.
    """
    rows, rhs = [], []
    for c, R in ((ca, Ra), (cb, Rb)):
        for k in range(3):
            n = R[:, k]
            for sgn in (1.0, -1.0):
                rows.append(np.r_[sgn * n, 1.0])
                rhs.append(e + sgn * n @ c)
    res = linprog(
        c=[0, 0, 0, -1.0],
        A_ub=np.array(rows),
        b_ub=np.array(rhs),
        bounds=[(None, None)] * 3 + [(None, e)],
        method="highs",
    )
    assert res.status == 0
    return -res.fun


def cube_edges(c, R, h):
    """The 12 edges of a cube as (start (12, 3), end (12, 3)) in the lab frame."""
    s = 0.5 * h
    corners = np.array([[x, y, z] for x in (-s, s) for y in (-s, s) for z in (-s, s)])
    pairs = [
        (a, b) for a in range(8) for b in range(a + 1, 8) if np.count_nonzero(corners[a] != corners[b]) == 1
    ]
    a = np.array([corners[p[0]] for p in pairs]) @ R.T + c
    b = np.array([corners[p[1]] for p in pairs]) @ R.T + c
    return a, b


def segments_enter_box(a, b, c, R, e):
    """Whether any segment a->b passes through the open box.

    Does any segment a->b pass through the open box (centre c, axes R, half-side e)?
    Liang-Barsky clipping in the box frame.
    """
    pa = (a - c) @ R
    u = (b - a) @ R
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    ok = np.ones(len(a), dtype=bool)
    for k in range(3):
        par = np.abs(u[:, k]) < 1e-300
        ok &= ~par | (np.abs(pa[:, k]) < e)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (-e - pa[:, k]) / u[:, k]
            tb = (e - pa[:, k]) / u[:, k]
        lo = np.where(par, -np.inf, np.minimum(ta, tb))
        hi = np.where(par, np.inf, np.maximum(ta, tb))
        t0 = np.maximum(t0, lo)
        t1 = np.minimum(t1, hi)
    return bool(np.any(ok & (t0 < t1)))


def independent_overlaps(p):
    """Overlapping pairs of a Packing by independent geometry.

    Overlapping pairs of a Packing by geometry written here: sphere pairs by distance, sphere-
    cube pairs by the clamped closest point, cube pairs by edge clipping (two equal convex cubes
    with intersecting interiors have an edge of one crossing the interior of the other, up to
    measure-zero coplanar contacts).
    """
    L = p.L
    R = quaternion.rotation_matrix(p.theta)
    tree = cKDTree(np.mod(p.q, L), boxsize=L)
    reach = 2 * max(s.circumradius for s in p.shapes)
    bad = []
    for i, j in tree.query_pairs(reach):
        si, sj = p.shapes[p.species[i]], p.shapes[p.species[j]]
        d = p.q[j] - p.q[i]
        d -= L * np.rint(d / L)
        if si.kind == sj.kind == "sphere":
            hit = np.linalg.norm(d) < si.size + sj.size
        elif si.kind == sj.kind == "cube":
            ci, cj = np.zeros(3), d
            hit = segments_enter_box(
                *cube_edges(ci, R[i], si.size), cj, R[j], sj.size / 2
            ) or segments_enter_box(*cube_edges(cj, R[j], sj.size), ci, R[i], si.size / 2)
        else:
            if si.kind == "cube":
                i_c, s_c, s_s, off = i, si, sj, d
            else:
                i_c, s_c, s_s, off = j, sj, si, -d
            local = R[i_c].T @ off
            closest = np.clip(local, -s_c.size / 2, s_c.size / 2)
            hit = np.linalg.norm(local - closest) < s_s.size
        if hit:
            bad.append((i, j))
    return bad


def random_cube_pairs(n, seed):
    rng = np.random.default_rng(seed)
    th = quaternion.random_unit(rng, 2 * n).reshape(n, 2, 4)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    dist = rng.uniform(0.9 * H, 2 * CUBE.circumradius, n)  # the whole undecided range
    return th, direction * dist[:, None]


# ---------------------------------------------------------------- overlap tests


def test_separating_axis_matches_linear_program():
    th, d = random_cube_pairs(300, seed=1)
    n_over = 0
    for k in range(len(d)):
        q = np.array([[50.0, 50, 50], 50 + d[k]])
        sat = bool(overlaps(q, th[k], [0, 0], [CUBE], 100.0))
        R = quaternion.rotation_matrix(th[k])
        t = lp_slack(q[0], R[0], q[1], R[1], H / 2)
        if abs(t) > 1e-9:
            assert sat == (t > 0), (k, t)
        n_over += sat
    assert 50 < n_over < 250  # both outcomes are exercised


def test_separating_axis_against_point_sampling():
    th, d = random_cube_pairs(150, seed=2)
    g = (np.arange(21) / 20 - 0.5) * H  # grid spacing delta = H / 20
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    delta = H / 20
    for k in range(len(d)):
        R = quaternion.rotation_matrix(th[k])
        pts = grid @ R[0].T  # points of cube 0 (centre 0)
        local = (pts - d[k]) @ R[1]
        sampled = bool(np.any(np.all(np.abs(local) < H / 2, axis=1)))
        q = np.array([[50.0, 50, 50], 50 + d[k]])
        sat = bool(overlaps(q, th[k], [0, 0], [CUBE], 100.0))
        if sampled:
            assert sat, k  # a common point is proof of overlap
        t = lp_slack(np.zeros(3), R[0], d[k], R[1], H / 2)
        if t > delta * math.sqrt(3) / 2 * 1.001:  # a common ball of radius t holds a node
            assert sampled and sat, k


def test_sphere_cube_overlap_against_surface_sampling():
    rng = np.random.default_rng(3)
    u = (np.arange(41) / 40 - 0.5) * H
    a, b = np.meshgrid(u, u, indexing="ij")
    face = np.stack([a.ravel(), b.ravel(), np.full(a.size, H / 2)], -1)
    surf = np.concatenate([np.roll(sgn * face, r, axis=1) for sgn in (1, -1) for r in range(3)])
    for _ in range(200):
        th = quaternion.random_unit(rng, 2)
        d = rng.normal(size=3)
        d *= rng.uniform(1.0, 1.0 + CUBE.circumradius) / np.linalg.norm(d)
        q = np.array([[50.0, 50, 50], 50 + d])
        got = bool(overlaps(q, th, [0, 1], [SPHERE, CUBE], 100.0))
        R = quaternion.rotation_matrix(th[1])
        dist = np.min(np.linalg.norm(surf @ R.T + d, axis=1))  # to the sphere centre (origin)
        inside = np.all(np.abs(R.T @ (-d)) < H / 2)
        err = H / 40 * math.sqrt(2) / 2  # sampling error of dist
        if inside or dist < 1.0:
            assert got
        elif dist - err > 1.0:
            assert not got


def test_overlaps_uses_minimum_image():
    q = np.array([[0.1, 5, 5], [9.0, 5, 5]])  # 1.1 apart through the boundary
    assert overlaps(q, np.tile(quaternion.IDENTITY, (2, 1)), [0, 0], [SPHERE], 10.0) == [(0, 1)]
    q[1, 0] = 7.5
    assert overlaps(q, np.tile(quaternion.IDENTITY, (2, 1)), [0, 0], [SPHERE], 10.0) == []


# ---------------------------------------------------------------- packings


CASES = [
    ([SPHERE], [125], 0.001),
    ([SPHERE], [125], 0.1),
    ([SPHERE], [125], 0.3),
    ([SPHERE], [125], 0.5),
    ([CUBE], [125], 0.1),
    ([CUBE], [125], 0.3),
    ([CUBE], [125], 0.5),
    ([SPHERE, CUBE], [40, 40], 0.3),
    ([SPHERE, CUBE], [40, 40], 0.5),
    ([HardShape.sphere(0.7), CUBE], [30, 30], 0.2),
]


@pytest.mark.parametrize("shapes,counts,phi", CASES)
def test_packing_is_overlap_free(shapes, counts, phi):
    L = box_side(shapes, counts, phi)
    p = equilibrium_configuration(shapes, counts, L, seed=11)
    assert p.q.shape == (sum(counts), 3) and p.theta.shape == (sum(counts), 4)
    assert np.all((p.q >= 0) & (p.q < L))
    np.testing.assert_allclose(np.linalg.norm(p.theta, axis=1), 1.0, atol=1e-12)
    assert np.bincount(p.species, minlength=len(shapes)).tolist() == counts
    assert p.phi == pytest.approx(phi)
    assert p.min_gap > 0
    assert independent_overlaps(p) == []
    assert overlaps(p.q, p.theta, p.species, p.shapes, p.L) == []
    if phi >= 0.3:  # frozen steps tuned toward 40 %
        assert 0.25 < p.acceptance < 0.55
        if any(s.kind == "cube" for s in shapes):
            assert 0.25 < p.rotation_acceptance < 0.55


def test_independent_check_finds_planted_overlaps():
    shapes, counts = [SPHERE, CUBE], [20, 20]
    L = box_side(shapes, counts, 0.2)
    p = equilibrium_configuration(shapes, counts, L, seed=8, sweeps=20)
    cubes = np.flatnonzero(p.species == 1)
    spheres = np.flatnonzero(p.species == 0)
    q = p.q.copy()
    q[cubes[1]] = q[cubes[0]] + [0.9 * H, 0.3, 0.2]  # cube into cube
    q[spheres[0]] = q[cubes[2]] + [0.5 * H + 0.95, 0.0, 0.0]  # sphere into the face of a cube
    q[spheres[2]] = q[spheres[1]] + [1.2, 1.2, 0.8]  # sphere into sphere (1.87 < 2)
    q = np.mod(q, L)
    bad = p.__class__(**{**p.__dict__, "q": q})
    expect = {
        tuple(sorted(x)) for x in [(cubes[0], cubes[1]), (spheres[0], cubes[2]), (spheres[1], spheres[2])]
    }
    assert expect <= set(map(tuple, map(sorted, independent_overlaps(bad))))
    assert expect <= set(overlaps(q, p.theta, p.species, p.shapes, L))


def test_dense_cubes_are_orientationally_disordered():
    """Hard cubes at phi = 0.4 forget their aligned lattice start.

    phi = 0.4 (an isotropic fluid for hard cubes): the aligned lattice start must be forgotten.
    Order parameter over cube pairs: (sum_ab (u_a.v_b)^4 - 9/5) / (3 - 9/5), 1 aligned, 0 random.
    """
    L = box_side([CUBE], [125], 0.4)
    p = equilibrium_configuration([CUBE], [125], L, seed=9)
    R = quaternion.rotation_matrix(p.theta)
    s = (np.einsum("iak,jal->ijkl", R, R) ** 4).sum(axis=(2, 3))[np.triu_indices(len(R), 1)]
    assert (s.mean() - 1.8) / 1.2 < 0.05


def test_dense_spheres_are_not_a_lattice():
    """Hard spheres compressed to phi = 0.5 lose the lattice order.

    phi = 0.5: the compressed state must have lost the lattice order (global bond order
    Q6 ~ 0.35 for simple cubic, 0.57 for fcc, ~0.05-0.1 for a liquid of 125).
    """
    L = box_side([SPHERE], [125], 0.5)
    p = equilibrium_configuration([SPHERE], [125], L, seed=4)
    assert global_q6(p.q, L, 2.6) < 0.15


def global_q6(q, L, rcut):
    from scipy.special import sph_harm

    tree = cKDTree(np.mod(q, L), boxsize=L)
    pairs = tree.query_pairs(rcut, output_type="ndarray")
    d = q[pairs[:, 1]] - q[pairs[:, 0]]
    d -= L * np.rint(d / L)
    d = np.concatenate([d, -d])
    r = np.linalg.norm(d, axis=1)
    polar = np.arccos(d[:, 2] / r)
    azim = np.arctan2(d[:, 1], d[:, 0])
    m = np.arange(-6, 7)
    qlm = sph_harm(m[:, None], 6, azim[None], polar[None]).mean(axis=1)
    return float(np.sqrt(4 * np.pi / 13 * np.sum(np.abs(qlm) ** 2)))


def test_same_seed_same_configuration():
    shapes, counts = [SPHERE, CUBE], [20, 20]
    L = box_side(shapes, counts, 0.35)
    a = equilibrium_configuration(shapes, counts, L, seed=5, sweeps=60)
    b = equilibrium_configuration(shapes, counts, L, seed=5, sweeps=60)
    c = equilibrium_configuration(shapes, counts, L, seed=6, sweeps=60)
    for name in ("q", "theta", "species"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.acceptance == b.acceptance
    assert not np.array_equal(a.q, c.q)


def test_phi_out_of_range_is_a_user_error():
    """The library names the value; the option layer adds the flag (tests/cli/test_run.py)."""
    L = box_side([SPHERE], [125], 0.7)
    with pytest.raises(PackingError, match=r"^0\.7: .*\(0, 0\.55\]"):
        equilibrium_configuration([SPHERE], [125], L, seed=1)


def test_box_too_small_is_a_user_error():
    L = box_side([CUBE], [2], 0.3)
    with pytest.raises(PackingError, match="^0.3: box side"):
        equilibrium_configuration([CUBE], [2], L, seed=1)


def test_unreachable_state_is_a_user_error():
    L = box_side([CUBE], [125], 0.55)
    with pytest.raises(PackingError, match="beyond what MC reaches for 125 cubes"):
        equilibrium_configuration([CUBE], [125], L, seed=1, max_compression_sweeps=10)


# ---------------------------------------------------------------- contact value of g(r)


def carnahan_starling_contact(phi):
    return (1 - phi / 2) / (1 - phi) ** 3


def contact_value(n_blocks, sweeps_per_block, seed):
    """Block estimates of the hard-sphere contact value g(2R+).

    Block estimates of g(2R+) for 125 hard spheres at phi = 0.3: a quadratic fitted to the
    first 10 bins of width 0.02 and evaluated at contact.
    """
    N, phi = 125, 0.3
    L = box_side([SPHERE], [N], phi)
    p = equilibrium_configuration([SPHERE], [N], L, seed=seed)
    mc = HardParticleMC([SPHERE], p.species, p.q, p.theta, L, np.random.default_rng(seed + 1), step=p.step)
    edges = 2.0 + 0.02 * np.arange(11)
    shell = 4 * np.pi / 3 * (edges[1:] ** 3 - edges[:-1] ** 3)
    norm = 0.5 * N * (N / L**3) * shell
    centre = 0.5 * (edges[1:] + edges[:-1]) - 2.0
    out = []
    for _ in range(n_blocks):
        hist = np.zeros(10)
        for _ in range(sweeps_per_block):
            mc.sweeps(1)
            tree = cKDTree(mc.q, boxsize=L)
            r = tree.sparse_distance_matrix(tree, edges[-1], output_type="ndarray")["v"]
            hist += np.histogram(r, edges)[0] / 2  # each pair appears twice
        g = hist / sweeps_per_block / norm
        out.append(np.polyval(np.polyfit(centre, g, 2), 0.0))
    return np.array(out)


def test_hard_sphere_contact_value_fast():
    """The contact value g(2R+) at phi = 0.3, short run.

    3,000 sweeps: the block spread gives a standard error of ~0.02, so 0.12 is a 5-6 sigma
    bound that still catches a wrong ensemble (a 10 % error in g(2R+) is 0.25).
    """
    g = contact_value(6, 500, seed=21)
    assert abs(g.mean() - carnahan_starling_contact(0.3)) < 0.12, g


@pytest.mark.slow
def test_hard_sphere_contact_value():
    """The contact value g(2R+) at phi = 0.3 against Carnahan-Starling.

    30,000 sweeps: within 3 standard errors (10 blocks) plus 1 % for the finite N = 125 and
    the extrapolation to contact.
    """
    g = contact_value(10, 3000, seed=31)
    sem = g.std(ddof=1) / math.sqrt(len(g))
    cs = carnahan_starling_contact(0.3)
    assert abs(g.mean() - cs) < 3 * sem + 0.01 * cs, (g.mean(), sem)
