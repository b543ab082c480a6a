"""Run by tests/mobility/test_speed_skin.py under mpirun: M f after kept (Verlet-skin) real-space lists.

usage: python skin_mpi_script.py OUT.npy   (rank 0 saves u of every configuration, and the counts
of list builds and refreshes)
"""

import sys

import numpy as np
from mpi4py import MPI

from pyrmb.mobility.periodic import PeriodicRPY

N, L, XI, RADII = 2000, 12.0, 2.2, [0.2435531, 0.1746]


def run(comm):
    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, L, (N, 3))
    f = rng.standard_normal((N, 3))
    a = np.array(RADII)[rng.integers(0, 2, N)]
    cuts = np.linspace(0, N, comm.size + 1).astype(int)
    lo, hi = cuts[comm.rank], cuts[comm.rank + 1]
    b = PeriodicRPY(comm, L, RADII, tol=1e-6, xi=XI)
    out = []
    for k in range(4):
        b.update(x[lo:hi], a[lo:hi])
        if k == 0:
            step = 0.45 * b.nlist.skin / 3  # three moves stay within half the skin
        out.append(np.vstack(comm.allgather(b.apply(f[lo:hi]))))
        d = rng.standard_normal((N, 3))
        x = x + step * d / np.linalg.norm(d, axis=1, keepdims=True)
    halo = comm.allreduce(b.halo is not None, op=MPI.LAND)
    counts = [b.list_builds, b.list_refreshes, int(halo)]
    b.destroy()
    return np.concatenate(out), counts


if __name__ == "__main__":
    u, counts = run(MPI.COMM_WORLD)
    if MPI.COMM_WORLD.rank == 0:
        np.save(sys.argv[1], np.vstack([u, np.array([counts], dtype=float)]))
