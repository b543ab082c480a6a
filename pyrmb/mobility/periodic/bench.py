"""Benchmark of the periodic RPY mobility product (``python -m pyrmb bench mobility``).

main(comm, argv) prints, on rank 0:
1. for 125 sphere42 bodies (5,250 blobs) and 125 cube125 bodies (15,625 blobs) at phi = 0.1 and
   0.4 and tolerances 1e-3 and 1e-6: the chosen parameters and ms per product split into real
   space / spreading / FFT / k-scaling / interpolation / communication;
2. ms per product for 10^3 .. 10^6 blobs (sphere42 bodies) at phi = 0.1, tol 1e-3, the log-log
   slope, and the peak memory (resource.getrusage, max over ranks).

Bodies sit on a cubic lattice with random jitter and random orientations (overlaps between
neighbouring cubes at phi = 0.4 are possible and irrelevant for the cost).  Options:
``--max-blobs N`` (default 1e6), ``--layout distributed|replicated``, ``--repeats R``.
"""

import argparse
import logging
import math
import resource
import time

import numpy as np
from mpi4py import MPI

from pyrmb.bodies import quaternion
from pyrmb.mobility.periodic.backend import PeriodicRPY
from pyrmb.bodies.packing import box_side
from pyrmb.bodies.shapes import load_shape

_log = logging.getLogger("pyrmb.mobility.periodic.bench")  # not __name__: "__main__" when run as a script


def suspension(shape, n_bodies, phi, seed=0):
    """Blob positions (n_bodies * n_shape, 3) and box side L for bodies of volume 4 pi/3."""
    body = load_shape(shape)  # the built-in body (pyrmb.bodies.shapes)
    ref = body.r_ref
    L = box_side([body], [n_bodies], phi)
    rng = np.random.default_rng(seed)
    nl = int(math.ceil(n_bodies ** (1 / 3)))
    site = np.stack(np.meshgrid(*[np.arange(nl)] * 3, indexing="ij"), -1).reshape(-1, 3)
    site = site[rng.permutation(site.shape[0])[:n_bodies]]
    q = (site + 0.5 + rng.uniform(-0.1, 0.1, site.shape)) * (L / nl)
    R = quaternion.rotation_matrix(quaternion.random_unit(rng, n_bodies))
    x = (q[:, None, :] + np.einsum("bij,nj->bni", R, ref)).reshape(-1, 3)
    return x, L


def _time_products(comm, b, f, repeats):
    b.apply(f)  # warm-up (numba, FFTW plans)
    comm.Barrier()
    t0 = time.perf_counter()
    b.apply(f)
    t1 = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    n = int(min(max(math.ceil(1.0 / max(t1, 1e-6)), repeats), 50))  # same count on all ranks
    b.timings(reset=True)
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(n):
        b.apply(f)
    comm.Barrier()
    dt = (time.perf_counter() - t0) / n
    t = b.timings(reset=True)
    split = {
        k: comm.allreduce(t[k], op=MPI.MAX) / n for k in ("real", "spread", "fft", "scale", "interp", "comm")
    }
    return comm.allreduce(dt, op=MPI.MAX), split


def _local(comm, x):
    n = x.shape[0]
    lo, hi = comm.rank * n // comm.size, (comm.rank + 1) * n // comm.size
    return lo, hi


def run_case(comm, shape, n_bodies, phi, tol, layout, repeats, seed=0):
    """Time the periodic product of one suspension.

    Parameters
    ----------
    comm : mpi4py.MPI.Comm
        The communicator of the backend.
    shape : {"sphere42", "cube125"}
        The body model.
    n_bodies : int
        The number of bodies.
    phi : float
        The volume fraction (sets the box side L).
    tol : float
        The Ewald tolerance.
    layout : {"distributed", "replicated"}
        The grid layout.
    repeats : int
        Products timed.
    seed : int
        The seed of the suspension and of the random forces.

    Returns
    -------
    dict
        The case, the set-up and update seconds, ms per product, its split (ms) and the Ewald
        parameters (``PeriodicRPY.describe``).
    """
    x, L = suspension(shape, n_bodies, phi, seed)
    a = load_shape(shape).a
    lo, hi = _local(comm, x)
    f = np.random.default_rng(seed + 1).standard_normal((x.shape[0], 3))[lo:hi]
    t0 = time.perf_counter()
    b = PeriodicRPY(comm, L, [a], tol=tol, grid=layout, n_blobs=x.shape[0])
    t_init = time.perf_counter() - t0
    comm.Barrier()
    t0 = time.perf_counter()
    b.update(x[lo:hi], np.full(hi - lo, a))
    t_upd = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    dt, split = _time_products(comm, b, f, repeats)
    d = b.describe()
    b.destroy()
    return dict(
        shape=shape,
        N=x.shape[0],
        L=L,
        phi=phi,
        tol=tol,
        t_init=t_init,
        t_update=t_upd,
        ms=dt * 1e3,
        split={k: v * 1e3 for k, v in split.items()},
        params=d,
    )


def main(comm=None, argv=()):
    """Print the periodic product table and the scaling in N (``bench mobility``)."""
    comm = MPI.COMM_WORLD if comm is None else comm
    ap = argparse.ArgumentParser(prog="pyrmb bench mobility")
    ap.add_argument("--max-blobs", type=float, default=1e6)
    ap.add_argument("--layout", default="distributed", choices=["distributed", "replicated"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-table", action="store_true")
    args = ap.parse_args(list(argv))
    _log.info(
        f"# periodic RPY mobility product, {comm.size} rank(s), layout {args.layout}, "
        "frame: zero box-averaged velocity (k = 0 dropped)"
    )
    if not args.skip_table:
        _log.info(
            f"{'bodies':>13} {'N':>6} {'phi':>4} {'tol':>6} {'xi':>6} {'M':>4} {'P':>3} "
            f"{'r_c':>6} {'pairs/N':>7} {'ms':>8} {'real':>7} {'spread':>7} {'fft':>7} "
            f"{'scale':>6} {'interp':>7} {'comm':>6} {'upd_ms':>7}"
        )
        for shape in ("sphere42", "cube125"):
            for phi in (0.1, 0.4):
                for tol in (1e-3, 1e-6):
                    r = run_case(comm, shape, 125, phi, tol, args.layout, args.repeats)
                    p, s = r["params"], r["split"]
                    _log.info(
                        f"{'125 ' + shape:>13} {r['N']:>6} {phi:>4} {tol:>6.0e} {p['xi']:>6.3f} "
                        f"{p['M_grid']:>4} {p['P']:>3} {p['r_c']:>6.3f} "
                        f"{p['pairs'] / r['N']:>7.1f} "
                        f"{r['ms']:>8.2f} {s['real']:>7.2f} {s['spread']:>7.2f} {s['fft']:>7.2f} "
                        f"{s['scale']:>6.2f} {s['interp']:>7.2f} {s['comm']:>6.2f} "
                        f"{r['t_update'] * 1e3:>7.1f}"
                    )
    _log.info("# scaling: sphere42 bodies, phi = 0.1, tol = 1e-3")
    _log.info(f"{'N':>9} {'L':>7} {'xi':>6} {'M':>4} {'ms':>10} {'upd_ms':>9}")
    Ns, ts = [], []
    for target in (1e3, 1e4, 1e5, 1e6):
        if target > args.max_blobs:
            break
        nb = max(int(round(target / 42)), 1)
        r = run_case(comm, "sphere42", nb, 0.1, 1e-3, args.layout, args.repeats)
        Ns.append(r["N"])
        ts.append(r["ms"])
        _log.info(
            f"{r['N']:>9} {r['L']:>7.2f} {r['params']['xi']:>6.3f} {r['params']['M_grid']:>4} "
            f"{r['ms']:>10.2f} {r['t_update'] * 1e3:>9.1f}"
        )
    if len(Ns) > 1:
        slope = np.polyfit(np.log(Ns), np.log(ts), 1)[0]
        _log.info(f"# log-log slope of ms per product vs N: {slope:.2f}")
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, op=MPI.MAX)
    _log.info(f"# peak memory (max over ranks): {peak / 1024:.0f} MB")


if __name__ == "__main__":
    import sys

    from pyrmb.log import configure

    configure("bench mobility", MPI.COMM_WORLD.rank)
    main(MPI.COMM_WORLD, sys.argv[1:])
