"""Run by tests/mobility/test_periodic_mpi.py under mpirun: u = M f of a fixed cloud, saved by rank 0.

usage: python periodic_mpi_script.py OUT.npy   (saves the distributed and replicated results)
"""

import sys

import numpy as np
from mpi4py import MPI

from pyrmb.mobility.periodic import PeriodicRPY


def cloud(N=400, L=6.0):
    rng = np.random.default_rng(7)
    x = rng.uniform(-0.5 * L, 1.5 * L, (N, 3))
    f = rng.standard_normal((N, 3))
    f -= f.mean(axis=0)
    a = np.array([0.2435531, 0.1746])[rng.integers(0, 2, N)]
    return x, f, a, L


def product(comm, layout, N=400, L=6.0, xi=2.2, halo=False):
    x, f, a, L = cloud(N, L)
    N = x.shape[0]
    # uneven contiguous blocks; the last rank of 4 owns nothing
    cuts = {1: [0, N], 2: [0, N // 3, N], 4: [0, N // 4, 2 * N // 3, N, N]}[comm.size]
    lo, hi = cuts[comm.rank], cuts[comm.rank + 1]
    b = PeriodicRPY(comm, L, [0.2435531, 0.1746], tol=1e-6, xi=xi, grid=layout)
    b.update(x[lo:hi], a[lo:hi])
    u = b.apply(f[lo:hi])
    b.update(x[lo:hi] + 0.37, a[lo:hi])  # a second configuration reuses the plans
    u2 = b.apply(f[lo:hi])
    if halo and comm.size > 1:
        assert b.halo is not None, "real-space halos expected"
    us = comm.gather(np.hstack([u, u2]), root=0)
    b.destroy()
    return np.vstack(us) if comm.rank == 0 else None


def main(out, comm=MPI.COMM_WORLD):
    res = [product(comm, layout) for layout in ("distributed", "replicated")]
    res += [product(comm, "distributed", N=900, L=9.0, xi=2.2, halo=True)]
    if comm.rank == 0:
        np.save(out, np.concatenate(res))


if __name__ == "__main__":
    main(sys.argv[1])
