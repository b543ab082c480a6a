"""Subcommands of python -m pyrmb: name -> function(app) -> exit status."""

from pyrmb.cli.commands import bench, init, mainjob, run, sample, solve, tune, twospheres

COMMANDS = {
    "main": mainjob.main,
    "run": run.main,
    "init": init.main,
    "solve": solve.main,
    "twospheres": twospheres.main,
    "bench": bench.main,
    "tune": tune.main,
    "sample": sample.main,
}
