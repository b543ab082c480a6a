"""Free-space RPY kernel against the closed forms of docs/validation.md#exact-identities."""

import numpy as np
import pytest

from pyrmb.mobility.rpy import rpy_apply, rpy_matrix


def closed_form_equal(r, a):
    """docs/validation.md#exact-identities: equal radii, eta = 1."""
    d = np.linalg.norm(r)
    if d == 0:
        return np.eye(3) / (6 * np.pi * a)
    e = np.outer(r, r) / d**2
    if d >= 2 * a:
        return ((1 + 2 * a**2 / (3 * d**2)) * np.eye(3) + (1 - 2 * a**2 / d**2) * e) / (8 * np.pi * d)
    return ((1 - 9 * d / (32 * a)) * np.eye(3) + (3 * d / (32 * a)) * e) / (6 * np.pi * a)


@pytest.mark.parametrize("d", [0.0, 0.1, 0.3, 0.48, 0.5, 0.52, 1.0, 7.0])
def test_pair_blocks_equal_radii(d):
    a = 0.25
    r = np.array([[0.0, 0, 0], d * np.array([0.6, 0.0, 0.8])])
    M = rpy_matrix(r, a)
    assert np.allclose(M[3:, :3], closed_form_equal(r[1] - r[0], a), rtol=1e-13, atol=1e-15)


def test_unequal_radii_continuous_and_reduces():
    # continuity of A, B across r = a_i + a_j and r = |a_i - a_j| (Zuk et al. 2014)
    ai, aj = 0.3, 0.17
    e = np.array([1.0, 2.0, 2.0]) / 3
    for d in (ai + aj, ai - aj):
        lo = rpy_matrix(np.array([[0, 0, 0], (d - 1e-9) * e]), [ai, aj])[3:, :3]
        hi = rpy_matrix(np.array([[0, 0, 0], (d + 1e-9) * e]), [ai, aj])[3:, :3]
        assert np.allclose(lo, hi, atol=1e-8)
    far = rpy_matrix(np.array([[0, 0, 0], 50 * e]), [ai, aj])[3:, :3]
    oseen = (np.eye(3) + np.outer(e, e)) / (8 * np.pi * 50)
    assert np.allclose(far, oseen, rtol=1e-4)


def test_positive_definite_with_overlaps():
    rng = np.random.default_rng(0)
    r = rng.random((120, 3)) * 1.5  # dense cloud: many overlaps
    a = np.where(rng.random(120) < 0.5, 0.2435531, 0.1746)
    M = rpy_matrix(r, a)
    assert np.allclose(M, M.T, atol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0


def test_direct_sum_kernel_matches_dense():
    rng = np.random.default_rng(1)
    r = rng.random((200, 3)) * 4
    a = np.where(rng.random(200) < 0.5, 0.25, 0.15)
    f = rng.standard_normal((200, 3))
    u = rpy_apply(r, a, r, a, f, 1.0)
    assert np.allclose(u.ravel(), rpy_matrix(r, a) @ f.ravel(), rtol=1e-12, atol=1e-14)
