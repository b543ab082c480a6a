"""Steric blob-blob repulsion (pyrmb.dynamics.steric).

Steric blob-blob repulsion (pyrmb.dynamics.steric): pair law, gradient of the energy, Newton's third law,
exclusion within a body, minimum image against an explicit image sum, cell list against O(N^2).
"""

import itertools
import math

import numpy as np
import pytest

from pyrmb.bodies import quaternion
from pyrmb.dynamics.steric import (
    FORCE_CUTOFF,
    body_forces_torques,
    cutoff_distance,
    steric_energy,
    steric_forces,
)

PSI0, B_OVER_A = 0.011, 0.1


def brute_forces(r, body, radius, L, psi0=PSI0, b_over_a=B_OVER_A, images=0):
    """Steric forces summed over all pairs, the O(N^2) reference.

    O(N^2) reference written from the formula (all pairs as dense matrices); images > 0 sums
    explicitly over the periodic images n in {-images..images}^3 instead of the minimum image.
    """
    r = np.asarray(r, dtype=float)
    body = np.asarray(body)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), body.shape)
    d0 = radius[:, None] + radius[None, :]
    b = b_over_a * d0 / 2
    rc = d0 + b * math.log(1 / FORCE_CUTOFF)
    other = body[:, None] != body[None, :]
    shifts = (
        [np.zeros(3)]
        if L is None
        else [L * np.array(s) for s in itertools.product(range(-images, images + 1), repeat=3)]
    )
    f = np.zeros_like(r)
    for s in shifts:
        d = r[:, None, :] - r[None, :, :] + s
        if L is not None and images == 0:
            d -= L * np.rint(d / L)
        rr = np.linalg.norm(d, axis=-1)
        act = other & (rr > 0) & (rr < rc)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            fm = np.where(rr > d0, psi0 / b * np.exp(-(rr - d0) / b), psi0 / b)
            w = np.where(act, fm / rr, 0.0)
        f += np.einsum("ij,ijk->ik", w, d)
    return f


def random_blobs(n_bodies, per_body, box, seed, a=(0.17, 0.25)):
    """Bodies as small random clusters, blob radii from `a` per body (bidisperse)."""
    rng = np.random.default_rng(seed)
    centres = rng.random((n_bodies, 3)) * box
    radius_b = rng.choice(a, n_bodies)
    r = (centres[:, None, :] + rng.normal(scale=0.4, size=(n_bodies, per_body, 3))).reshape(-1, 3)
    body = np.repeat(np.arange(n_bodies), per_body)
    return r, body, radius_b[body], centres


def test_pair_law_and_unequal_radii():
    a1, a2 = 0.2, 0.3
    d0, b = a1 + a2, B_OVER_A * (a1 + a2) / 2
    for dist, expect in [
        (d0 + b, PSI0 / b * math.exp(-1)),
        (d0 + 5 * b, PSI0 / b * math.exp(-5)),
        (0.5 * d0, PSI0 / b),
        (d0, PSI0 / b),
    ]:
        r = np.array([[0.0, 0, 0], [dist, 0, 0]])
        f = steric_forces(r, [0, 1], [a1, a2], None)
        np.testing.assert_allclose(f, [[-expect, 0, 0], [expect, 0, 0]], rtol=1e-13)
    # truncation: beyond d0 + b ln(1e12) nothing, just inside the force is ~1e-12 psi0/b
    rc = d0 + b * math.log(1 / FORCE_CUTOFF)
    f = steric_forces(np.array([[0.0, 0, 0], [rc * (1 + 1e-9), 0, 0]]), [0, 1], [a1, a2], None)
    assert np.all(f == 0)
    f = steric_forces(np.array([[0.0, 0, 0], [rc * (1 - 1e-9), 0, 0]]), [0, 1], [a1, a2], None)
    assert f[1, 0] == pytest.approx(FORCE_CUTOFF * PSI0 / b, rel=1e-6)
    assert cutoff_distance([0.25], B_OVER_A) == pytest.approx(0.5 + 0.025 * math.log(1e12))


def test_options_psi0_and_b():
    r = np.array([[0.0, 0, 0], [0.55, 0, 0]])
    f1 = steric_forces(r, [0, 1], 0.25, None, psi0=0.02, b_over_a=0.2)
    b = 0.2 * 0.25
    assert f1[1, 0] == pytest.approx(0.02 / b * math.exp(-0.05 / b), rel=1e-13)


@pytest.mark.parametrize("L", [None, 6.0])
def test_force_is_minus_gradient_of_energy(L):
    r, body, radius, _ = random_blobs(6, 8, 2.5, seed=1)
    f = steric_forces(r, body, radius, L)
    assert np.abs(f).max() > 1e-3  # the configuration has contacts
    h = 1e-6
    for i in range(0, len(r), 5):
        for k in range(3):
            rp, rm = r.copy(), r.copy()
            rp[i, k] += h
            rm[i, k] -= h
            fd = (steric_energy(rm, body, radius, L) - steric_energy(rp, body, radius, L)) / (2 * h)
            assert f[i, k] == pytest.approx(fd, rel=1e-5, abs=1e-9)


@pytest.mark.parametrize("L", [None, 7.0])
def test_newton_third_law_and_zero_net_torque(L):
    r, body, radius, centres = random_blobs(30, 10, 7.0, seed=2)
    f = steric_forces(r, body, radius, L)
    scale = np.abs(f).max()
    assert scale > 0
    np.testing.assert_allclose(f.sum(axis=0), 0, atol=1e-12 * scale * len(r))
    if L is None:  # central pair forces: no net torque
        np.testing.assert_allclose(np.cross(r, f).sum(axis=0), 0, atol=1e-11 * scale * len(r))


def test_pairs_within_one_body_are_excluded():
    r, body, radius, _ = random_blobs(1, 40, 1.0, seed=3)
    assert np.all(steric_forces(r, body, radius, None) == 0)
    assert np.all(steric_forces(r, body, radius, 5.0) == 0)
    # two overlapping bodies: only cross-body pairs act
    r2, b2, a2, _ = random_blobs(2, 20, 0.0, seed=4)
    f = steric_forces(r2, b2, a2, None)
    np.testing.assert_allclose(f, brute_forces(r2, b2, a2, None), rtol=1e-12, atol=1e-15)


def test_minimum_image_equals_explicit_image_sum():
    L = 4.0
    r, body, radius, _ = random_blobs(8, 6, L, seed=5)
    r += np.array([L, -2 * L, 0.0]) * (np.arange(len(r)) % 3 == 0)[:, None]  # unwrapped blobs
    f = steric_forces(r, body, radius, L)
    ref = brute_forces(r, body, radius, L, images=3)  # blobs sit up to 2L outside
    assert np.abs(ref).max() > 1e-3
    np.testing.assert_allclose(f, ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("L", [None, 9.0, 2.5])
def test_cell_list_equals_brute_force(L):
    box = 9.0 if L is None or L > 3 else L
    r, body, radius, _ = random_blobs(60, 12, box, seed=6)
    f = steric_forces(r, body, radius, L)
    ref = brute_forces(r, body, radius, L)
    assert np.abs(ref).max() > 1e-3
    np.testing.assert_allclose(f, ref, rtol=1e-11, atol=1e-15)


@pytest.mark.parametrize("L", [None, 9.0, 2.5])
def test_forces_of_a_ranks_blobs_only_are_those_of_all_bitwise(L):
    """own= (a rank's contiguous blob range, as dynamics passes it) gives those rows bitwise, zeros elsewhere."""
    box = 9.0 if L is None or L > 3 else L
    r, body, radius, _ = random_blobs(60, 12, box, seed=7)
    full = steric_forces(r, body, radius, L)
    for i0, i1 in ((0, 300), (300, 720), (97, 530)):
        own = np.zeros(len(r), bool)
        own[i0:i1] = True
        part = steric_forces(r, body, radius, L, own=own)
        assert np.array_equal(part[i0:i1], full[i0:i1]) and not part[~own].any()
    assert np.abs(full).max() > 1e-3


def test_sparse_cloud_in_free_space():
    """Two bodies far apart along z must not allocate a grid over the empty space."""
    r = np.array([[0.0, 0, 0], [0.45, 0, 0], [0.0, 0, 1e6], [0.3, 0, 1e6]])
    f = steric_forces(r, [0, 1, 2, 3], 0.25, None)
    np.testing.assert_allclose(f, brute_forces(r, [0, 1, 2, 3], [0.25] * 4, None), rtol=1e-12)


def test_body_forces_and_torques():
    L = 6.0
    rng = np.random.default_rng(7)
    q = np.array([[0.1, 3.0, 3.0], [3.0, 3.0, 5.9]])  # bodies straddling the boundary
    ref = rng.normal(scale=0.5, size=(5, 3))
    R = quaternion.rotation_matrix(quaternion.random_unit(rng, 2))
    r = np.concatenate([q[p] + ref @ R[p].T for p in range(2)])
    r = np.mod(r, L)  # blobs wrapped: lever arms need min image
    body = np.repeat([0, 1], 5)
    f = rng.normal(size=(10, 3))
    F, T = body_forces_torques(f, r, body, q, 2, L)
    for p in range(2):
        arm = ref @ R[p].T
        np.testing.assert_allclose(F[p], f[body == p].sum(axis=0), rtol=1e-13)
        np.testing.assert_allclose(T[p], np.cross(arm, f[body == p]).sum(axis=0), rtol=1e-12, atol=1e-13)
    F0, T0 = body_forces_torques(f, r, body, q, 3, None)
    assert F0.shape == T0.shape == (3, 3) and np.all(F0[2] == 0)


def test_large_system_is_fast_and_linear():
    """15,625 blobs (125 cubes of 125 blobs, phi = 0.3): a few tens of ms at most."""
    import time

    a = 0.1746
    g = (np.arange(5) - 2) * 2 * a
    ref = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    L = (125 * 4 * np.pi / 3 / 0.3) ** (1 / 3)
    rng = np.random.default_rng(8)
    sites = np.stack(np.meshgrid(*[np.arange(5)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5
    q = sites * L / 5 + rng.normal(scale=0.3, size=(125, 3))
    R = quaternion.rotation_matrix(quaternion.random_unit(rng, 125))
    r = (q[:, None, :] + np.einsum("pij,nj->pni", R, ref)).reshape(-1, 3)
    body = np.repeat(np.arange(125), 125)
    steric_forces(r, body, a, L)
    t = time.perf_counter()
    f = steric_forces(r, body, a, L)
    dt = time.perf_counter() - t
    assert dt < 0.2, dt
    F, _ = body_forces_torques(f, r, body, q, 125, L)
    np.testing.assert_allclose(F.sum(axis=0), 0, atol=1e-12 * max(np.abs(f).max(), 1) * len(r))
