"""The rank-aware logger of pyrmb: messages on rank 0, warnings and errors on stderr.

Library modules log through ``logging.getLogger(__name__)`` (a child of the ``pyrmb``
logger); the entry points (``pyrmb.__main__``, ``pyrmb.cli.app.run_command``, the ``campaign``,
``analyze`` and ``plot`` commands) call :func:`configure` once at start-up.

- ``INFO`` (and ``DEBUG``) records go to stdout as the plain message (``%(message)s``): a
  logged line is byte for byte what ``print`` wrote, so the tables, CSV and JSON that the
  commands print stay machine-readable.
- ``WARNING`` records go to stderr as ``pyrmb COMMAND: warning: MESSAGE``.
- ``ERROR`` and ``CRITICAL`` records go to stderr as the plain message (the caller writes the
  whole line, ``pyrmb COMMAND: error: ...``).
- Only rank 0 writes, unless a record carries ``extra=ALL_RANKS`` (an error that only this rank
  knows about, an uncaught exception).  Without MPI (``campaign``, ``analyze``, ``plot``) the
  process is rank 0; under a launcher before MPI is initialised, the rank is the launcher's
  (``OMPI_COMM_WORLD_RANK``, ``PMI_RANK``).

Both handlers write to the ``sys.stdout`` / ``sys.stderr`` of the moment of each record (as
``print`` does), so a redirected stream (pytest's ``capsys``) receives the messages.
"""

import logging
import os
import sys

__all__ = ["ALL_RANKS", "LOGGER_NAME", "PROGRESS", "configure", "launcher_rank"]

#: Name of the package's logger; every module's ``logging.getLogger(__name__)`` is a child.
LOGGER_NAME = "pyrmb"
#: ``extra`` of a record that every rank writes: ``log.error(text, extra=ALL_RANKS)``.
ALL_RANKS = {"all_ranks": True}
#: Environment variables holding the process's rank under mpirun (Open MPI) or srun/hydra (PMI).
RANK_VARIABLES = ("OMPI_COMM_WORLD_RANK", "PMI_RANK")
#: Level of the set-up progress lines (Monte Carlo, backend, first solve), just below INFO: off
#: unless a command lowers the ``pyrmb`` logger to it (``run`` unless -rmb_quiet,
#: pyrmb.memory.before_setup); a line per stage for more than LARGE_BODIES bodies, or a stage
#: slower than SLOW_STAGE_SECONDS (docs/reliability.md#memory-before-set-up).
PROGRESS = logging.INFO - 1
LARGE_BODIES = 1000
SLOW_STAGE_SECONDS = 10.0
logging.addLevelName(PROGRESS, "PROGRESS")


def launcher_rank():
    """The MPI rank of this process as the launcher's environment gives it.

    Returns
    -------
    int
        The rank; 0 outside a launcher.  Valid before MPI is initialised.
    """
    for name in RANK_VARIABLES:
        if os.environ.get(name):
            return int(os.environ[name])
    return 0


class _CurrentStream(logging.StreamHandler):
    """A StreamHandler on ``sys.<name>`` as it is when a record is written."""

    def __init__(self, name):
        self._stream_name = name
        super().__init__()

    @property
    def stream(self):
        return getattr(sys, self._stream_name)

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ sets it; the property decides
        pass


class _RankFilter(logging.Filter):
    """Pass records on rank 0, and records marked with ``ALL_RANKS`` on every rank."""

    def __init__(self, rank):
        super().__init__()
        self.rank = rank

    def filter(self, record):
        return self.rank == 0 or getattr(record, "all_ranks", False)


class _LevelRange(logging.Filter):
    """Pass records with ``low <= levelno < high``."""

    def __init__(self, low, high):
        super().__init__()
        self.low, self.high = low, high

    def filter(self, record):
        return self.low <= record.levelno < self.high


class _Formatter(logging.Formatter):
    """The plain message; warnings prefixed ``pyrmb COMMAND: warning: ``."""

    def __init__(self, command):
        super().__init__("%(message)s")
        self.warning_prefix = f"pyrmb {command}: warning: " if command else "pyrmb: warning: "

    def format(self, record):
        text = super().format(record)
        return self.warning_prefix + text if record.levelno == logging.WARNING else text


def configure(command="", rank=None, replace=True):
    """Set up the ``pyrmb`` logger of this process.

    Parameters
    ----------
    command : str
        The command name shown in warnings (``pyrmb COMMAND: warning: ...``).
    rank : int, optional
        This process's rank in ``MPI.COMM_WORLD``; default :func:`launcher_rank`.
    replace : bool
        Replace an earlier set-up (the entry points); False keeps it, for a command that another
        command runs in its own process (``main`` runs ``analyze`` and ``plot`` on rank 0).

    Returns
    -------
    logging.Logger
        The ``pyrmb`` logger.
    """
    logger = logging.getLogger(LOGGER_NAME)
    ours = [h for h in logger.handlers if getattr(h, "_pyrmb", False)]
    if ours and not replace:
        return logger
    for handler in ours:
        logger.removeHandler(handler)
    ranks = _RankFilter(launcher_rank() if rank is None else rank)
    formatter = _Formatter(command)
    for stream, low, high in (
        ("stdout", logging.NOTSET, logging.WARNING),
        ("stderr", logging.WARNING, logging.CRITICAL + 1),
    ):
        handler = _CurrentStream(stream)
        handler._pyrmb = True
        handler.addFilter(ranks)
        handler.addFilter(_LevelRange(low, high))
        handler.setFormatter(formatter)
        logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    return logger
