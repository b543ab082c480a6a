"""bench mobility: periodic products (pyrmb.periodic.bench), then full mobility solves.

The second table: 125 spheres / 125 cubes at phi 0.1 and 0.4 (MC states), Ewald tolerance 1e-3
and 1e-6, body-block FGMRES to rtol 1e-6 from a zero guess: iterations and ms per solve.
"""
import dataclasses
import time

import numpy as np

from ..initial import initial_configuration
from ..layout import BodyLayout
from ..system import external_loads, make_problem

CASES = [("sphere42:125", 0.1), ("sphere42:125", 0.4), ("cube125:125", 0.1), ("cube125:125", 0.4)]
TOLERANCES = (1e-3, 1e-6)


def main(app, extra):
    from ..periodic import bench
    bench.main(app.comm, extra)
    app.say("\n# full mobility solves: body-block FGMRES, rtol 1e-6, zero initial guess, MC configurations")
    app.say(f"  {'bodies':<13s} {'phi':>4s} {'tol':>6s} {'its':>4s} {'ms/solve':>9s} {'ms/product':>10s}")
    for shapes, phi in CASES:
        for tol in TOLERANCES:
            c = dataclasses.replace(app.config, shapes=shapes, phi=phi, L=0.0, config="",
                                    mobility="periodic", ewald_tol=tol, seed=1)
            conf, L, _ = initial_configuration(c)
            lay = BodyLayout(app.comm, conf.shapes, conf.species)
            problem = make_problem(app.comm, c, conf.shapes, conf.species, L)
            problem.update(lay.local(conf.q), lay.local(conf.theta))
            F = lay.local(external_loads(c, conf.n_bodies))
            problem.solve(F, zero_guess=True)             # warm-up (numba, FFTW plans)
            app.comm.Barrier()
            t0 = time.perf_counter()
            problem.solve(F, zero_guess=True)
            dt = app.comm.allreduce(time.perf_counter() - t0, op=_max())
            its, products = problem.last["iterations"], problem.last["products"]
            app.say(f"  {shapes:<13s} {phi:4.2f} {tol:6.0e} {its:4d} {1e3 * dt:9.1f} {1e3 * dt / products:10.1f}")
            problem.destroy()
    return 0


def _max():
    from mpi4py import MPI
    return MPI.MAX
