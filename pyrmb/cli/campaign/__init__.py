"""Campaigns: many ordinary runs (cases x volume fractions x seeds), locally or on SLURM.

Modules: ``plan`` (options files + ``-rmb_campaign_*`` -> the list of runs), ``state``
(``DIR/campaign.json``: the expansion and each run's status, written atomically), ``attempt``
(one launch of one run: restart or fresh start, log, recorded result), ``local`` (K runs at
once on this machine, SIGTERM, progress and ETA), ``slurm`` (the job-array script and the
command of one array task).  Nothing here imports petsc4py or mpi4py: the runs are
subprocesses (argument lists, never a shell).
"""
