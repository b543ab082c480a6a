"""The mobility saddle solve (free space) against an independent dense solve, per preset."""

import dataclasses
import os

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from helpers import dense_saddle_velocities
from pyrmb.bodies import quaternion as quat
from pyrmb.bodies.clusters import random_cluster
from pyrmb.bodies.layout import BodyLayout
from pyrmb.options import read_config
from pyrmb.solve.preconditioners import PairDeflationPC
from pyrmb.solve.presets import list_presets, preset_options, resolve
from pyrmb.solve.saddle import MobilityProblem
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.system import make_backend

CONFIG = read_config({"rmb_mobility": "free"})
RTOL = 1e-6
_prefix_counter = [0]


def new_problem(shapes, species, preset=None, petsc_options=None, prefix=None):
    """A free-space problem under its own prefix (``t<k>_`` unless given), its solver options given in code."""
    if prefix is None:
        _prefix_counter[0] += 1
        prefix = f"t{_prefix_counter[0]}_"
    layout = BodyLayout(MPI.COMM_WORLD, shapes, species)
    backend = make_backend(layout, CONFIG, 0.0)
    return MobilityProblem(
        layout, backend, prefix=prefix, preset=preset, petsc_options=petsc_options, owns_backend=True
    )


def solve(shapes, species, q, theta, F, preset=None, rtol=RTOL):
    own_rtol = preset is not None and "ksp_rtol" in dict(preset_options(resolve(preset)))
    prob = new_problem(
        shapes, species, preset, None if own_rtol else {"ksp_rtol": rtol}
    )  # a preset's own wins
    prob.update(q, theta)
    U = prob.solve(F, zero_guess=True)
    info = dict(prob.last)
    prob.destroy()
    return U, info


@pytest.fixture(scope="module")
def mixed_cluster():
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    q, theta, species = random_cluster(shapes, [4, 3], phi=0.15, seed=7)
    rng = np.random.default_rng(2)
    F = rng.standard_normal((7, 6))
    Uref = dense_saddle_velocities(shapes, species, q, theta, F)
    return shapes, species, q, theta, F, Uref


def rel_err(U, Uref):
    return np.linalg.norm(U - Uref) / np.linalg.norm(Uref)


@pytest.mark.parametrize(
    "preset", [p for p in list_presets() if "loose" not in p], ids=lambda p: os.path.basename(p)
)
def test_presets_agree_with_dense_solve(mixed_cluster, preset):
    shapes, species, q, theta, F, Uref = mixed_cluster
    U, info = solve(shapes, species, q, theta, F, preset)
    assert info["reason"] > 0
    # FGMRES/GMRES with right preconditioning: ||r|| <= rtol ||b||; the velocity error is of the
    # same order (condition of the body mobility is O(10) here).
    tol = 20 * (1e-10 if "tight" in preset else RTOL)
    assert rel_err(U, Uref) < tol


def test_loose_preset_is_loose_but_right(mixed_cluster):
    shapes, species, q, theta, F, Uref = mixed_cluster
    U, info = solve(shapes, species, q, theta, F, os.path.join("solvers", "loose.opts"), rtol=1e-3)
    assert rel_err(U, Uref) < 2e-2


def test_fieldsplit_full_equals_body_block_iterations(mixed_cluster):
    # Schur full with exact blockdiag(M)^-1 and Sp^-1 is algebraically the body-block inverse.
    shapes, species, q, theta, F, _ = mixed_cluster
    _, a = solve(shapes, species, q, theta, F, "solvers/body_block.opts")
    _, b = solve(shapes, species, q, theta, F, "solvers/fieldsplit_schur.opts")
    assert a["iterations"] == b["iterations"]


@pytest.mark.parametrize("name", ["sphere42", "cube125"])
def test_single_body_one_iteration(name):
    shape = load_shape(name)
    theta = quat.random_unit(np.random.default_rng(5), 1)
    F = np.array([[0.3, -0.2, -1.0, 0.1, 0.2, -0.3]])
    U, info = solve([shape], np.array([0]), np.zeros((1, 3)), theta, F, "solvers/body_block.opts")
    assert info["iterations"] == 1
    R = quat.rotation_matrix(theta[0])
    Q = np.kron(np.eye(2), R)
    assert np.allclose(U[0], Q @ shape.body_mobility @ Q.T @ F[0], rtol=1e-10)


def test_rotation_equivariance(mixed_cluster):
    shapes, species, q, theta, F, _ = mixed_cluster
    U, _ = solve(shapes, species, q, theta, F, rtol=1e-10)
    rot = quat.from_axis_angle([1.0, 2.0, -0.5], 0.9)
    R = quat.rotation_matrix(rot)
    F_rot = np.concatenate([F[:, :3] @ R.T, F[:, 3:] @ R.T], axis=1)
    theta_rot = quat.product(np.tile(rot, (len(theta), 1)), theta)
    U_rot, _ = solve(shapes, species, q @ R.T, theta_rot, F_rot, rtol=1e-10)
    U_expected = np.concatenate([U[:, :3] @ R.T, U[:, 3:] @ R.T], axis=1)
    assert rel_err(U_rot, U_expected) < 1e-8


def test_update_refreshes_operator_and_preconditioner(mixed_cluster):
    # the same PETSc objects solve a second, moved configuration correctly (no stale operator)
    shapes, species, q, theta, F, _ = mixed_cluster
    for preset in ("solvers/body_block.opts", "solvers/fieldsplit_schur.opts"):
        prob = new_problem(shapes, species, preset, {"ksp_rtol": 1e-9})
        prob.update(q, theta)
        prob.solve(F)
        q2 = q * 1.1 + 0.3
        theta2 = quat.product(quat.from_axis_angle([0, 1.0, 0], 0.4 * np.ones(len(q)))[None][0], theta)
        prob.update(q2, theta2)
        U2 = prob.solve(F)
        prob.destroy()
        assert rel_err(U2, dense_saddle_velocities(shapes, species, q2, theta2, F)) < 1e-7


def test_options_database_after_a_problem_holds_only_what_the_user_gave(mixed_cluster, tmp_path):
    # docs/architecture.md#options: a preset and petsc_options are read while the solver is built,
    # then removed; the user's own option under the prefix stays and wins over both
    shapes, species, q, theta, F, Uref = mixed_cluster
    preset = tmp_path / "pairs.opts"
    preset.write_text(
        "-mob_ksp_type gmres\n-mob_ksp_pc_side right\n-mob_pc_type python\n"
        "-mob_pc_python_type pyrmb.solve.preconditioners.PairDeflationPC\n-mob_pc_pairs_distance 2.9\n"
    )
    opts = PETSc.Options()
    opts.setValue("tdb_ksp_max_it", "321")  # the user's
    before = opts.getAll()
    given = {"ksp_rtol": 1e-9, "ksp_max_it": 7, "pc_pairs_sigma": 0.4, "ksp_no_such_option": None}
    prob = new_problem(shapes, species, str(preset), given, prefix="tdb_")
    try:
        built = opts.getAll()
        pc = prob.ksp.getPC().getPythonContext()
        rtol, _, _, max_it = prob.ksp.getTolerances()
        ksp_type = prob.ksp.getType()
        prob.update(q, theta)
        U = prob.solve(F, zero_guess=True)
    finally:
        prob.destroy()
    destroyed = opts.getAll()
    opts.delValue("tdb_ksp_max_it")
    assert built == before and destroyed == before
    assert isinstance(pc, PairDeflationPC) and pc.sigma == 0.4  # the preset's PC, petsc_options' sigma
    assert pc.distance == 2.9 and ksp_type == "gmres"  # the preset's own values
    assert rtol == 1e-9 and max_it == 321
    assert prob.unused_options == [("tdb_ksp_no_such_option", "")]
    assert prob.solver_options["pc_pairs_sigma"] == "0.4" and prob.solver_options["ksp_max_it"] == "321"
    assert rel_err(U, Uref) < 20 * 1e-9


def test_two_spheres_paper_and_batchelor():
    from pyrmb.cli.commands.twospheres import compute

    U0, rows = compute(MPI.COMM_WORLD, dataclasses.replace(CONFIG, mobility="free"), separations=(2.01, 10.0))
    got = {(o, r): u for o, r, u, *_ in rows}
    assert got[("horizontal", 2.01)] == pytest.approx(1.41, abs=0.01)  # the paper's value
    assert got[("horizontal", 10.0)] == pytest.approx(1 + 3 / 40 + 1 / 2000, abs=1e-3)  # Batchelor
    assert got[("vertical", 10.0)] == pytest.approx(1 + 3 / 20 - 1 / 1000, abs=1e-3)
    # docs/validation.md#two-spheres: 42-blob spheres are within 0.4% of the exact values at 2.01
    assert got[("horizontal", 2.01)] == pytest.approx(1.403397, rel=4e-3)
    assert got[("vertical", 2.01)] == pytest.approx(1.548654, rel=4e-3)
