"""Exact identities of the periodic RPY backend (docs/validation.md#exact-identities)."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from pyrmb.mobility.periodic import PeriodicRPY
from pyrmb.mobility.periodic.realspace import screened_FG, real_kernel_FG, rpy_FG
from scipy.special import erfc

HASIMOTO = 2.837297479480619


@pytest.mark.parametrize("tol", [1e-3, 1e-6, 1e-9])
@pytest.mark.parametrize("aL", [0.01, 0.1, 0.25, 0.4])
def test_hasimoto_one_blob(tol, aL):
    """One blob in a periodic box follows Hasimoto's series.

    U = mu0 [1 - 2.8373 a/L + 4pi/3 (a/L)^3] F for one blob in a periodic box
    (docs/validation.md#exact-identities).
    """
    L = 3.0
    a = aL * L
    b = PeriodicRPY(MPI.COMM_WORLD, L, [a], tol=tol)
    b.update(np.array([[1.1, -0.4, 7.3]]), np.array([a]))  # outside [0, L): wrapped
    F = np.array([[0.3, -0.5, 1.0]])
    u = b.apply(F)
    exact = (1 - HASIMOTO * aL + 4 * math.pi / 3 * aL**3) / (6 * math.pi * a) * F
    assert np.linalg.norm(u - exact) / np.linalg.norm(exact) < tol


def test_self_value_closed_form():
    """mu0 - F_W(0) equals the closed-form PSE self term of docs/numerics.md#real-space."""
    for a, xi in [(0.2435531, 1.7), (0.1746, 3.0), (1.0, 0.5)]:
        F, G = screened_FG([0.0], a, a, xi)
        mu0 = 1 / (6 * math.pi * a)
        sp = math.sqrt(math.pi)
        F0 = (1 - math.exp(-4 * a * a * xi * xi) + 4 * sp * a * xi * erfc(2 * a * xi)) / (4 * sp * a * xi)
        assert abs((mu0 - F[0]) / mu0 - F0) < 1e-13
        assert abs(F[0] - G[0]) < 1e-15 * mu0


def test_real_kernel_decays_and_rpy_limits():
    """The real-space kernel decays and matches the RPY limits.

    The real kernel vanishes far away; RPY coefficients match the equal-radius form of
    docs/validation.md#exact-identities.
    """
    a, xi = 0.25, 2.0
    F, G = real_kernel_FG(np.array([4.0, 6.0]), a, a, xi)
    assert np.all(np.abs(F) < 1e-12) and np.all(np.abs(G) < 1e-12)
    mu0 = 1 / (6 * math.pi * a)
    for r in (0.1, 0.3, 0.49, 0.51, 2.0):
        Fr, Gr = rpy_FG(r, a, a, 1.0)
        if r >= 2 * a:
            c = 1 / (8 * math.pi * r)
            I, R = c * (1 + 2 * a * a / (3 * r * r)), c * (1 - 2 * a * a / (r * r))
        else:
            I, R = mu0 * (1 - 9 * r / (32 * a)), mu0 * 3 * r / (32 * a)
        assert abs(Fr - I) < 1e-14 * mu0 and abs(Gr - (I + R)) < 1e-14 * mu0


def _sphere42():
    t = (1 + math.sqrt(5)) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    d = np.linalg.norm(v[:, None] - v[None], axis=-1)
    i, j = np.nonzero(np.triu(np.abs(d - d[d > 0].min()) < 1e-9))
    p = np.vstack([v, 0.5 * (v[i] + v[j])])
    return 0.8912656 * p / np.linalg.norm(p, axis=1)[:, None]


@pytest.mark.parametrize(
    "L", [6.0, pytest.param(12.0, marks=pytest.mark.slow), pytest.param(20.0, marks=pytest.mark.slow)]
)
def test_sphere42_follows_hasimoto_series(L):
    """sphere42 in a periodic box follows Hasimoto's series.

    docs/validation.md#periodic-arrays: U/U0 = 1 - 2.8373 R/L + 4.19 (R/L)^3 - 27.4 (R/L)^6 with
    R = R_h = 1.0000 of sphere42 (U0 its free-space speed 1/(6 pi R_h)); the 42-blob model is
    not a rigid sphere; measured deviation 2-4e-5 (R_h = 1.0000 is given to 4 digits).
    """
    a = 0.2435531
    r = _sphere42() + np.array([0.3, 0.7, 0.2]) * L
    b = PeriodicRPY(MPI.COMM_WORLD, L, [a], tol=1e-6)
    b.update(r, np.full(42, a))
    Mfull = np.zeros((126, 126))
    for k in range(126):
        e = np.zeros(126)
        e[k] = 1.0
        Mfull[:, k] = b.apply(e.reshape(42, 3)).ravel()
    assert np.allclose(Mfull, Mfull.T, atol=1e-12 * np.abs(Mfull).max())
    c = r - r.mean(axis=0)
    K = np.zeros((126, 6))
    for i in range(42):
        K[3 * i : 3 * i + 3, :3] = np.eye(3)
        K[3 * i : 3 * i + 3, 3:] = -np.array(
            [[0, -c[i, 2], c[i, 1]], [c[i, 2], 0, -c[i, 0]], [-c[i, 1], c[i, 0], 0]]
        )
    N = np.linalg.inv(K.T @ np.linalg.solve(Mfull, K))
    U = N[2, 2] * 6 * math.pi
    x = 1.0 / L
    series = 1 - 2.8373 * x + 4.19 * x**3 - 27.4 * x**6
    assert abs(U - series) < 2e-4
