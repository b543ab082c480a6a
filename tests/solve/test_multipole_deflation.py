"""Multipole deflation (MultipoleDeflationPC, pyrmb/solve/multipole_deflation.py; docs/numerics.md#multipole-deflation)."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from conftest import run_pyrmb
from helpers import six_bodies_problem
from pyrmb.bodies.layout import BodyLayout
from pyrmb.solve.multipole_deflation import MultipoleDeflation, mode_basis, moment_matrix
from pyrmb.solve.pair_deflation import _rotate
from pyrmb.bodies.quaternion import random_unit, rotation_matrix
from pyrmb.mobility.rpy import rpy_block, rpy_matrix
from pyrmb.bodies.shapes import load_shape


@pytest.mark.parametrize(
    "name, degree, count", [("cube125", 3, 53), ("cube125", 1, 5), ("sphere42", 2, None)]
)
def test_modes_are_force_free_orthonormal_body_block_responses(name, degree, count):
    shape = load_shape(name)
    Z, H = mode_basis(shape, degree)
    assert count is None or Z.shape[1] == count  # 5 strains + 18 quadratic + 30 cubic fields
    assert np.abs(shape.K_ref.T @ Z).max() < 1e-10 * np.abs(Z).max()
    assert np.abs(Z.T @ Z - np.eye(Z.shape[1])).max() < 1e-10
    assert np.allclose(H, rpy_matrix(shape.r_ref, shape.a, shape.eta) @ Z, rtol=0, atol=1e-12)


def _two(shape_name="cube125", dist=6.0, far=2, near=1.0, seed=3):
    shapes = [load_shape(shape_name)]
    lay = BodyLayout(MPI.COMM_SELF, shapes, np.array([0, 0]))
    R = rotation_matrix(random_unit(np.random.default_rng(seed), 2))
    q = np.array([[0.0, 0.0, 0.0], [0.6 * dist, 0.8 * dist, 0.0]])
    return lay, MultipoleDeflation(lay, 1.0, 0.0, degree=3, near=near, far=far), q, R


@pytest.mark.parametrize("far", [1, 2])
def test_proxies_carry_the_force_moments_of_the_blobs(far):
    lay, md, q, R = _two(far=far)
    shape = lay.shapes[0]
    lam = np.random.default_rng(1).standard_normal(3 * shape.n_blobs)
    # body frame, then a rotated body: the proxies turn with it and keep the lab-frame moments
    assert np.allclose(
        moment_matrix(md.proxies, far) @ (md.Pi[0] @ lam), moment_matrix(shape.r_ref, far) @ lam
    )
    Pi_b = _rotate(R[1], _rotate(R[1], md.Pi[0]).T).T  # (I kron R) Pi_ref (I kron R)^T
    lab = moment_matrix(shape.r_ref @ R[1].T, far) @ lam
    assert np.allclose(moment_matrix(md.proxies @ R[1].T, far) @ (Pi_b @ lam), lab)


@pytest.mark.parametrize("far", [1, 2])
def test_far_coupling_converges_at_the_order_of_the_moments(far):
    # the proxies keep the moments up to degree `far`, so the relative error of the coupling of
    # two distant bodies' modes falls as (size / r)^far: halving it when r doubles, for far = 1
    def error(dist):
        lay, md, q, R = _two(dist=dist, far=far)
        shape = lay.shapes[0]
        Z = [_rotate(R[b], md.bases[0][0]) for b in range(2)]
        PiZ = [_rotate(R[b], md.PiZ[0]) for b in range(2)]
        r = [q[b] + shape.r_ref @ R[b].T for b in range(2)]
        exact = Z[0].T @ rpy_block(r[0], shape.a, r[1], shape.a) @ Z[1]
        x = [q[b] + md.proxies @ R[b].T for b in range(2)]
        approx = PiZ[0].T @ rpy_block(x[0], md.proxy_radius, x[1], md.proxy_radius) @ PiZ[1]
        return np.linalg.norm(approx - exact) / np.linalg.norm(exact)

    order = np.log2(error(6.0) / error(12.0))
    assert far - 0.25 < order < far + 0.5, order


def _identity_check(md, q, R, A):
    """The deflation reproduces its coarse space: for s = A z_j, c = e_j and s - A Z c = 0."""
    md.build(q, R)
    starts = md.layout.body_blob_offsets
    for j in (0, md.off[1] - 1, md.off[1] + 7):
        e = np.zeros(md.m)
        e[j] = 1.0
        _, zc = md.deflate(np.zeros((starts[-1], 3)), e)
        s = (A @ zc.ravel()).reshape(-1, 3)
        c = md.coefficients(s)
        s2, _ = md.deflate(s, c)
        assert np.abs(c - e).max() < 1e-8
        assert np.abs(s2).max() < 1e-8 * np.abs(s).max()


def test_with_every_pair_near_the_coarse_matrix_is_the_exact_free_space_one():
    lay, md, q, R = _two(dist=3.0, far=0, near=10.0)
    shape = lay.shapes[0]
    r = np.vstack([q[b] + shape.r_ref @ R[b].T for b in range(2)])
    _identity_check(md, q, R, rpy_matrix(r, shape.a))


def test_the_far_coupling_is_the_operator_the_deflation_subtracts():
    # near pairs absent: A_coarse = blockdiag(M_p) + Pi^T (C_free - C_self) Pi, assembled here
    lay, md, q, R = _two(dist=5.0, far=2, near=1.0)
    shape = lay.shapes[0]
    r = [q[b] + shape.r_ref @ R[b].T for b in range(2)]
    x = [q[b] + md.proxies @ R[b].T for b in range(2)]
    A = np.zeros((6 * shape.n_blobs,) * 2)
    n3 = 3 * shape.n_blobs
    for a in range(2):
        A[a * n3 : (a + 1) * n3, a * n3 : (a + 1) * n3] = rpy_matrix(r[a], shape.a)
    Pi = [_rotate(R[b], _rotate(R[b], md.Pi[0]).T).T for b in range(2)]
    C = rpy_block(x[0], md.proxy_radius, x[1], md.proxy_radius)
    A[:n3, n3:] = Pi[0].T @ C @ Pi[1]
    A[n3:, :n3] = A[:n3, n3:].T
    _identity_check(md, q, R, A)


def _solve(pc, mobility="periodic", L=9.0, extra=None):
    prob, q, theta, F = six_bodies_problem(pc, mobility, L, 1e-10, "md_", extra)
    out, its = [], []
    for dq in (0.0, 0.1):
        prob.update(q + dq, theta)
        out.append(prob.solve(F, zero_guess=True))
        its.append(prob.last["iterations"])
    prob.destroy()
    return np.vstack(out), its


@pytest.mark.parametrize("mobility,L", [("periodic", 9.0), ("free", 0.0)])
def test_multipole_deflation_gives_the_body_block_velocities_in_fewer_iterations(mobility, L):
    Ub, its_b = _solve("BodyBlockPC", mobility, L)
    Ud, its_d = _solve("MultipoleDeflationPC", mobility, L)
    assert np.linalg.norm(Ud - Ub) / np.linalg.norm(Ub) < 1e-8
    assert all(d < b for d, b in zip(its_d, its_b)), (its_d, its_b)


@pytest.mark.slow
@pytest.mark.parametrize(
    "case, runs, goal", [("cube0.4", "runs/cubes.opts", 12), ("sphere0.1", "runs/spheres.opts", 8)]
)
def test_multipole_preset_meets_the_zero_guess_iteration_goals(case, runs, goal):
    # the iteration goals of docs/performance.md#multipole-deflation: from a zero guess to
    # rtol 1e-6, at most 12 iterations for 125 cube125 at phi 0.4 and 8 for 125 sphere42 at
    # phi 0.1 (the body blocks need 23 and 13)
    args = ["tune", "-options_file", runs, "-rmb_phi", case[-3:], "-rmb_allow_overlaps"]
    args += [
        "-rmb_config",
        f"studies/bench/states/{case}.txt",
        "-mob_ksp_rtol",
        "1e-6",
        "-rmb_format",
        "json",
    ]
    args += [
        "-rmb_tune_presets",
        "body_block,body_multipoles",
        "-rmb_tune_repeats",
        "0",
        "-rmb_tune_step",
        "0",
    ]
    proc = run_pyrmb(args, check=True, timeout=600)
    rows = {r["preset"]: r for r in json.loads(proc.stdout.splitlines()[-1])["rows"]}
    block, multi = rows["body_block.opts"], rows["body_multipoles.opts"]
    assert block["converged"] and multi["converged"]
    assert multi["iterations"] <= goal < block["iterations"], (multi["iterations"], block["iterations"])
