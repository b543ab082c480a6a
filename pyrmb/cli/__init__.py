"""The command line ``python -m pyrmb``: a thin layer that reads options into library calls.

``app`` (the PETSc application context: options, communicator, one-line errors),
``commands`` (the subcommands) and ``campaign`` (many runs, locally or on SLURM).
"""
