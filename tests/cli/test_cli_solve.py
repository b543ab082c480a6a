"""python -m pyrmb solve: JSON output, rank-count independence, one-line errors (mpirun)."""

import json

import numpy as np
import pytest

from conftest import run_pyrmb
from helpers import dense_saddle_velocities
from pyrmb.bodies.clusters import random_cluster
from pyrmb.bodies.configuration import Configuration, write_text_configuration
from pyrmb.bodies.shapes import load_shape


@pytest.fixture(scope="module")
def cluster_file(tmp_path_factory):
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    q, theta, species = random_cluster(shapes, [3, 3], phi=0.1, seed=11)
    path = tmp_path_factory.mktemp("cfg") / "cluster.txt"
    conf = Configuration(shapes, species, q, theta)
    write_text_configuration(str(path), conf)
    return str(path), conf


def solve_json(path, n=1, extra=()):
    proc = run_pyrmb(
        [
            "solve",
            "-rmb_mobility",
            "free",
            "-rmb_config",
            path,
            "-rmb_format",
            "json",
            "-mob_ksp_rtol",
            "1e-8",
            *extra,
        ],
        n=n,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_solve_json_matches_dense(cluster_file):
    path, conf = cluster_file
    out = solve_json(path)
    F = np.zeros((conf.n_bodies, 6))
    F[:, 2] = -1.0
    Uref = dense_saddle_velocities(conf.shapes, conf.species, conf.q, conf.theta, F)
    U = np.array(out["U"])
    assert out["iterations"] > 0
    assert np.linalg.norm(U - Uref) / np.linalg.norm(Uref) < 20 * 1e-8


@pytest.mark.mpi
def test_rank_count_independence(cluster_file):
    path, _ = cluster_file
    U1 = np.array(solve_json(path, n=1)["U"])
    for n in (2, 3):
        out = solve_json(path, n=n)
        assert out["n_ranks"] == n
        assert np.linalg.norm(np.array(out["U"]) - U1) / np.linalg.norm(U1) < 20 * 1e-8


@pytest.mark.mpi
@pytest.mark.parametrize("preset", ["fieldsplit_schur", "fieldsplit_upper", "gmres_right"])
def test_presets_on_two_ranks(cluster_file, preset):
    path, _ = cluster_file
    U1 = np.array(solve_json(path, n=1)["U"])
    U2 = np.array(
        solve_json(path, n=2, extra=["-options_file", f"solvers/{preset}.opts", "-mob_ksp_rtol", "1e-8"])["U"]
    )
    assert np.linalg.norm(U2 - U1) / np.linalg.norm(U1) < 40 * 1e-8


def test_table_output_and_force_option(cluster_file):
    path, _ = cluster_file
    proc = run_pyrmb(
        ["solve", "-rmb_mobility", "free", "-rmb_config", path, "-rmb_force", "0,0,-2"], check=True
    )
    rows = [ln.split() for ln in proc.stdout.splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(rows) == 6
    U2 = np.array([[float(x) for x in r[2:]] for r in rows])
    U1 = np.array(solve_json(path)["U"])
    assert np.allclose(U2, 2 * U1, rtol=1e-4, atol=1e-9)  # linear in the force (rtol 1e-6 solves)


BAD_CONFIGS = {
    "unknown_shape": ("sphere43 0 0 0 1 0 0 0\n", "unknown shape 'sphere43'"),
    "short_line": ("sphere42 0 0 0 1 0 0\n", "expected 8 fields"),
    "malformed": ("sphere42 0 0 zero 1 0 0 0\n", "field 4 ('z') 'zero' is not a number"),
    "quaternion": ("sphere42 0 0 0 1 1 0 0\n", "has norm 1.41421"),
    "zero_quaternion": ("sphere42 0 0 0 0 0 0 0\n", "has norm 0"),
    "vertex_missing": ("missing/ball.vertex 0 0 0 1 0 0 0\n", "does not exist"),
    "zero_bodies": ("# nothing here\n", "zero bodies"),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
@pytest.mark.parametrize("n", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_bad_configuration_errors(tmp_path, case, n):
    text, message = BAD_CONFIGS[case]
    path = tmp_path / "bad.txt"
    path.write_text(text)
    proc = run_pyrmb(["solve", "-rmb_mobility", "free", "-rmb_config", str(path)], n=n, timeout=120)
    assert proc.returncode != 0
    first = [ln for ln in proc.stderr.splitlines() if ln.startswith("pyrmb solve: error:")]
    assert first and message in first[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.mpi
def test_more_ranks_than_bodies(tmp_path):
    path = tmp_path / "two.txt"
    path.write_text("sphere42 0 0 0 1 0 0 0\nsphere42 3 0 0 1 0 0 0\n")
    proc = run_pyrmb(["solve", "-rmb_mobility", "free", "-rmb_config", str(path)], n=3, timeout=120)
    assert proc.returncode != 0 and "3 MPI ranks for 2 bodies" in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["-rmb_phii", "0.1"], "unknown option -rmb_phii (did you mean -rmb_phi?)"),
        (["-rmb_format", "xml"], "-rmb_format xml: allowed values are table, json"),
        (["-rmb_ewald_tol", "0.5"], "-rmb_ewald_tol 0.5: allowed range is (0, 0.1]"),
        (["-rmb_force", "1,2"], "-rmb_force 1,2: expected three numbers"),
    ],
)
def test_bad_options(cluster_file, args, message):
    path, _ = cluster_file
    proc = run_pyrmb(["solve", "-rmb_mobility", "free", "-rmb_config", path, *args], timeout=120)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr


def test_help_lists_options():
    proc = run_pyrmb(["solve", "-help"], check=True)
    for name in ("-rmb_config", "-rmb_mobility", "-rmb_ewald_tol", "-rmb_format"):
        assert name in proc.stdout


# --------------------------------------------------------------------------- old module paths
@pytest.mark.parametrize(
    "value, replacement",
    [
        ("pyrmb.preconditioners.BodyBlockPC", "-mob_pc_python_type pyrmb.solve.preconditioners.BodyBlockPC"),
        (
            "pyrmb.preconditioners.PairDeflationPC",
            "-mob_pc_python_type pyrmb.solve.preconditioners.PairDeflationPC",
        ),
        ("pyrmb.solve.preconditioners.CoarseBodyPC", "-mob_pc_python_type coarse_body.CoarseBodyPC"),
        ("pyrmb.preconditioners.CoarseBodyPC", "-mob_pc_python_type coarse_body.CoarseBodyPC"),
    ],
)
def test_an_old_python_type_path_is_refused_with_its_replacement(value, replacement):
    from pyrmb.cli.app import check_petsc_options
    from pyrmb.errors import UserError

    with pytest.raises(UserError) as info:
        check_petsc_options({"mob_ksp_rtol": "1e-6", "mob_pc_python_type": value})
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"-mob_pc_python_type {value}: ") and replacement in text


def test_python_types_of_today_pass_the_check():
    from pyrmb.cli.app import check_petsc_options
    from pyrmb.solve.presets import list_presets, read_preset

    shipped = {k: v for p in list_presets() for k, v in read_preset(p) if k.endswith("python_type")}
    assert "pyrmb.solve.preconditioners.BodyBlockPC" in shipped.values()
    check_petsc_options(shipped)
    check_petsc_options({"mob_pc_python_type": "clusterpc.ClusterPC"})  # a study's, outside pyrmb: PETSc's


def test_an_options_file_with_an_old_python_type_is_refused(cluster_file, tmp_path):
    path, _ = cluster_file
    old = tmp_path / "old.opts"
    old.write_text("-mob_pc_type python\n-mob_pc_python_type pyrmb.preconditioners.BodyBlockPC\n")
    proc = run_pyrmb(["solve", "-rmb_mobility", "free", "-rmb_config", path, "-options_file", str(old)])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("pyrmb solve: error: -mob_pc_python_type pyrmb.preconditioners.BodyBlockPC")
    assert "use -mob_pc_python_type pyrmb.solve.preconditioners.BodyBlockPC" in lines[0]
