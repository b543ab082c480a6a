"""Run by tests/test_periodic_mpi.py under mpirun: u = M f of a fixed cloud, saved by rank 0.

usage: python periodic_mpi_script.py OUT.npy LAYOUT
"""
import sys

import numpy as np
from mpi4py import MPI

from pyrmb.periodic import PeriodicRPY


def cloud():
    rng = np.random.default_rng(7)
    N, L = 400, 6.0
    x = rng.uniform(-0.5 * L, 1.5 * L, (N, 3))
    f = rng.standard_normal((N, 3))
    f -= f.mean(axis=0)
    a = np.array([0.2435531, 0.1746])[rng.integers(0, 2, N)]
    return x, f, a, L


def main(out, layout):
    comm = MPI.COMM_WORLD
    x, f, a, L = cloud()
    N = x.shape[0]
    # uneven contiguous blocks; the last rank of 4 owns nothing
    cuts = {1: [0, N], 2: [0, 150, N], 4: [0, 90, 250, N, N]}[comm.size]
    lo, hi = cuts[comm.rank], cuts[comm.rank + 1]
    b = PeriodicRPY(comm, L, [0.2435531, 0.1746], tol=1e-6, xi=2.2, grid=layout)
    b.update(x[lo:hi], a[lo:hi])
    u = b.apply(f[lo:hi])
    b.update(x[lo:hi] + 0.37, a[lo:hi])          # a second configuration reuses the plans
    u2 = b.apply(f[lo:hi])
    us = comm.gather(np.hstack([u, u2]), root=0)
    if comm.rank == 0:
        np.save(out, np.vstack(us))
    b.destroy()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
