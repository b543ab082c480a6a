"""python -m pyrmb bench solve|mobility|step|all: benchmarks that print figures."""
from ..errors import UserError


def main(app):
    from . import bench_solve
    which = [a for a in app.argv if not a.startswith("-")]
    what = which[0] if which else "all"
    table = {"solve": bench_solve.main}
    if what == "all":
        for fn in table.values():
            fn(app)
        return 0
    if what not in table:
        raise UserError(f"bench {what}: choose one of {', '.join(table)} or all")
    return table[what](app)
