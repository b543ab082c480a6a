"""``PeriodicRPY.tune``: time a few Ewald splitting parameters xi at a fixed tolerance.

A time step costs one configuration update and a few products, so each xi is judged by the
predicted milliseconds per step (docs/numerics.md#cost-model):

    t_step = t_refresh + t_build / UPDATES_PER_BUILD + PRODUCTS_PER_UPDATE t_product

with t_build a fresh real-space list, t_refresh an update that keeps it (the Verlet list) and
t_product a product M F, each timed at the given configuration.  Products alone would favour a
small xi, whose many real-space pairs make every update dearer (125 spheres at phi 0.1: 0.7 xi
took 13 % less per product and 35 % more per step,
docs/performance.md#what-limits-the-iterations-and-the-ewald-split-checked-by-timing).
"""

import time

import numpy as np
from mpi4py import MPI

from pyrmb.errors import UserError
from pyrmb.mobility.periodic.parameters import choose_parameters

__all__ = ["PRODUCTS_PER_UPDATE", "UPDATES_PER_BUILD", "tune_xi"]

#: Products of M per configuration update: the initial residual and three GMRES iterations of
#: the warm-started solves of runs/*.opts (measured 2.9-4.0 products per solve, docs/performance.md).
PRODUCTS_PER_UPDATE = 4
#: Updates per fresh real-space list: the Verlet list (pairlist.SKIN_OVER_RC) was rebuilt every
#: 12 steps of dt = 0.05 t_s for 125 cubes at phi 0.4 (docs/performance.md).
UPDATES_PER_BUILD = 10


def _timed(comm, fn, repeats=1):
    """Seconds per call of fn (the slowest rank), after a barrier."""
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return comm.allreduce((time.perf_counter() - t0) / repeats, op=MPI.MAX)


def tune_xi(cls, comm, L, radii, r, radius, eta, tol, factors=(0.7, 0.85, 1.0, 1.2, 1.45), repeats=3, **kw):
    """Time updates and products at xi = factor * (the default xi); keep the cheapest step (collective).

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
        Timed list refreshes and products per xi (after one untimed update and product, and one
        timed fresh build).
    kw : further constructor arguments (``window``, ``grid``, ...).

    Returns
    -------
    backend : the backend of the cheapest step (the others are destroyed).
    table : list of (xi, M, r_c, seconds per product, seconds per update, seconds per step),
        one per xi that was valid; an update is a refresh plus 1/UPDATES_PER_BUILD of a build.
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
        b.update(r, radius)  # untimed: the first update and product compile the kernels
        b.apply(f)

        def build(b=b):
            b.forget_lists()
            b.update(r, radius)

        t_build = _timed(comm, build)
        t_refresh = _timed(comm, lambda b=b: b.update(r, radius), repeats)
        t_product = _timed(comm, lambda b=b: b.apply(f), repeats)
        t_update = t_refresh + t_build / UPDATES_PER_BUILD
        t_step = t_update + PRODUCTS_PER_UPDATE * t_product
        table.append((b.params.xi, b.params.M, b.params.r_c, t_product, t_update, t_step))
        if best is None or t_step < best[1]:
            if best is not None:
                best[0].destroy()
            best = (b, t_step)
        else:
            b.destroy()
    return best[0], table
