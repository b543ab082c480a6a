"""bench mobility: periodic products (pyrmb.mobility.periodic.bench), then full mobility solves.

The second table: 125 spheres / 125 cubes at phi 0.1 and 0.4 (MC states), Ewald tolerance 1e-3
and 1e-6, body-block FGMRES to rtol 1e-6 from a zero guess: iterations and ms per solve.
"""

import logging
import time

from mpi4py import MPI

from pyrmb.dynamics.system import external_loads
from pyrmb.cli.commands.bench_cases import PERIODIC_CASES, periodic_case

_log = logging.getLogger(__name__)

TOLERANCES = (1e-3, 1e-6)


def main(app, extra):
    """Print the periodic product tables, then the full mobility solves.

    Parameters
    ----------
    app : pyrmb.cli.app.App
        The command's application (config, communicator, output).
    extra : sequence of str
        The ``--`` flags of ``pyrmb.mobility.periodic.bench.main``.
    """
    from pyrmb.mobility.periodic import bench

    bench.main(app.comm, extra)
    _log.info("\n# full mobility solves: body-block FGMRES, rtol 1e-6, zero initial guess, MC configurations")
    _log.info(f"  {'bodies':<13s} {'phi':>4s} {'tol':>6s} {'its':>4s} {'ms/solve':>9s} {'ms/product':>10s}")
    for shapes, phi in PERIODIC_CASES:
        for tol in TOLERANCES:
            c, conf, L, problem = periodic_case(app, shapes, phi, tol)
            loads = external_loads(c, conf.n_bodies, None, conf.shapes, conf.species)
            F = problem.layout.local(loads)
            problem.solve(F, zero_guess=True)  # warm-up (numba, FFTW plans)
            app.comm.Barrier()
            t0 = time.perf_counter()
            problem.solve(F, zero_guess=True)
            dt = app.comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            its, products = problem.last["iterations"], problem.last["products"]
            _log.info(
                f"  {shapes:<13s} {phi:4.2f} {tol:6.0e} {its:4d} {1e3 * dt:9.1f} {1e3 * dt / products:10.1f}"
            )
            problem.destroy()
    return 0
