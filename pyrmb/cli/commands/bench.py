"""python -m pyrmb bench solve|mobility|all: benchmarks that print figures.

bench solve      free-space products and solves under every solvers/*.opts preset
bench step       ms per rk2a step of runs/spheres.opts and runs/cubes.opts at phi 0.1, 0.4
                 (--cases sphere0.1,cube0.4 --steps N --warmup N)
bench mobility   periodic (spectral Ewald) products: parameters, cost split, scaling in N
                 (extra flags after the word: --max-blobs N --layout distributed|replicated)
"""

from pyrmb.errors import UserError


def _solve(app, extra):
    from pyrmb.cli.commands import bench_solve

    return bench_solve.main(app)


def _step(app, extra):
    from pyrmb.cli.commands import bench_step

    return bench_step.main(app, extra)


def _mobility(app, extra):
    from pyrmb.cli.commands import bench_mobility

    return bench_mobility.main(app, extra)


TABLE = {"solve": _solve, "mobility": _mobility, "step": _step}


def main(app):
    """Run the benchmark named by the first word after 'bench'.

    bench WHAT [--flag value ...]: WHAT is the first word after 'bench' (default all); the
    '--' flags after it (with their values) go to the benchmark, PETSc reads the '-' options.
    """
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
