"""``PeriodicRPY.tune``: time a few Ewald splitting parameters xi at a fixed tolerance."""

import time

import numpy as np
from mpi4py import MPI

from pyrmb.errors import UserError
from pyrmb.periodic.parameters import choose_parameters

__all__ = ["tune_xi"]


def tune_xi(cls, comm, L, radii, r, radius, eta, tol, factors=(0.7, 0.85, 1.0, 1.2, 1.45), repeats=3, **kw):
    """Time products at xi = factor * (the default xi) and keep the fastest backend (collective).

    Parameters
    ----------
    cls : the backend class (``PeriodicRPY``).
    comm : mpi4py communicator.
    L : float
        Box side (R).  radii : the blob radii (R).  eta : viscosity.
    r : ndarray of float, shape (n_local, 3)
        Blob positions of this rank (R).
    radius : ndarray of float, shape (n_local,)
        Their radii (R).
    tol : float
        Relative tolerance of M F.
    factors : sequence of float
        Multiples of the default xi to time.
    repeats : int
        Timed products per xi (after one untimed).
    kw : further constructor arguments (``window``, ``grid``, ...).

    Returns
    -------
    backend : the fastest backend (the others are destroyed).
    table : list of (xi, M, r_c, seconds per product), one per xi that was valid.
    """
    n_total = comm.allreduce(np.asarray(r).reshape(-1, 3).shape[0])
    window = kw.get("window", "gaussian")
    base = choose_parameters(L, radii, tol, n_total, eta, window=window).xi
    rng = np.random.default_rng(0)
    f = rng.standard_normal(np.asarray(r).reshape(-1, 3).shape)
    best, table = None, []
    for fac in factors:
        try:
            b = cls(comm, L, radii, eta, tol, xi=base * fac, n_blobs=n_total, **kw)
        except UserError:
            continue
        b.update(r, radius)
        b.apply(f)
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(repeats):
            b.apply(f)
        dt = comm.allreduce((time.perf_counter() - t0) / repeats, op=MPI.MAX)
        table.append((b.params.xi, b.params.M, b.params.r_c, dt))
        if best is None or dt < best[1]:
            if best is not None:
                best[0].destroy()
            best = (b, dt)
        else:
            b.destroy()
    return best[0], table
