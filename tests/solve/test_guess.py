"""The initial guess of the mobility solves: Lagrange extrapolation of earlier solutions.

- The weights reproduce every polynomial of degree < n through n nodes (an exact identity).
- The history extrapolates a field quadratic in time exactly from three solves, keeps one
  solution per time, and starts from the last solution where it must not extrapolate.
- Along a run (free space, three spheres), the extrapolated guesses give the trajectory of the
  plain warm start to the solver tolerance, with fewer GMRES iterations.
"""

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pyrmb.bodies.clusters import random_cluster
from pyrmb.dynamics.sedimentation import Sedimentation
from pyrmb.solve.guess import MAX_REACH, SolutionHistory, lagrange_weights
from pyrmb.options import read_config
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.simulation import Simulation
from pyrmb.dynamics.system import external_loads, make_problem


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_weights_reproduce_polynomials_below_the_node_count(n):
    rng = np.random.default_rng(n)
    nodes = np.sort(rng.uniform(0.0, 3.0, n))
    for degree in range(n):
        c = rng.normal(size=degree + 1)
        for t in (nodes[-1] + 0.7, nodes[0] - 0.2, 0.5 * (nodes[0] + nodes[-1])):
            w = lagrange_weights(nodes, t)
            assert np.dot(w, np.polyval(c, nodes)) == pytest.approx(np.polyval(c, t), rel=1e-12, abs=1e-12)


def _field(t):
    """A blob and a body field quadratic in t (shapes (4, 3) and (2, 6))."""
    base = np.arange(12.0).reshape(4, 3)
    return base + 0.3 * t - 0.05 * t * t * base, np.full((2, 6), 1.0 - 0.2 * t + 0.01 * t * t)


def test_quadratic_field_extrapolated_exactly_and_one_entry_per_time():
    h = SolutionHistory(order=2)
    assert h.guess(1.0) is None  # nothing stored
    h.record(0.0, *_field(0.0))
    assert h.guess(1.0) is None  # one solution: the plain warm start
    h.record(1.0, *_field(99.0))
    h.record(1.0, *_field(1.0))  # a later solve at the same time replaces the earlier one
    h.record(2.5, *_field(2.5))
    assert [e[0] for e in h.entries] == [0.0, 1.0, 2.5]
    for t in (3.0, 2.5 + MAX_REACH * 2.5):
        lam, U = h.guess(t)
        ref = _field(t)
        assert np.allclose(lam, ref[0], rtol=1e-12, atol=1e-12)
        assert np.allclose(U, ref[1], rtol=1e-12, atol=1e-12)
    h.record(3.0, *_field(3.0))
    assert [e[0] for e in h.entries] == [1.0, 2.5, 3.0]  # the oldest dropped


@pytest.mark.parametrize("t", [2.0, 1.0, 2.0 + 1.01 * MAX_REACH * 2.0])
def test_no_extrapolation_to_the_same_or_an_earlier_time_or_a_jump(t):
    h = SolutionHistory(order=2)
    for s in (0.0, 1.0, 2.0):
        h.record(s, *_field(s))
    assert h.guess(t) is None


def test_order_zero_keeps_only_the_last_solve_and_bad_orders_are_refused():
    h = SolutionHistory(order=0)
    for s in (0.0, 1.0):
        h.record(s, *_field(s))
    assert len(h.entries) == 1 and h.guess(2.0) is None
    with pytest.raises(ValueError, match="allowed 0 to"):
        SolutionHistory(order=4)


CONFIG = read_config({"rmb_mobility": "free"})
RTOL = 1e-10
PREFIX = "guesstest_"
DT = 2.0  # simulation units (U0 ~ 0.05 R per unit time)
STEPS = 8


def _run(order):
    shapes = [load_shape("sphere42")]
    q, theta, species = random_cluster(shapes, [3], phi=0.1, seed=4)
    opts = PETSc.Options()
    opts.setValue(PREFIX + "ksp_rtol", str(RTOL))
    try:
        problem = make_problem(MPI.COMM_WORLD, CONFIG, shapes, species, 0.0, prefix=PREFIX)
        loads = external_loads(CONFIG, len(species))
        sed = Sedimentation(problem, problem.layout.local(loads), 0.0, 0.0, 0.1, guess_order=order)
        sim = Simulation(sed, q, theta, DT, max_steps=STEPS, prefix=PREFIX)
        sim.run()
        y = sim.layout.allgather_bodies(sim.ts.getSolution().getArray().reshape(-1, 7))
        its = sed.iterations
        sim.destroy()
        problem.destroy()
    finally:
        opts.delValue(PREFIX + "ksp_rtol")
    return y, its


def test_extrapolated_guesses_keep_the_trajectory_and_save_iterations():
    y0, its0 = _run(0)
    y2, its2 = _run(2)
    travel = np.linalg.norm(y0[:, :3] - _run_start())
    assert np.max(np.abs(y2 - y0)) <= 1e3 * RTOL * max(travel, 1.0)
    assert its2 < its0


def _run_start():
    q, _, _ = random_cluster([load_shape("sphere42")], [3], phi=0.1, seed=4)
    return q
