"""Application context of a PETSc command: options, communicator, error handling, factories.

run_command() reads the options once into a frozen Config, checks the PETSc options (type
names, finite reals), and turns UserError/SolverError into one-line messages with a non-zero
exit status.  An error raised on every rank together (option and input checks) ends every rank
cleanly with that status; an error that only some ranks know about aborts the MPI job (never a
hang).  Options that nothing used are warned about once, with a spelling suggestion.  Messages
go through the rank-aware logger of :mod:`pyrmb.log`.
"""

import importlib.util
import logging
import math
import os
import sys
import time
import warnings

from petsc4py import PETSc

from pyrmb.errors import UserError, WriteError, rank0_call
from pyrmb.log import ALL_RANKS, configure
from pyrmb.options import OPTIONS, read_config, suggestion

__all__ = ["App", "run_command"]

_log = logging.getLogger(__name__)

EXIT_USER_ERROR = 2
EXIT_SOLVER_ERROR = 3
#: Seconds a failing rank waits for every other rank to report the same failure before it
#: aborts the job (ranks that check the same input reach the check within milliseconds).
ERROR_AGREEMENT_SECONDS = 5.0
#: Option suffixes PETSc reads as real numbers: checked for being finite numbers up front.
PETSC_REAL_SUFFIXES = (
    "ksp_rtol",
    "ksp_atol",
    "ksp_divtol",
    "ts_dt",
    "ts_max_time",
    "ts_time_step",
    "ts_rtol",
    "ts_atol",
    "ts_adapt_dt_min",
    "ts_adapt_dt_max",
)
#: TSAdapt types (petsc4py has no TSAdapt class to ask).
TS_ADAPT_TYPES = ("none", "basic", "dsp", "cfl", "glee", "history")
#: Options read only at PetscFinalize or by PETSc's start-up: never reported as unused.
READ_AT_EXIT = (
    "options_left",
    "log_view",
    "log_view_memory",
    "log_trace",
    "memory_view",
    "malloc_dump",
    "malloc_debug",
    "objects_dump",
    "options_view",
    "help",
)
#: Names used for spelling suggestions of misspelt PETSc options (under -mob_ and -rmb_).
PETSC_SUFFIXES = (
    "ksp_type",
    "ksp_rtol",
    "ksp_atol",
    "ksp_divtol",
    "ksp_max_it",
    "ksp_gmres_restart",
    "ksp_monitor",
    "ksp_monitor_true_residual",
    "ksp_converged_reason",
    "ksp_view",
    "ksp_norm_type",
    "ksp_pc_side",
    "ksp_initial_guess_nonzero",
    "pc_type",
    "pc_side",
    "pc_fieldsplit_type",
    "pc_fieldsplit_schur_fact_type",
    "pc_fieldsplit_schur_precondition",
    "ts_type",
    "ts_rk_type",
    "ts_adapt_type",
    "ts_dt",
    "ts_max_time",
    "ts_max_steps",
    "ts_monitor",
    "ts_view",
    "ts_exact_final_time",
    "ts_adapt_dt_min",
    "ts_adapt_dt_max",
)


#: The package whose module paths a ``*_python_type`` option may name.
PACKAGE = "pyrmb"
#: Python types that left the package for studies/: (what names them now, where they live).
STUDY_TYPES = {
    "CoarseBodyPC": (
        "coarse_body.CoarseBodyPC",
        "PYTHONPATH=studies/precond, studies/precond/body_coarse.opts",
    ),
}


def _current_module(old):
    """The module path of today's package module of the same file name as module path `old`, or None.

    The layout by concept moved ``pyrmb.X`` into subpackages (``pyrmb.preconditioners`` is
    ``pyrmb.solve.preconditioners``); found by file name, without importing anything.
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the pyrmb package
    stem = old.rpartition(".")[2]
    found = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = [d for d in dirs if not d.startswith((".", "_"))]
        if stem + ".py" in files:
            rel = os.path.relpath(os.path.join(folder, stem), os.path.dirname(root))
            found.append(rel.replace(os.sep, "."))
    return found[0] if len(found) == 1 else None


def python_type_problem(key, value):
    """Why PETSc could not import the Python type `value` of option `key` from pyrmb, or None.

    PETSc imports the class of a ``-*_python_type MODULE.CLASS`` option by its module path.  A path
    into pyrmb that no longer exists (the module paths from before the layout by concept,
    ``pyrmb.preconditioners.BodyBlockPC``, or a class that moved to studies/) is refused with its
    replacement; paths outside pyrmb (a study's ``clusterpc.ClusterPC``) are left to PETSc.

    Parameters
    ----------
    key : str
        The option's name without ``-`` (``mob_pc_python_type``).
    value : str
        ``MODULE.CLASS``.

    Returns
    -------
    str or None
        The one-line message (option, value, replacement), or None if the path is fine.
    """
    module, _, name = value.rpartition(".")
    if module != PACKAGE and not module.startswith(PACKAGE + "."):
        return None
    if name in STUDY_TYPES:
        new, where = STUDY_TYPES[name]
        return f"-{key} {value}: {name} is a study now: use -{key} {new} ({where})"
    try:
        found = importlib.util.find_spec(module) is not None
    except ImportError:
        found = False
    if not found:
        new = _current_module(module)
        if new is None:
            return f"-{key} {value}: there is no module {module} (the preconditioners: pyrmb.solve.preconditioners)"
        return f"-{key} {value}: module {module} is now {new}: use -{key} {new}.{name}"
    if not hasattr(importlib.import_module(module), name):
        return f"-{key} {value}: module {module} has no {name}"
    return None


def _type_names(cls):
    """The type names a petsc4py ``Type`` class lists, sorted."""
    return sorted({v for k, v in vars(cls).items() if not k.startswith("_") and isinstance(v, str)})


def _registered(cls, name):
    """Whether PETSc knows `name` as a type of cls (KSP, PC, TS): a trial object says it."""
    obj = cls().create(comm=PETSc.COMM_SELF)
    try:
        obj.setType(name)
        return True
    except PETSc.Error:
        return False
    finally:
        obj.destroy()


def check_petsc_options(options):
    """Check the KSP/PC/TS type names, the Python types in pyrmb and the real numbers of the PETSc options.

    Every prefix is checked: -mob_, -dyn_ts_, fieldsplit sub-solvers, tune presets.

    Parameters
    ----------
    options : dict
        The PETSc options database (``PETSc.Options().getAll()``).

    Raises
    ------
    UserError
        For an unknown type (with a spelling suggestion) or a real that is not a finite number.
    """
    for key, raw in sorted(options.items()):
        value = "" if raw is None else str(raw)
        kind = None
        if key.endswith("ksp_type"):
            kind, ok, known = "KSP", _registered(PETSc.KSP, value), _type_names(PETSc.KSP.Type)
        elif key.endswith("pc_type"):
            kind, ok, known = "PC", _registered(PETSc.PC, value), _type_names(PETSc.PC.Type)
        elif key.endswith("ts_type"):
            kind, ok, known = "TS", _registered(PETSc.TS, value), _type_names(PETSc.TS.Type)
        elif key.endswith("ts_rk_type"):
            known = _type_names(PETSc.TS.RKType)
            kind, ok = "TS RK", value in known
        elif key.endswith("ts_adapt_type"):
            kind, ok, known = "TSAdapt", value in TS_ADAPT_TYPES, TS_ADAPT_TYPES
        if kind is not None and not ok:
            close = suggestion(value, known).replace(" (did you mean -", " (did you mean ")
            raise UserError(f"-{key} {value}: unknown {kind} type{close}")
        if key.endswith("python_type"):
            problem = python_type_problem(key, value)
            if problem:
                raise UserError(problem)
        if key.endswith(PETSC_REAL_SUFFIXES):
            try:
                finite = math.isfinite(float(value))
            except ValueError:
                raise UserError(f"-{key} {value}: not a number") from None
            if not finite:
                raise UserError(f"-{key} {value}: not a finite number")


class App:
    """What every command gets: the communicator, the frozen options, messages on rank 0.

    Parameters
    ----------
    argv : list of str
        The options after the command.
    command : str
        The command name.

    Attributes
    ----------
    comm : mpi4py.MPI.Comm
        ``PETSc.COMM_WORLD`` as an mpi4py communicator.
    rank, size : int
    config : pyrmb.options.Config
        The ``-rmb_*`` options, read once.
    options : dict
        ``{name: value}`` (None for a flag) of every option the user gave (command line, options
        files, PETSC_OPTIONS), read once at the start: what a command asks about what was given.
    opts : petsc4py.PETSc.Options
        The options database itself (input only: pyrmb leaves nothing of its own in it).

    Raises
    ------
    UserError
        For an unknown or invalid option.
    """

    def __init__(self, argv, command=""):
        self.comm = PETSc.COMM_WORLD.tompi4py()
        self.rank, self.size = self.comm.rank, self.comm.size
        self.command = command
        self.opts = PETSc.Options()
        self.argv = argv
        given = self.opts.getAll()
        self.options = dict(given)
        self.config = read_config(given)
        for key in given:  # what we read counts as used (-options_left)
            if key.startswith("rmb_") and key[4:] in _RMB_NAMES:
                self.opts.hasName(key)
        check_petsc_options(given)
        self.started = time.time()
        self._warned = set()

    def warn(self, text):
        """One warning line on rank 0 (stderr: ``pyrmb COMMAND: warning: TEXT``).

        Parameters
        ----------
        text : str
            The warning, without the prefix.
        """
        _log.warning(text)

    def rank0(self, fn, broadcast=True):
        """Run fn() on rank 0 and broadcast its result.

        Parameters
        ----------
        fn : callable
            Called without arguments on rank 0 only.
        broadcast : bool
            Broadcast the result to every rank (else the other ranks get None).

        Returns
        -------
        object
            fn's result.

        Raises
        ------
        UserError
            On every rank, if fn raised one on rank 0 (a failed write, say): a clean exit 2 everywhere.
        """
        return rank0_call(self.comm, fn, broadcast)

    def warn_unused(self, final=True):
        """Warn once per option that nothing used (PETSc's -options_left list).

        Parameters
        ----------
        final : bool
            False before the end of the command: the *_view options are skipped then (PETSc reads
            them after its solves).
        """
        from pyrmb.solve.given_options import options_left

        left = options_left(("",)) or []
        candidates = (
            ["rmb_" + n for n in _RMB_NAMES]
            + list(READ_AT_EXIT)
            + [p + s for p in ("mob_", "rmb_") for s in PETSC_SUFFIXES]
        )
        for name, value in left:
            if (
                name in self._warned
                or name in READ_AT_EXIT
                or name.startswith("-")  # --flags: argv
                or (not final and "view" in name)
            ):
                continue
            self._warned.add(name)
            shown = f"-{name}" + (f" {value}" if value else "")
            self.warn(f"option {shown} was not used by '{self.command}'{suggestion(name, candidates)}")


_RMB_NAMES = {o.name for o in OPTIONS}


def _agreed(comm, seconds):
    """Whether every rank of comm reaches this point within `seconds` (all failed together)."""
    request = comm.Ibarrier()
    deadline = time.time() + seconds
    while time.time() < deadline:
        if request.Test():
            return True
        time.sleep(0.005)
    return False


def _exit(code):
    """Exit with `code`, without the interpreter's clean-up after a failed HDF5 write.

    HDF5 can crash (SIGSEGV) when it closes a file it failed to write, so MPI is finalised here
    and the process ends at once (PETSc's finalisation would collect the file's handles).
    """
    if not WriteError.hdf5:
        sys.exit(code)
    from mpi4py import MPI

    sys.stdout.flush()
    sys.stderr.flush()
    if not MPI.Is_finalized():
        MPI.Finalize()
    os._exit(code)


def _fail(text, code, error_comm):
    """Report an error once and exit.

    Cleanly on every rank if every rank failed together (rank 0 reports), else this rank reports
    and aborts the MPI job.
    """
    if error_comm is None or error_comm.size == 1 or _agreed(error_comm, ERROR_AGREEMENT_SECONDS):
        _log.error(text)  # rank 0 speaks for all
        _exit(code)
    _log.error(text, extra=ALL_RANKS)  # only this rank knows
    error_comm.Abort(code)


def _hdf5_write_failure(etype, value):
    """Note an HDF5 write failure raised where h5py cannot pass it on.

    Such a failure comes from the destructor of a handle, which flushes its cache; it is noted
    for the writer to report (WriteError.take_pending), not printed.  Cython prints such errors
    through sys.excepthook, then the unraisable hook.
    """
    return issubclass(etype, (RuntimeError, OSError)) and WriteError.note_hdf5(str(value))


def _unraisablehook(info):
    """The unraisable hook: HDF5 write failures are noted, everything else reported as usual."""
    if not _hdf5_write_failure(info.exc_type, info.exc_value):
        sys.__unraisablehook__(info)


def _excepthook(etype, value, tb):
    """The exception hook: an uncaught exception on any rank is logged and aborts the MPI job."""
    import traceback
    from mpi4py import MPI

    if (tb is None or tb.tb_next is None) and _hdf5_write_failure(etype, value):
        return  # a destructor's echo (Cython prints it this way)
    text = "".join(traceback.format_exception(etype, value, tb))
    _log.critical(
        f"[rank {MPI.COMM_WORLD.rank}] uncaught exception, aborting the MPI job:\n{text}", extra=ALL_RANKS
    )
    if MPI.COMM_WORLD.size > 1:
        MPI.COMM_WORLD.Abort(1)


def _one_line_warnings():
    """Show Python warnings as warnings of the logger (``pyrmb CMD: warning: ...``) on rank 0.

    No source line is shown.
    """

    def show(message, category, filename, lineno, file=None, line=None):
        _log.warning(str(message))

    warnings.showwarning = show


def run_command(command, argv):
    """Run a PETSc command: options, the command, errors as one line and an exit status.

    Parameters
    ----------
    command : str
        A name of ``pyrmb.cli.commands.COMMANDS`` (``help`` and ``-help`` are answered by
        ``pyrmb.__main__`` before PETSc starts).
    argv : list of str
        The options after the command.

    Returns
    -------
    int
        The exit status (on errors the process exits here: 2 user error, 3 solver error).
    """
    from pyrmb.solve.saddle import SolverError

    sys.excepthook = _excepthook
    sys.unraisablehook = _unraisablehook
    error_comm = PETSc.COMM_WORLD.tompi4py().Dup()  # only the error agreement uses it
    configure(command, error_comm.rank)
    _one_line_warnings()
    try:
        app = App(argv, command)
        from pyrmb.cli import commands

        status = commands.COMMANDS[command](app) or 0
        if command != "tune":  # tune lists the options left itself
            app.warn_unused()
        return status
    except UserError as exc:
        _fail(f"pyrmb {command}: error: {exc}", EXIT_USER_ERROR, error_comm)
    except SolverError as exc:
        _fail(f"pyrmb {command}: solver error: {exc}", EXIT_SOLVER_ERROR, error_comm)
    except PETSc.Error as exc:
        _fail(
            f"pyrmb {command}: error: PETSc error {exc.ierr} (the lines above say where)",
            EXIT_USER_ERROR,
            error_comm,
        )
