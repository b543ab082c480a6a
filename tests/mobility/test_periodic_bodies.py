"""Periodic mobility of bodies through the full saddle solve: large-box limit and Hasimoto."""

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from pyrmb.options import read_config
from pyrmb.bodies.quaternion import random_unit
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.system import make_problem

#: Hasimoto (1959) lattice constant of the leading finite-box correction
#: (docs/validation.md#periodic-arrays).
HASIMOTO_C1 = 2.837297479480619


def solve(mobility, shapes, species, q, theta, F, L=0.0, tol=1e-8):
    c = read_config({"rmb_mobility": mobility, "rmb_ewald_tol": str(tol)})
    PETSc.Options().setValue("pb_ksp_rtol", "1e-10")
    prob = make_problem(MPI.COMM_WORLD, c, shapes, species, L, prefix="pb_")
    prob.update(q, theta)
    U = prob.solve(F, zero_guess=True)
    prob.destroy()
    return U


def test_body_pair_in_a_large_box_approaches_free_space():
    # L = 200: U_periodic = U_free - c1/(6 pi eta L) F_total + O(L^-3) (the k = 0 mode of the
    # lattice of pairs is dropped); the rest is O((d/L)^3) relative, d ~ 3 R the pair's extent:
    # (3/200)^3 = 3.4e-6
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    species = np.array([0, 1])
    L = 200.0
    q = np.array([[100.0, 100.0, 100.0], [102.7, 100.9, 99.2]])
    theta = random_unit(np.random.default_rng(4), 2)
    F = np.array([[0.0, 0.0, -1.0, 0.0, 0.0, 0.0], [0.2, 0.0, -1.0, 0.1, 0.0, 0.0]])
    U_free = solve("free", shapes, species, q, theta, F)
    U_per = solve("periodic", shapes, species, q, theta, F, L=L)
    shift = -HASIMOTO_C1 / (6 * np.pi * L) * F[:, :3].sum(axis=0)
    expected = U_free.copy()
    expected[:, :3] += shift
    assert np.abs(U_per - U_free).max() > 10 * np.abs(U_per - expected).max()  # the shift is seen
    assert np.abs(U_per - expected).max() < 1e-5 * np.abs(U_free).max()
