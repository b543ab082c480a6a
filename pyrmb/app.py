"""Application context of a PETSc command: options, communicator, error handling, factories.

run_command() reads the options once into a frozen Config, installs an excepthook that aborts
the whole MPI job on an uncaught exception (never a hang), and turns UserError/SolverError into
one-line messages with a non-zero exit status on every rank.
"""
import sys
import time

import numpy as np
from petsc4py import PETSc

from .errors import UserError
from .options import help_table, read_config

__all__ = ["App", "run_command"]

EXIT_USER_ERROR = 2
EXIT_SOLVER_ERROR = 3
#: Seconds a non-root rank waits before reporting its own error, so that an error raised on all
#: ranks is printed once (rank 0 aborts the job first).
ERROR_GRACE_SECONDS = 1.0


class App:
    """What every command gets: comm (mpi4py), config (frozen options), say() on rank 0."""

    def __init__(self, argv):
        self.comm = PETSc.COMM_WORLD.tompi4py()
        self.rank, self.size = self.comm.rank, self.comm.size
        self.opts = PETSc.Options()
        self.argv = argv
        self.config = read_config(self.opts.getAll())
        self.started = time.time()

    def say(self, *args, **kw):
        if self.rank == 0:
            print(*args, **kw, flush=True)

    def options_string(self):
        return " ".join(f"-{k} {v}" if v else f"-{k}" for k, v in sorted(self.opts.getAll().items()))


def _abort(exc_text, code):
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    if comm.rank != 0:
        time.sleep(ERROR_GRACE_SECONDS)
    print(exc_text, file=sys.stderr, flush=True)
    if comm.size > 1:
        comm.Abort(code)
    sys.exit(code)


def _excepthook(etype, value, tb):
    import traceback
    from mpi4py import MPI
    text = "".join(traceback.format_exception(etype, value, tb))
    print(f"[rank {MPI.COMM_WORLD.rank}] uncaught exception, aborting the MPI job:\n{text}",
          file=sys.stderr, flush=True)
    if MPI.COMM_WORLD.size > 1:
        MPI.COMM_WORLD.Abort(1)


def run_command(command, argv, usage):
    from .saddle import SolverError
    sys.excepthook = _excepthook
    try:
        if "-help" in argv or "-h" in argv or command == "help":
            if PETSc.COMM_WORLD.rank == 0:
                print(usage)
                print(help_table())
            return 0
        app = App(argv)
        from . import commands
        return commands.COMMANDS[command](app) or 0
    except UserError as exc:
        _abort(f"pyrmb {command}: error: {exc}", EXIT_USER_ERROR)
    except SolverError as exc:
        _abort(f"pyrmb {command}: solver error: {exc}", EXIT_SOLVER_ERROR)
