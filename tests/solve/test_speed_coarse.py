"""Coarse body-level preconditioner (a study: studies/precond/coarse_body.py): its dense body mobility and its solves."""

import math
import os

import numpy as np
import pytest
from mpi4py import MPI

from conftest import ROOT, solve_json
from helpers import mixed_cluster_file, six_bodies_problem
from pyrmb.mobility.periodic import PeriodicRPY
from pyrmb.mobility.periodic.body_mobility import XI_RC, BodyEwald, free_rows
from pyrmb.mobility.rpy import rpy_matrix

RADII = [0.7, 1.1]
#: The folder of the study module coarse_body (CoarseBodyPC) and its preset body_coarse.opts.
STUDY = os.path.join(ROOT, "studies", "precond")


def spheres(N=30, L=9.0, seed=3):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5 * L, 1.5 * L, (N, 3))  # any image: the sums wrap
    s = rng.integers(0, 2, N)
    return x, s, L


def test_body_ewald_matches_the_spectral_ewald_backend():
    # independent periodic RPY (PeriodicRPY at tol 1e-6) of the same spheres, k = 0 dropped in both;
    # BodyEwald truncates both sums at exp(-XI_RC^2) relative
    x, s, L = spheres()
    C = BodyEwald(L, RADII).rows(x, np.arange(len(x)), s, x, s)
    b = PeriodicRPY(MPI.COMM_SELF, L, RADII, tol=1e-6, n_blobs=len(x))
    b.update(x, np.array(RADII)[s])
    f = np.random.default_rng(5).standard_normal((len(x), 3))
    u = b.apply(f).ravel()
    b.destroy()
    assert np.linalg.norm(C @ f.ravel() - u) / np.linalg.norm(u) < 4 * math.exp(-(XI_RC**2))


def test_body_ewald_rows_are_blocks_of_the_symmetric_matrix():
    x, s, L = spheres()
    be = BodyEwald(L, RADII)
    full = be.rows(x, np.arange(len(x)), s, x, s)
    part = be.rows(x[7:19], np.arange(7, 19), s[7:19], x, s)  # what a rank builds
    assert np.array_equal(part, full[21:57])
    assert np.abs(full - full.T).max() < 1e-14 * np.abs(full).max()
    assert np.linalg.eigvalsh(full).min() > 0.0


def test_free_rows_equal_the_dense_rpy_matrix():
    x, s, _ = spheres(N=12, L=4.0)  # overlapping spheres included
    a = np.array(RADII)[s]
    ref = rpy_matrix(x, a)
    assert np.abs(free_rows(x, np.arange(12), a, x, a) - ref).max() < 1e-14 * np.abs(ref).max()


def _solve(mobility, pc_python_type, L=0.0, rtol=1e-10):
    extra = {"co_pc_python_type": pc_python_type}
    prob, q, theta, F = six_bodies_problem("BodyBlockPC", mobility, L, rtol, prefix="co_", extra=extra)
    prob.update(q, theta)
    U1 = prob.solve(F, zero_guess=True)
    prob.update(q + 0.1, theta)  # a new configuration rebuilds the coarse matrix
    U2 = prob.solve(F, zero_guess=True)
    prob.destroy()
    return np.vstack([U1, U2])


@pytest.mark.parametrize("mobility,L", [("periodic", 9.0), ("free", 0.0)])
def test_coarse_pc_gives_the_body_block_velocities(mobility, L, monkeypatch):
    monkeypatch.syspath_prepend(STUDY)
    Ub = _solve(mobility, "pyrmb.solve.preconditioners.BodyBlockPC", L)
    Uc = _solve(mobility, "coarse_body.CoarseBodyPC", L)
    assert np.linalg.norm(Uc - Ub) / np.linalg.norm(Ub) < 1e-8


@pytest.mark.mpi
def test_coarse_preset_ranks_agree(tmp_path, monkeypatch):
    monkeypatch.setenv(
        "PYTHONPATH", STUDY, prepend=os.pathsep
    )  # the children's environment (conftest.child_env)
    path = mixed_cluster_file(tmp_path, [3, 3], phi=0.1, seed=11)
    out = [solve_json(path, os.path.join(STUDY, "body_coarse.opts"), n=n, L=12) for n in (1, 2)]
    U1, U2 = (np.array(o["U"]) for o in out)
    assert out[1]["n_ranks"] == 2
    assert np.linalg.norm(U2 - U1) / np.linalg.norm(U1) < 40 * 1e-9
