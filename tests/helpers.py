"""Independent dense references for tests (numpy only)."""

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np

from conftest import child_env
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.mobility.rpy import rpy_matrix


def dense_saddle_velocities(shapes, species, q, theta, F, eta=1.0):
    """U = (K^T M^-1 K)^-1 F by dense linear algebra (free-space RPY), (M, 6)."""
    R = rotation_matrix(theta)
    r, a, owner = [], [], []
    for p, s in enumerate(species):
        r.append(q[p] + shapes[s].r_ref @ R[p].T)
        a.append(np.full(shapes[s].n_blobs, shapes[s].a))
        owner.append(np.full(shapes[s].n_blobs, p))
    r, a, owner = np.concatenate(r), np.concatenate(a), np.concatenate(owner)
    M = rpy_matrix(r, a, eta)
    n = len(r)
    K = np.zeros((3 * n, 6 * len(species)))
    for i in range(n):
        p = owner[i]
        d = r[i] - q[p]
        K[3 * i : 3 * i + 3, 6 * p : 6 * p + 3] = np.eye(3)
        # omega x d = -[d]_x omega
        K[3 * i : 3 * i + 3, 6 * p + 3 : 6 * p + 6] = -np.array(
            [[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]]
        )
    Minv_K = np.linalg.solve(M, K)
    N = np.linalg.inv(K.T @ Minv_K)
    return (N @ np.asarray(F).ravel()).reshape(-1, 6)


def fused_coefficients(tb, r2, si, sj):
    """F and (G - F)/r^2 of the real-space kernel at r^2 = r2 as the pair lists compute them.

    ``pairlist_kernels.pair_coefficients`` with the tables of the RealSpaceTable tb (eta = 1).
    """
    from pyrmb.mobility.periodic.pairlist_kernels import pair_coefficients

    return pair_coefficients(
        r2, si, sj, tb.radii, tb.F, tb.G, tb.inv_dr, 1.0, tb.PF, tb.PD, tb.inv_dr_fused, tb.k_fused
    )


def six_bodies_problem(pc, mobility, L, rtol, prefix, extra=None):
    """Three sphere42 and three cube125, the mobility problem with PCPYTHON ``pc`` under ``prefix``.

    Returns (problem, q (6,3), theta (6,4), F (6,6)); the PETSc options are set for the
    problem's setFromOptions and removed again.
    """
    from mpi4py import MPI
    from petsc4py import PETSc

    from pyrmb.options import read_config
    from pyrmb.bodies.quaternion import random_unit
    from pyrmb.bodies.shapes import load_shape
    from pyrmb.dynamics.system import make_problem

    shapes = [load_shape("sphere42"), load_shape("cube125")]
    species = np.array([0, 1, 0, 1, 1, 0])
    rng = np.random.default_rng(2)
    q = np.array(
        [[1.0, 1.0, 1.0], [3.6, 1.2, 0.8], [1.1, 3.7, 1.3], [3.4, 3.5, 3.9], [1.2, 1.3, 3.8], [3.9, 1.0, 3.6]]
    ) + (2.0 if L else 0.0)
    theta = random_unit(rng, len(species))
    F = rng.standard_normal((len(species), 6))
    c = read_config({"rmb_mobility": mobility, "rmb_ewald_tol": "1e-6"})
    values = {
        f"{prefix}ksp_rtol": str(rtol),
        f"{prefix}pc_type": "python",
        f"{prefix}pc_python_type": f"pyrmb.solve.preconditioners.{pc}",
    }
    values.update(extra or {})
    opts = PETSc.Options()
    for k, v in values.items():
        opts.setValue(k, v)
    prob = make_problem(MPI.COMM_WORLD, c, shapes, species, L, prefix=prefix)
    for k in values:
        opts.delValue(k)
    return prob, q, theta, F


def mixed_cluster_file(folder, counts, phi, seed):
    """A random cluster of counts = [n sphere42, n cube125] at phi written as text into folder."""
    from pyrmb.bodies.clusters import random_cluster
    from pyrmb.bodies.configuration import Configuration, write_text_configuration
    from pyrmb.bodies.shapes import load_shape

    shapes = [load_shape("sphere42"), load_shape("cube125")]
    q, theta, species = random_cluster(shapes, counts, phi=phi, seed=seed)
    path = str(folder / "cluster.txt")
    write_text_configuration(path, Configuration(shapes, species, q, theta))
    return path


#: mpirun, if installed (the MPI tests are skipped, and say so, without it).
MPIRUN = shutil.which("mpirun")


def mpirun_script(script, n, out, timeout=300):
    """Run ``python SCRIPT OUT`` under ``mpirun -n N`` (one numba thread per rank) and load OUT.npy."""
    env = child_env(NUMBA_NUM_THREADS="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [MPIRUN, "-n", str(n), sys.executable, str(script), str(out)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, res.stdout + res.stderr
    return np.load(out)


#: The run of tests/cli/test_run.py and its restart checks: a small periodic case: 8 spheres at phi = 0.1, loose Ewald tolerance, 12 rk2a steps.
BASE = [
    "run",
    "-rmb_shapes",
    "sphere42:8",
    "-rmb_phi",
    "0.1",
    "-rmb_seed",
    "3",
    "-rmb_mobility",
    "periodic",
    "-rmb_ewald_tol",
    "1e-4",
    "-rmb_dt",
    "0.2",
    "-rmb_quiet",
    "-mob_ksp_rtol",
    "1e-8",
]


def frames(folder):
    with h5py.File(os.path.join(folder, "trajectory.h5"), "r") as f:
        return {k: f["frames"][k][()] for k in ("step", "time", "q", "theta", "u", "omega")}


def assert_same_frames(a, b, rtol):
    assert np.array_equal(a["step"], b["step"])
    for k in ("time", "q", "theta", "u", "omega"):
        scale = np.abs(a[k]).max()
        assert np.abs(a[k] - b[k]).max() <= rtol * scale, k
