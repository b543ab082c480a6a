"""tune: every solver preset reaches the same velocities; preconditioner reuse; bad input.

Small periodic systems (Ewald tolerance 1e-4) from the Monte Carlo of initial_configuration.
Cubes need L > 4 circumradii for the minimum image, so the denser cube and mixture cases have
more bodies (12 at phi 0.25, 20 at phi 0.45).
"""

import json
import math

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from pyrmb.cli.commands.tune import cases_from_config, step_configuration, tune_rows
from pyrmb.dynamics.initial import initial_configuration
from pyrmb.bodies.layout import BodyLayout
from pyrmb.options import read_config
from pyrmb.solve.saddle import MobilityProblem
from pyrmb.dynamics.system import external_loads, make_backend

#: A preset's velocities may differ from the tightest preset's by this many times its rtol
#: (the velocity error is the residual times a condition number of order 10 here).
ERROR_FACTOR = 100.0
SHAPES = {"spheres": "sphere42", "cubes": "cube125", "mixture": "sphere42,cube125"}
#: (shape kind, phi) -> bodies
COUNTS = {0.05: 10, 0.25: 12, 0.45: 20}
#: Cases run by default (the others are marked slow).
FAST = {("mixture", 0.25), ("spheres", 0.45), ("cubes", 0.05)}


def species_option(kind, phi):
    n = COUNTS[phi] if kind != "spheres" else 10
    names = SHAPES[kind].split(",")
    return ",".join(f"{s}:{n // len(names)}" for s in names)


def options(kind, phi, **extra):
    d = {
        "rmb_shapes": species_option(kind, phi),
        "rmb_phi": str(phi),
        "rmb_ewald_tol": "1e-4",
        "rmb_seed": "3",
    }
    d.update({f"rmb_{k}": str(v) for k, v in extra.items()})
    return d


def check_agreement(rows):
    ref = [r for r in rows if r["preset"] == rows[0]["reference"]][0]
    assert ref["preset"].startswith("tight")
    Uref = np.array(ref["U"])
    scale = np.linalg.norm(Uref, axis=1).max()
    for r in rows:
        assert r["converged"], r["preset"]
        assert r["true_residual"] <= 2.0 * r["rtol"], (r["preset"], r["true_residual"], r["rtol"])
        err = np.linalg.norm(np.array(r["U"]) - Uref, axis=1).max() / scale
        assert err == pytest.approx(r["error"], rel=1e-9, abs=1e-15)
        assert err <= ERROR_FACTOR * r["rtol"], (r["preset"], err, r["rtol"])


_PREFIX = iter(range(10**6))


def run_in_process(opts, **kw):
    """(rows, options left, prefix of the first case, conf, L) of tune_rows on the options."""
    c = read_config(opts)
    conf, L, _ = initial_configuration(c)
    base = f"tt{next(_PREFIX)}x"
    rows, left = tune_rows(MPI.COMM_WORLD, conf, L, cases_from_config(c), repeats=0, prefix_base=base, **kw)
    return rows, left, f"{base}0_", conf, L


CASES = [
    pytest.param(kind, phi, marks=() if (kind, phi) in FAST else pytest.mark.slow, id=f"{kind}-{phi}")
    for kind in SHAPES
    for phi in COUNTS
]


@pytest.mark.parametrize("kind,phi", CASES)
def test_presets_agree_one_rank(kind, phi):
    rows, _, _, conf, _ = run_in_process(options(kind, phi))
    assert {r["preset"] for r in rows} >= {
        "body_block.opts",
        "fieldsplit_schur.opts",
        "none.opts",
        "tight.opts",
        "loose.opts",
        "gmres_right.opts",
    }
    check_agreement(rows)
    by = {r["preset"]: r for r in rows}
    # fieldsplit Schur full is algebraically the body-block preconditioner
    assert abs(by["fieldsplit_schur.opts"]["iterations"] - by["body_block.opts"]["iterations"]) <= 1
    assert by["none.opts"]["iterations"] > by["body_block.opts"]["iterations"]


TWO_RANK = [
    pytest.param("spheres", 0.05, id="spheres-0.05"),
    pytest.param("cubes", 0.25, marks=pytest.mark.slow, id="cubes-0.25"),
    pytest.param("mixture", 0.45, marks=pytest.mark.slow, id="mixture-0.45"),
]


@pytest.mark.parametrize("kind,phi", TWO_RANK)
def test_presets_agree_two_ranks(pyrmb_cli, kind, phi):
    opts = options(kind, phi)
    args = ["tune", "-rmb_tune_repeats", "0", "-rmb_tune_step", "0", "-rmb_format", "json"]
    for k, v in opts.items():
        args += [f"-{k}", v]
    proc = pyrmb_cli(args, n=2, check=True)
    out = json.loads(proc.stdout)
    assert out["n_ranks"] == 2 and out["options_left"] == []
    check_agreement(out["rows"])
    # and the same velocities as one rank (the same Monte Carlo configuration)
    rows1, _, _, _, _ = run_in_process(dict(opts, rmb_tune_presets="tight"))
    U1, U2 = (
        np.array(rows1[0]["U"]),
        np.array([r for r in out["rows"] if r["preset"] == "tight.opts"][0]["U"]),
    )
    assert np.abs(U2 - U1).max() <= 1e-8 * np.abs(U1).max()


# --------------------------------------------------------------------------- reuse
def _problem(conf, L, c, tol, prefix):
    layout = BodyLayout(MPI.COMM_WORLD, conf.shapes, conf.species)
    return MobilityProblem(layout, make_backend(layout, c, L), prefix=prefix, pc_reuse_tol=tol)


def _two_step_solves(tol, prefix, kind="mixture", step=0.5):
    c = read_config(options(kind, 0.05))
    conf, L, _ = initial_configuration(c)
    F = external_loads(c, conf.n_bodies)
    p = _problem(conf, L, c, tol, prefix)
    p.update(conf.q, conf.theta)
    U0 = p.solve(F, zero_guess=True)
    # a large step with a spin so that the rotations change noticeably
    U = U0.copy()
    U[:, 3:] += 0.05
    q2, th2, _, angle = step_configuration(conf.q, conf.theta, U, step, L)
    p.update(q2, th2)
    U1 = p.solve(F, zero_guess=True)
    its, refreshed = p.last["iterations"], p.pc_refreshed
    p.backend.destroy()
    p.destroy()
    return U1, its, refreshed, angle


def test_reuse_tolerance_zero_is_no_reuse():
    U_a, its_a, ref_a, angle = _two_step_solves(0.0, "reuse_a_")
    U_b, its_b, ref_b, _ = _two_step_solves(1e-300, "reuse_b_")  # the reuse path, all refreshed
    assert angle > 0.01
    assert ref_a == ref_b == len(U_a)
    assert its_a == its_b
    assert np.array_equal(U_a, U_b)


def test_reuse_converges_to_the_same_velocities():
    U_fresh, its_fresh, _, angle = _two_step_solves(0.0, "reuse_c_")
    U_kept, its_kept, refreshed, _ = _two_step_solves(math.inf, "reuse_d_")
    assert refreshed == 0
    # a stale preconditioner changes the path, not the answer
    assert not np.array_equal(U_fresh, U_kept)
    scale = np.linalg.norm(U_fresh, axis=1).max()
    assert np.linalg.norm(U_kept - U_fresh, axis=1).max() <= ERROR_FACTOR * 1e-6 * scale
    assert its_kept >= its_fresh - 1


def test_tune_time_step_experiment():
    rows, _, _, _, _ = run_in_process(options("spheres", 0.05, tune_presets="body_block"), step=0.05)
    r = rows[0]
    for key in ("step_its_zero", "step_its_warm", "step_its_zero_reuse", "step_its_warm_reuse"):
        assert r[key] > 0
    assert r["step_its_warm"] < r["step_its_zero"]  # the warm start pays


# --------------------------------------------------------------------------- bad input
def test_missing_preset(pyrmb_cli):
    proc = pyrmb_cli(["tune", "-rmb_tune_presets", "body_block,no_such_preset", "-rmb_phi", "0.1"])
    assert proc.returncode == 2
    assert "preset 'no_such_preset' not found" in proc.stderr


def test_non_numeric_sweep_value(pyrmb_cli):
    proc = pyrmb_cli(["tune", "-rmb_phi", "0.1", "-rmb_tune_sweep", "mob_ksp_gmres_restart=30,sixty"])
    assert proc.returncode == 2
    assert "value 'sixty' of mob_ksp_gmres_restart is not a number" in proc.stderr
    proc = pyrmb_cli(["tune", "-rmb_phi", "0.1", "-rmb_tune_sweep", "rmb_ewald_tol=1e-3,tight"])
    assert proc.returncode == 2 and "'tight'" in proc.stderr


def test_unknown_petsc_option_is_reported():
    opts = PETSc.Options()
    before = opts.getAll()
    rows, left, prefix, _, _ = run_in_process(
        options(
            "spheres", 0.05, shapes="sphere42:3", tune_presets="loose", tune_sweep="mob_ksp_gmres_restrat=30"
        ),
        mob_options=(("ksp_no_such_option", "1"),),
    )
    assert dict(left) == {f"{prefix}ksp_gmres_restrat": "30", f"{prefix}ksp_no_such_option": "1"}
    assert opts.getAll() == before  # the preset's and the cases' options are gone again


def test_unknown_petsc_option_cli(pyrmb_cli):
    proc = pyrmb_cli(
        [
            "tune",
            "-rmb_shapes",
            "sphere42:2",
            "-rmb_phi",
            "0.05",
            "-rmb_ewald_tol",
            "1e-3",
            "-rmb_tune_presets",
            "loose",
            "-rmb_tune_repeats",
            "0",
            "-rmb_tune_step",
            "0",
            "-mob_ksp_gmres_restrat",
            "30",
        ],
        check=True,
    )
    assert (
        "Option left: name:-tune0_ksp_gmres_restrat value: 30  (-mob_ksp_gmres_restrat of loose.opts)"
        in proc.stdout
    )
