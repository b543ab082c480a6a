"""Subcommands of python -m pyrmb: name -> function(app) -> exit status."""
from . import solve, twospheres, bench

COMMANDS = {
    "solve": solve.main,
    "twospheres": twospheres.main,
    "main": twospheres.main,
    "bench": bench.main,
}
