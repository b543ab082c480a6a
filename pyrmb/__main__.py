"""pyrmb command line.

Usage:
    python -m pyrmb COMMAND [PETSc and -rmb_* options]
    mpirun -n 2 python -m pyrmb COMMAND ...

Commands:
    main        the README's main job: a small periodic sedimentation run (runs/demo.opts) + plots
    run         a sedimentation run (PETSc TS, HDF5 trajectory and checkpoints; -rmb_restart)
    init        write an equilibrium hard-particle initial configuration (text)
    solve       solve the mobility problem of one configuration (-rmb_config FILE) and print U
    tune        one configuration under several solver presets / option sweeps: iterations, times
    sample      static ensembles: U_sed/U0 of equilibrium configurations over phi, seeds, M (CSV)
    twospheres  two spheres settling in free space: U/U0 against r/R (CSV + PNG)
    analyze     observables of runs (no PETSc): python -m pyrmb analyze RUN_DIR... [-o OUT]
    plot        the paper's figures from runs: python -m pyrmb plot RUN_DIR... [-o OUT]
    campaign    many runs (cases x phi x seeds), locally or as a SLURM job array (no PETSc here)
    bench       benchmarks: bench solve | bench mobility | bench step | bench all
    help        this text and the table of -rmb_* options (also: any command with -help)

Options files compose as in PETSc: -options_file runs/x.opts -options_file solvers/y.opts.
"""

import logging
import os
import sys

from pyrmb.log import configure

PETSC_COMMANDS = ("main", "solve", "twospheres", "bench", "help", "run", "init", "tune", "sample")
PLAIN_COMMANDS = ("analyze", "plot", "campaign")


_log = logging.getLogger("pyrmb.__main__")  # __name__ is "__main__" under -m


def main(argv=None):
    """Dispatch ``python -m pyrmb COMMAND ...`` to the command.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv``): program name, command, options.

    Returns
    -------
    int
        The exit status.
    """
    argv = list(sys.argv if argv is None else argv)
    configure(argv[1] if len(argv) >= 2 and not argv[1].startswith("-") else "")
    if len(argv) < 2 or argv[1] in ("-h", "--help", "-help"):
        _log.info(__doc__)
        return 0 if len(argv) >= 2 else 2
    command, rest = argv[1], argv[2:]
    if command == "campaign":  # never through pyrmb.cli.commands: no PETSc/MPI here
        from pyrmb.cli.campaign import cli

        return cli.main(rest)
    if command in PLAIN_COMMANDS:
        from pyrmb.cli.commands import plain

        return plain.main(command, rest)
    if command not in PETSC_COMMANDS:
        _log.error(
            f"pyrmb: unknown command '{command}'; commands: {', '.join(PETSC_COMMANDS + PLAIN_COMMANDS)}"
        )
        return 2
    if command == "help" or "-help" in rest or "-h" in rest:
        return _help(argv[0], rest)
    os.environ.update(thread_counts(os.environ))  # before numba, numpy and its BLAS are loaded
    from pyrmb.option_text import options_file_problem

    problem = options_file_problem(rest, os.environ.get("PETSC_OPTIONS", ""))
    if problem:
        _log.error(f"pyrmb {command}: error: {problem}")
        return 2
    if command == "main":
        # the demo run definition (runs/demo.opts) first: PETSc reads -options_file where it
        # stands, so every option after it on the command line wins
        from pyrmb.solve.presets import run_definition

        rest = ["-options_file", run_definition("demo")] + rest
    import petsc4py

    petsc4py.init([argv[0]] + rest)  # before the first 'from petsc4py import PETSc'
    from pyrmb.cli.app import run_command

    return run_command(command, rest)


def _help(argv0, rest):
    """Print the usage and the -rmb_* option table; PETSc's generic help only with -help petsc.

    Parameters
    ----------
    argv0 : str
        The program name (PETSc's argv[0]).
    rest : list of str
        The options after the command.

    Returns
    -------
    int
        The exit status, 0.
    """
    from pyrmb.options import help_table

    _log.info(__doc__)
    _log.info(help_table())
    _log.info(
        "\nPETSc's own options (-mob_* for the mobility KSP/PC, -dyn_ts_* for the TS): "
        "add 'petsc' (-help petsc) for PETSc's generic help after this text."
    )
    words = rest[rest.index("-help") + 1 :] if "-help" in rest else []
    if words[:1] == ["petsc"]:
        import petsc4py

        petsc4py.init([argv0, "-help"])
        from petsc4py import PETSc  # noqa: F401  (PetscInitialize prints the help)
    return 0


def thread_counts(env):
    """The thread-count variables to add to the environment `env` of a PETSc command.

    - Under mpirun with several ranks the numba kernels get one thread per rank, unless
      NUMBA_NUM_THREADS is set: the ranks already fill the cores (docs/architecture.md#mpi-layout).
    - The BLAS (OpenBLAS: PETSc's vector operations, the per-shape factors) gets the numba
      count whenever that is set, unless OPENBLAS_NUM_THREADS or OMP_NUM_THREADS is. Left to
      itself, OpenBLAS starts a thread per core in every rank, and next to busy cores each short
      vector operation then spins: VecDot and VecAXPY took 50x longer (docs/performance.md).

    Parameters
    ----------
    env : mapping of str to str

    Returns
    -------
    dict of str to str
        The variables to set (none that `env` has).
    """
    out = {}
    size = env.get("OMPI_COMM_WORLD_SIZE") or env.get("PMI_SIZE")
    if size and int(size) > 1 and "NUMBA_NUM_THREADS" not in env:
        out["NUMBA_NUM_THREADS"] = "1"
    numba = env.get("NUMBA_NUM_THREADS", out.get("NUMBA_NUM_THREADS"))
    if numba and "OPENBLAS_NUM_THREADS" not in env and "OMP_NUM_THREADS" not in env:
        out["OPENBLAS_NUM_THREADS"] = numba
    return out


if __name__ == "__main__":
    sys.exit(main())
