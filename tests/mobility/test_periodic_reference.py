"""Periodic RPY backend against the independent classical Ewald sum and exact invariances."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).parent))
from ewald_reference import ewald_rpy  # noqa: E402

from pyrmb.mobility.periodic import PeriodicRPY  # noqa: E402
from pyrmb.mobility.periodic.parameters import choose_parameters  # noqa: E402

SPHERE_A, CUBE_A = 0.2435531, 0.1746
COMM = MPI.COMM_WORLD


def cloud(N, L, radii, seed):
    """Random blobs (overlaps included, positions outside the box too), zero net force."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5 * L, 1.5 * L, (N, 3))
    f = rng.standard_normal((N, 3))
    f -= f.mean(axis=0)
    a = np.array(radii)[rng.integers(0, len(radii), N)]
    return x, f, a


def product(L, radii, x, f, a, **kw):
    b = PeriodicRPY(COMM, L, radii, **kw)
    b.update(x, a)
    return b.apply(f), b


def rel(u, v):
    return np.linalg.norm(u - v) / np.linalg.norm(v)


CASES = {"equal": (150, 3.0, [0.25]), "unequal": (150, 5.0, [SPHERE_A, CUBE_A])}
_REF = {}


def reference(case):
    if case not in _REF:
        N, L, radii = CASES[case]
        x, f, a = cloud(N, L, radii, N)
        _REF[case] = ewald_rpy(x, f, a, L)
    return _REF[case]


@pytest.mark.parametrize("tol", [1e-3, 1e-6, 1e-9])
@pytest.mark.parametrize("case", ["equal", "unequal"])
def test_cloud_against_ewald_reference(case, tol):
    N, L, radii = CASES[case]
    x, f, a = cloud(N, L, radii, N)
    u, b = product(L, radii, x, f, a, tol=tol)
    assert np.min(np.linalg.norm(x[:, None] - x[None], axis=-1) + 9 * np.eye(N)) < 2 * min(radii)
    assert rel(u, reference(case)) < tol


def test_reference_is_xi_independent():
    N, L, radii = CASES["unequal"]
    x, f, a = cloud(N, L, radii, N)
    assert rel(ewald_rpy(x, f, a, L, xi=1.2), ewald_rpy(x, f, a, L, xi=2.0)) < 1e-12


@pytest.mark.parametrize("tol", [1e-3, 1e-6])
def test_xi_independence(tol):
    N, L, radii = 200, 5.0, [SPHERE_A, CUBE_A]
    x, f, a = cloud(N, L, radii, 3)
    xi0 = choose_parameters(L, radii, tol, N).xi
    us = [product(L, radii, x, f, a, tol=tol, xi=xi0 * s)[0] for s in (1.0, 1.3, 1.8)]
    assert rel(us[0], us[1]) < tol and rel(us[2], us[1]) < tol


def test_symmetry_and_shift_invariance():
    N, L, radii = 200, 5.0, [SPHERE_A, CUBE_A]
    x, f, a = cloud(N, L, radii, 5)
    g = np.random.default_rng(9).standard_normal((N, 3))
    b = PeriodicRPY(COMM, L, radii, tol=1e-6)
    b.update(x, a)
    Mf, Mg = b.apply(f), b.apply(g)
    assert abs(np.vdot(g, Mf) - np.vdot(f, Mg)) < 1e-12 * np.linalg.norm(Mf) * np.linalg.norm(g)
    b.update(x + np.array([0.3171, -1.77, 2.5]), a)  # same parameters, shifted blobs
    assert rel(b.apply(f), Mf) < 1e-6


def test_large_box_pair_approaches_free_space():
    """L = 200: periodic pair = free-space RPY - 2.8373/(6 pi eta L) (sum of forces) + O(d^2/L^3)."""
    L, a = 200.0, SPHERE_A
    x = np.array([[10.0, 10.0, 10.0], [11.2, 10.9, 12.1], [10.3, 10.1, 10.2]])
    f = np.array([[0.0, 0.0, -1.0], [0.5, 0.2, -1.0], [0.0, 1.0, 0.3]])
    u, b = product(L, [a], x, f, np.full(3, a), tol=1e-6)
    mu0 = 1 / (6 * math.pi * a)
    free = np.zeros_like(f)
    for i in range(3):
        for j in range(3):
            if i == j:
                free[i] += mu0 * f[j]
                continue
            d = x[i] - x[j]
            r = np.linalg.norm(d)
            e = d / r
            if r >= 2 * a:  # docs/validation.md#exact-identities
                M = (
                    np.eye(3) * (1 + 2 * a * a / (3 * r * r)) + np.outer(e, e) * (1 - 2 * a * a / (r * r))
                ) / (8 * math.pi * r)
            else:
                M = mu0 * ((1 - 9 * r / (32 * a)) * np.eye(3) + 3 * r / (32 * a) * np.outer(e, e))
            free[i] += M @ f[j]
    corr = free - 2.837297479480619 / (6 * math.pi * L) * f.sum(axis=0)
    assert rel(u, corr) < 2e-6
    assert rel(u, free) > 1e-3  # the a/L correction matters at this accuracy


def test_empty_and_zero_force():
    b = PeriodicRPY(COMM, 4.0, [0.25], tol=1e-6, n_blobs=10)
    b.update(np.zeros((0, 3)), np.zeros(0))
    assert b.apply(np.zeros((0, 3))).shape == (0, 3)


def test_tune_keeps_a_working_backend():
    N, L, radii = 300, 6.0, [SPHERE_A]
    x, f, a = cloud(N, L, radii, 11)
    b, table = PeriodicRPY.tune(COMM, L, radii, x, a, tol=1e-3, factors=(0.8, 1.25), repeats=1)
    assert len(table) == 2 and b.params.xi in [t[0] for t in table]
    ref = product(L, radii, x, f, a, tol=1e-6)[0]
    b.update(x, a)
    assert rel(b.apply(f), ref) < 1e-3
    assert "grid" in b.view()


@pytest.mark.parametrize("tol", [1e-3, 1e-9])
def test_unequal_radii_all_overlap_regimes(tol):
    """Unequal radii in every overlap regime agree with the reference.

    Pairs with r < |a_i - a_j| (one blob inside the other), |a_i - a_j| < r < a_i + a_j and
    r > a_i + a_j, against the reference (Zuk et al. 2014 closed forms in both codes).
    """
    L, radii = 4.0, [0.1, 0.3]
    x = np.array(
        [
            [1.0, 1.0, 1.0],
            [1.03, 1.01, 0.99],  # r = 0.033 < 0.2
            [2.5, 2.5, 2.5],
            [2.5, 2.8, 2.6],  # 0.2 < r = 0.32 < 0.4
            [3.5, 0.5, 2.0],
            [3.5, 0.5, 2.33],  # 0.33 > 0.2 (equal-ish sizes)
            [0.1, 3.9, 0.2],
            [3.95, 3.9, 0.2],
        ]
    )  # across the boundary
    a = np.array([0.1, 0.3, 0.3, 0.1, 0.1, 0.1, 0.3, 0.3])
    f = np.random.default_rng(4).standard_normal(x.shape)
    f -= f.mean(axis=0)
    u, _ = product(L, radii, x, f, a, tol=tol)
    assert rel(u, ewald_rpy(x, f, a, L)) < tol
