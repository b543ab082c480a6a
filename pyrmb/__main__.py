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
import os
import sys

PETSC_COMMANDS = ("main", "solve", "twospheres", "bench", "help", "run", "init", "tune", "sample")
PLAIN_COMMANDS = ("analyze", "plot", "campaign")


def main(argv=None):
    argv = list(sys.argv if argv is None else argv)
    if len(argv) < 2 or argv[1] in ("-h", "--help", "-help"):
        print(__doc__)
        return 0 if len(argv) >= 2 else 2
    command, rest = argv[1], argv[2:]
    if command == "campaign":            # never through pyrmb.commands: no PETSc/MPI here
        from .campaign import cli
        return cli.main(rest)
    if command in PLAIN_COMMANDS:
        from .commands import plain
        return plain.main(command, rest)
    if command not in PETSC_COMMANDS:
        print(f"pyrmb: unknown command '{command}'; commands: {', '.join(PETSC_COMMANDS + PLAIN_COMMANDS)}",
              file=sys.stderr)
        return 2
    if command == "help" or "-help" in rest or "-h" in rest:
        return _help(argv[0], rest)
    from .options import options_file_problem
    problem = options_file_problem(rest, os.environ.get("PETSC_OPTIONS", ""))
    if problem:
        if _rank() == 0:
            print(f"pyrmb {command}: error: {problem}", file=sys.stderr)
        return 2
    _one_numba_thread_per_rank()
    import petsc4py
    petsc4py.init([argv[0]] + rest)   # before the first 'from petsc4py import PETSc'
    from .app import run_command
    return run_command(command, rest, __doc__)


def _rank():
    """This process's MPI rank from the launcher's environment (before MPI is initialised)."""
    return int(os.environ.get("OMPI_COMM_WORLD_RANK") or os.environ.get("PMI_RANK") or 0)


def _help(argv0, rest):
    """Our usage and -rmb_* option table first; PETSc's generic help only with -help petsc."""
    from .options import help_table
    if _rank() == 0:
        print(__doc__)
        print(help_table())
        print("\nPETSc's own options (-mob_* for the mobility KSP/PC, -rmb_ts_* for the TS): "
              "add 'petsc' (-help petsc) for PETSc's generic help after this text.", flush=True)
    words = rest[rest.index("-help") + 1:] if "-help" in rest else []
    if words[:1] == ["petsc"]:
        import petsc4py
        petsc4py.init([argv0, "-help"])
        from petsc4py import PETSc  # noqa: F401  (PetscInitialize prints the help)
    return 0


def _one_numba_thread_per_rank():
    """Under mpirun with several ranks, numba kernels use one thread per rank
    (docs/architecture.md#mpi-layout: the ranks already fill the cores), unless NUMBA_NUM_THREADS is
    set.  Must run before numba is imported."""
    size = os.environ.get("OMPI_COMM_WORLD_SIZE") or os.environ.get("PMI_SIZE")
    if size and int(size) > 1 and "NUMBA_NUM_THREADS" not in os.environ:
        os.environ["NUMBA_NUM_THREADS"] = "1"


if __name__ == "__main__":
    sys.exit(main())
