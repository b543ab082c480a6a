"""The one assembly of a problem (pyrmb.dynamics.system.System) and the options of MobilityProblem.

- L and phi of the System against the volume of the bodies computed here (every built-in body
  has the volume of the unit sphere, 4 pi/3; docs/numerics.md#units);
- problems side by side get their own options prefixes and their options do not leak;
- a preset given to MobilityProblem gives the iterations of the options-file route (the CLI);
- the fieldsplit sub-solver defaults set in code make -mob_pc_type fieldsplit alone the exact
  Schur factorisation, which is algebraically the body-block preconditioner (same iterations);
- the Ewald tolerance range of the option table is the library's.
"""

import dataclasses
import json
import math

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from conftest import run_pyrmb
from pyrmb.bodies.clusters import random_cluster
from pyrmb.bodies.configuration import Configuration, write_text_configuration
from pyrmb.errors import UserError
from pyrmb.options import read_config
from pyrmb.solve.saddle import DEFAULT_RTOL, MobilityProblem
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.system import System

SPHERE_VOLUME = 4.0 * math.pi / 3.0  # R = 1
FREE = read_config({"rmb_mobility": "free"})


@pytest.fixture(scope="module")
def cluster():
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    q, theta, species = random_cluster(shapes, [3, 2], phi=0.1, seed=4)
    return Configuration(shapes, species, q, theta)


@pytest.mark.parametrize("phi", [0.05, 0.3])
def test_box_side_and_volume_fraction(phi):
    c = read_config({"rmb_shapes": "sphere42:20,cube125:7", "rmb_phi": str(phi), "rmb_mc_sweeps": "2"})
    system = System.from_config(MPI.COMM_WORLD, c)
    L = (27 * SPHERE_VOLUME / phi) ** (1.0 / 3.0)
    assert system.L == pytest.approx(L, rel=1e-14)
    assert system.box == system.L
    assert system.phi == pytest.approx(phi, rel=1e-14)
    assert list(system.counts) == [20, 7] and system.n_bodies == 27
    assert system.case == f"sphere42:20+cube125:7 L={L:.6g} mobility=periodic"
    assert system.report.startswith("Monte Carlo")
    # the same box from the options for a configuration read from a file (-rmb_phi wins over
    # the L the file records), and from -rmb_L
    again = System.from_config(MPI.COMM_WORLD, c, dataclasses.replace(system.conf, L=99.0))
    assert again.L == system.L
    side = System.from_config(MPI.COMM_WORLD, dataclasses.replace(c, phi=0.0, L=2 * L), system.conf)
    assert side.L == 2 * L and side.phi == pytest.approx(phi / 8, rel=1e-14)


def test_free_space_has_no_box(cluster):
    system = System.from_config(MPI.COMM_WORLD, FREE, cluster)
    assert system.L == 0.0 and system.box == 0.0 and system.phi == 0.0
    with pytest.raises(UserError, match="-rmb_L or -rmb_phi"):
        System.from_config(MPI.COMM_WORLD, read_config({}), cluster)


def test_loads_are_the_options_plus_the_file(cluster):
    extra = np.arange(30.0).reshape(5, 6)
    c = dataclasses.replace(FREE, force=(0.0, 1.0, -2.0), torque=(0.5, 0.0, 0.0))
    system = System.from_config(MPI.COMM_WORLD, c, dataclasses.replace(cluster, loads=extra))
    want = extra + np.array([0.0, 1.0, -2.0, 0.5, 0.0, 0.0])
    assert np.array_equal(system.loads, want)


def test_problems_have_their_own_prefixes(cluster):
    system = System.from_config(MPI.COMM_WORLD, FREE, cluster)
    loose = system.new_problem(prefix="loose_", petsc_options={"ksp_rtol": 1e-2})  # the owner's prefixes
    tight = system.new_problem(prefix="tight_", petsc_options={"ksp_rtol": 1e-10, "ksp_gmres_restart": 30})
    default = system.problem
    try:
        assert len({loose.prefix, tight.prefix, default.prefix}) == 3
        assert default.prefix == "mob_"
        assert loose.ksp.getTolerances()[0] == 1e-2
        assert tight.ksp.getTolerances()[0] == 1e-10
        assert default.ksp.getTolerances()[0] == DEFAULT_RTOL  # nothing leaked into -mob_
        its = []
        for problem in (loose, tight, default):
            system.update(problem)
            U = system.solve(problem, zero_guess=True)
            its.append(problem.last["iterations"])
            assert np.all(np.isfinite(U))
        assert its[0] < its[2] < its[1]
        assert not PETSc.Options().hasName("mob_ksp_rtol")
    finally:
        loose.destroy()
        tight.destroy()
        system.destroy()


def _cli_iterations(path, extra):
    proc = run_pyrmb(
        ["solve", "-rmb_mobility", "free", "-rmb_config", path, "-rmb_format", "json", *extra], check=True
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])["iterations"]


def test_preset_equals_options_file(cluster, tmp_path):
    path = str(tmp_path / "cluster.txt")
    write_text_configuration(path, cluster)
    system = System.from_config(MPI.COMM_WORLD, FREE, cluster)
    try:
        for preset in ("fieldsplit_upper", "gmres_right", "none"):
            problem = system.new_problem(preset=preset)
            system.update(problem)
            system.solve(problem, zero_guess=True)
            its = problem.last["iterations"]
            problem.destroy()
            assert its == _cli_iterations(path, ["-options_file", f"solvers/{preset}.opts"]), preset
    finally:
        system.destroy()


def test_fieldsplit_defaults_are_the_exact_schur_factorisation(cluster, tmp_path):
    path = str(tmp_path / "cluster.txt")
    write_text_configuration(path, cluster)
    body_block = _cli_iterations(path, ["-options_file", "solvers/body_block.opts"])
    assert _cli_iterations(path, ["-mob_pc_type", "fieldsplit"]) == body_block
    system = System.from_config(MPI.COMM_WORLD, FREE, cluster)
    problem = system.new_problem(petsc_options={"pc_type": "fieldsplit"})
    try:
        block, schur = problem.ksp.getPC().getFieldSplitSubKSP()
        assert (block.getType(), block.getPC().getType()) == ("preonly", "python")
        assert (schur.getType(), schur.getPC().getType()) == ("preonly", "pbjacobi")
        # an option of the user's still wins over the default set in code
        other = system.new_problem(petsc_options={"pc_type": "fieldsplit", "fieldsplit_1_ksp_type": "gmres"})
        assert other.ksp.getPC().getFieldSplitSubKSP()[1].getType() == "gmres"
        other.destroy()
    finally:
        problem.destroy()
        system.destroy()


def test_a_preset_outside_mob_is_refused(tmp_path, cluster):
    bad = tmp_path / "bad.opts"
    bad.write_text("-ksp_type gmres\n")
    layout_system = System.from_config(MPI.COMM_WORLD, FREE, cluster)
    with pytest.raises(UserError, match="not under the mobility prefix"):
        MobilityProblem(layout_system.layout, layout_system.backend, preset=str(bad))
    layout_system.destroy()


def test_ewald_tolerance_range_is_the_librarys():
    from pyrmb.mobility.periodic import PeriodicRPY
    from pyrmb.mobility.periodic.parameters import TOL_MAX, ToleranceError

    above = math.nextafter(TOL_MAX, 1.0)
    read_config({"rmb_ewald_tol": repr(TOL_MAX)})
    PeriodicRPY(MPI.COMM_WORLD, 10.0, [0.25], tol=TOL_MAX)
    with pytest.raises(UserError, match="allowed range"):
        read_config({"rmb_ewald_tol": repr(above)})
    with pytest.raises(ValueError) as info:
        PeriodicRPY(MPI.COMM_WORLD, 10.0, [0.25], tol=above)
    assert isinstance(info.value, ToleranceError) and info.value.tol == above
