"""python -m pyrmb bench solve|mobility|all: benchmarks that print figures.

  bench solve      free-space products and solves under every solvers/*.opts preset
  bench step       seconds per rk2a step (update, forces, solve, I/O) of periodic sedimentation
  bench mobility   periodic (spectral Ewald) products: parameters, cost split, scaling in N
                   (extra flags after the word: --max-blobs N --layout distributed|replicated)
"""
from ..errors import UserError


def _solve(app, extra):
    from . import bench_solve
    return bench_solve.main(app)


def _step(app, extra):
    from . import bench_step
    return bench_step.main(app)


def _mobility(app, extra):
    from . import bench_mobility
    return bench_mobility.main(app, extra)


TABLE = {"solve": _solve, "mobility": _mobility, "step": _step}


def main(app):
    words = [a for a in app.argv if not a.startswith("-")]
    what = words[0] if words else "all"
    extra = app.argv[app.argv.index(what) + 1:] if what in app.argv else []
    extra = [a for a in extra if a.startswith("--") or (extra and not a.startswith("-"))]
    if what == "all":
        for fn in TABLE.values():
            fn(app, [])
        return 0
    if what not in TABLE:
        raise UserError(f"bench {what}: choose one of {', '.join(TABLE)} or all")
    return TABLE[what](app, extra) or 0
