"""Independent dense references for tests (numpy only)."""

import os
import shutil
import subprocess
import sys

import numpy as np

from pyrmb.quaternion import rotation_matrix
from pyrmb.rpy import rpy_matrix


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
    from pyrmb.periodic.pairlist_kernels import pair_coefficients

    return pair_coefficients(
        r2, si, sj, tb.radii, tb.F, tb.G, tb.inv_dr, 1.0, tb.PF, tb.PD, tb.inv_dr_fused, tb.k_fused
    )


#: mpirun, if installed (the MPI tests are skipped, and say so, without it).
MPIRUN = shutil.which("mpirun")


def mpirun_script(script, n, out, timeout=300):
    """Run ``python SCRIPT OUT`` under ``mpirun -n N`` (one numba thread per rank) and load OUT.npy."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [MPIRUN, "-n", str(n), sys.executable, str(script), str(out)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, res.stdout + res.stderr
    return np.load(out)
