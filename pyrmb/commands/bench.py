"""python -m pyrmb bench solve|mobility|all: benchmarks that print figures.

  bench solve      free-space products and solves under every solvers/*.opts preset
  bench step       ms per rk2a step of runs/spheres.opts and runs/cubes.opts at phi 0.1, 0.4
                   (--cases sphere0.1,cube0.4 --steps N --warmup N)
  bench mobility   periodic (spectral Ewald) products: parameters, cost split, scaling in N
                   (extra flags after the word: --max-blobs N --layout distributed|replicated)
"""
import dataclasses
import resource

from ..errors import UserError

#: The periodic benchmark cases (docs/architecture.md#benchmarks): (species, phi).
PERIODIC_CASES = [("sphere42:125", 0.1), ("sphere42:125", 0.4), ("cube125:125", 0.1), ("cube125:125", 0.4)]


def peak_memory_mb():
    """Peak resident memory of this process (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def periodic_case(app, shapes, phi, tol):
    """(config, configuration, L, problem) of a benchmark case: MC state from seed 1, periodic
    backend at Ewald tolerance tol, problem updated to the configuration."""
    from ..initial import initial_configuration
    from ..system import make_problem
    c = dataclasses.replace(app.config, shapes=shapes, phi=phi, L=0.0, config="",
                            mobility="periodic", ewald_tol=tol, seed=1)
    conf, L, _ = initial_configuration(c)
    problem = make_problem(app.comm, c, conf.shapes, conf.species, L)
    lay = problem.layout
    problem.update(lay.local(conf.q), lay.local(conf.theta))
    return c, conf, L, problem


def _solve(app, extra):
    from . import bench_solve
    return bench_solve.main(app)


def _step(app, extra):
    from . import bench_step
    return bench_step.main(app, extra)


def _mobility(app, extra):
    from . import bench_mobility
    return bench_mobility.main(app, extra)


TABLE = {"solve": _solve, "mobility": _mobility, "step": _step}


def main(app):
    """bench WHAT [--flag value ...]: WHAT is the first word after 'bench' (default all); the
    '--' flags after it (with their values) go to the benchmark, PETSc reads the '-' options."""
    args = app.argv
    what = args[0] if args and not args[0].startswith("-") else "all"
    extra = []
    for i, a in enumerate(args):
        if a.startswith("--"):
            extra.append(a)
            if i + 1 < len(args) and not args[i + 1].startswith("-"):
                extra.append(args[i + 1])
    if what == "all":
        for fn in TABLE.values():
            fn(app, [])
        return 0
    if what not in TABLE:
        raise UserError(f"bench {what}: choose one of {', '.join(TABLE)} or all")
    return TABLE[what](app, extra) or 0
