"""Pair deflation (PairDeflationPC, pyrmb/solve/pair_deflation.py; docs/numerics.md#pair-deflation).

The help and rank-count tests cover both deflation presets (body_pairs and body_multipoles).
"""

import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI

from conftest import solve_json
from helpers import mixed_cluster_file, six_bodies_problem
from pyrmb.bodies.layout import BodyLayout
from pyrmb.solve.pair_deflation import PairDeflation, _rotate, moved_since, whitened_basis
from pyrmb.bodies.quaternion import random_unit, rotation_matrix
from pyrmb.mobility.rpy import rpy_block, rpy_matrix
from pyrmb.bodies.shapes import load_shape


@pytest.mark.parametrize("name", ["sphere42", "cube125"])
def test_whitened_basis_is_force_free_and_orthonormal_in_the_self_mobility(name):
    shape = load_shape(name)
    T, H = whitened_basis(shape)
    M = rpy_matrix(shape.r_ref, shape.a, shape.eta)
    assert T.shape == (3 * shape.n_blobs, 3 * shape.n_blobs - 6)
    assert np.abs(shape.K_ref.T @ T).max() < 1e-10 * np.abs(T).max()
    assert np.abs(T.T @ M @ T - np.eye(T.shape[1])).max() < 1e-9
    assert np.allclose(H, M @ T, rtol=0, atol=1e-12)


def test_rpy_block_is_the_off_diagonal_block_of_rpy_matrix():
    rng = np.random.default_rng(4)
    r = rng.uniform(0, 2, (9, 3))
    a = rng.uniform(0.2, 0.5, 9)
    full = rpy_matrix(r, a)
    assert np.array_equal(rpy_block(r[:4], a[:4], r[4:], a[4:]), full[:12, 12:])


def _pair(gap=0.3, seed=1):
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    rng = np.random.default_rng(seed)
    R = rotation_matrix(random_unit(rng, 2))
    q = np.array([[0.0, 0.0, 0.0], [2.0 + gap + 0.4, 0.3, -0.2]])
    return shapes, np.array([0, 1]), q, R


def test_pair_eigenvalues_are_one_plus_minus_the_singular_values():
    # independent dense reference: the pencil (Y^T M2 Y, Y^T blockdiag(M2) Y), Y the force-free
    # blob forces of each body, against 1 +- sigma(S) of PairDeflation's whitened coupling S
    shapes, species, q, R = _pair()
    lay = BodyLayout(MPI.COMM_SELF, shapes, species)
    pd = PairDeflation(lay, 1.0, 0.0, distance=10.0, sigma=0.1)
    d, _ = pd._geometry(q)
    T = [_rotate(R[b], pd.bases[s][0]) for b, s in enumerate(species)]
    S = T[0].T @ pd._cross(0, 1, q, R, d) @ T[1]
    sigma = np.linalg.svd(S, compute_uv=False)
    r = [q[b] + shapes[s].r_ref @ R[b].T for b, s in enumerate(species)]
    a = np.concatenate([np.full(shapes[s].n_blobs, shapes[s].a) for s in species])
    M2 = rpy_matrix(np.vstack(r), a)
    n0 = 3 * shapes[0].n_blobs
    Mbd = M2.copy()
    Mbd[:n0, n0:] = Mbd[n0:, :n0] = 0.0
    Y = scipy.linalg.block_diag(
        *[
            scipy.linalg.null_space((np.kron(np.eye(shapes[s].n_blobs), R[b]) @ shapes[s].K_ref).T)
            for b, s in enumerate(species)
        ]
    )
    mu = scipy.linalg.eigh(Y.T @ M2 @ Y, Y.T @ Mbd @ Y, eigvals_only=True)
    expected = np.sort(np.concatenate([1 + sigma, 1 - sigma, np.ones(Y.shape[1] - 2 * len(sigma))]))
    assert sigma.max() > 0.1  # the pair is coupled
    assert np.abs(np.sort(mu) - expected).max() < 1e-8


def _solve(pc, mobility="periodic", L=9.0, rtol=1e-10, extra=None, moves=(0.1,)):
    prob, q, theta, F = six_bodies_problem(pc, mobility, L, rtol, "pd_", extra)
    out, its = [], []
    for dq in (0.0,) + tuple(moves):  # a new configuration rebuilds (or keeps) the coarse space
        prob.update(q + dq, theta)
        out.append(prob.solve(F, zero_guess=True))
        its.append(prob.last["iterations"])
    ctx = prob.ksp.getPC().getPythonContext() if pc == "PairDeflationPC" else None
    builds = ctx.builds if ctx is not None else None
    prob.destroy()
    return np.vstack(out), its, builds


@pytest.mark.parametrize("mobility,L", [("periodic", 9.0), ("free", 0.0)])
def test_pair_deflation_gives_the_body_block_velocities_in_fewer_iterations(mobility, L):
    Ub, its_b, _ = _solve("BodyBlockPC", mobility, L)
    Ud, its_d, builds = _solve("PairDeflationPC", mobility, L, extra={"pd_pc_pairs_sigma": "0.05"})
    assert np.linalg.norm(Ud - Ub) / np.linalg.norm(Ub) < 1e-8
    assert builds == 2
    assert all(d < b for d, b in zip(its_d, its_b)), (its_d, its_b)


def test_a_kept_coarse_space_still_solves_to_the_tolerance():
    # the bodies move apart by up to 0.43 R (relative to the mean): below the reuse limit of 0.5,
    # so the coarse space of the first configuration is kept, stale, and the solves still reach
    # the body-block velocities; a limit of 0.1 rebuilds at the second and third configuration
    spread = np.linspace(-1.0, 1.0, 6)[:, None] * np.array([0.15, 0.1, -0.12])
    moves = (spread, 2 * spread)
    Ub, _, _ = _solve("BodyBlockPC", moves=moves)
    Ud, _, builds = _solve("PairDeflationPC", moves=moves, extra={"pd_pc_pairs_reuse": "0.5"})
    assert builds == 1
    assert np.linalg.norm(Ud - Ub) / np.linalg.norm(Ub) < 1e-8
    assert _solve("PairDeflationPC", moves=moves, extra={"pd_pc_pairs_reuse": "0.1"})[2] == 3


def test_moved_since_measures_motion_relative_to_the_mean():
    shapes, species, q, R = _pair()
    lay = BodyLayout(MPI.COMM_SELF, shapes, species)
    assert moved_since((q, R), q + 5.0, R, lay, 0.0) == 0.0  # the whole suspension moved
    assert moved_since((q, R), q + 8.0, R, lay, 8.0) < 1e-12  # one box: the same configuration
    q2 = q.copy()
    q2[1, 0] += 0.2
    assert abs(moved_since((q, R), q2, R, lay, 0.0) - 0.1) < 1e-12  # +-0.1 about the mean
    turn = 0.05
    c, s = np.cos(turn), np.sin(turn)
    R2 = R.copy()
    R2[0] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ R[0]
    rho = np.linalg.norm(shapes[0].r_ref, axis=1).max()
    assert abs(moved_since((q, R), q, R2, lay, 0.0) - rho * turn) < 1e-9


@pytest.mark.parametrize("table", ["PAIR_OPTIONS", "MULTIPOLE_OPTIONS"])
def test_help_lists_the_deflation_options(table):
    from pyrmb.solve import preconditioners
    from pyrmb.options import help_table

    text = help_table()
    assert all(f"-mob_{name} " in text for name, _, _ in getattr(preconditioners, table))


#: 2 ranks in the default suite, 4 (oversubscribed on the 2-core machines) in the slow one.
RANK_COUNTS = [2, pytest.param(4, marks=pytest.mark.slow)]


@pytest.mark.mpi
@pytest.mark.parametrize("n", RANK_COUNTS)
@pytest.mark.parametrize("preset", ["solvers/body_pairs.opts", "solvers/body_multipoles.opts"])
def test_deflation_presets_ranks_agree(tmp_path, preset, n):
    path = mixed_cluster_file(tmp_path, [5, 3], phi=0.15, seed=11)
    out = [solve_json(path, preset, n=k, L=10) for k in (1, n)]
    U1 = np.array(out[0]["U"])
    assert np.linalg.norm(np.array(out[1]["U"]) - U1) / np.linalg.norm(U1) < 40 * 1e-9
    assert [o["n_ranks"] for o in out] == [1, n]
