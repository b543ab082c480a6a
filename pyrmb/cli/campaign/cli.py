"""python -m pyrmb campaign: many ordinary runs, locally or as a SLURM job array.

Usage:
    python -m pyrmb campaign CASE.opts [CASE.opts ...] [options] -rmb_output DIR
        -rmb_campaign_phi 0.1,0.24,0.36  -rmb_campaign_seeds 1:15
        -rmb_campaign_jobs K  -rmb_campaign_ranks P  -rmb_campaign_retries R
        -rmb_campaign_slurm FILE [-rmb_campaign_time 24:00:00 -rmb_campaign_signal 300]
        -rmb_campaign_submit [-rmb_campaign_srun 'srun --mpi=pmix']   (sbatch it, record the job)
    python -m pyrmb campaign -rmb_output DIR -rmb_campaign_status
    python -m pyrmb campaign -rmb_output DIR -rmb_campaign_task N     (one SLURM array task)

Each leading options file is a case (named after the file); run (case, phi, seed) is the run
folder DIR/<case>/phi<phi>_seed<seed>/.  Repeating the command skips finished runs, continues
interrupted ones from their checkpoints and retries failed ones (at most R failures each).
DIR/campaign.json records the expansion and every run's status.  Exit status: 0 all runs done,
1 some runs failed, 2 bad input, 4 stopped by a signal (repeat the command to continue).

This process does not initialise MPI: an mpirun started from an MPI singleton (with its
environment) exits with status 1 and no output (Open MPI 4.1 here).  So ``python -m pyrmb
campaign`` comes here without importing pyrmb.cli.commands, whose modules import petsc4py, and the
runs get the environment of ``os.environ``.
"""

import logging
import os
import shlex
import shutil
from pathlib import Path

from pyrmb.errors import UserError
from pyrmb.log import configure
from pyrmb.options import OPTIONS

PROG = "pyrmb campaign"

_log = logging.getLogger(__name__)


def _usage():
    """The module's usage text and the table of the campaign options.

    Returns
    -------
    str
    """
    rows = [
        f"  -rmb_{o.name:<24s} {o.kind:<5s} default {str(o.default)!r:<24s} {o.help}"
        for o in OPTIONS
        if o.name.startswith("campaign_")
    ]
    return __doc__ + "\nCampaign options:\n" + "\n".join(rows)


def main(argv) -> int:
    """``python -m pyrmb campaign``: this process is rank 0 (no MPI here).

    Parameters
    ----------
    argv : list of str
        The options after ``campaign``.

    Returns
    -------
    int
        The exit status (0 all runs done, 1 runs failed, 2 bad input, 4 stopped by a signal).
    """
    configure("campaign", replace=False)  # python -m pyrmb configured it
    if any(a in ("-help", "-h", "--help") for a in argv):
        _log.info(_usage())
        return 0
    try:
        return _main(list(argv))
    except UserError as e:
        _log.error(f"{PROG}: error: {e}")
        return 2


def _main(argv) -> int:
    from pyrmb.cli.campaign import local, plan, slurm, state

    inv = plan.parse_command_line(argv)
    s = inv.settings
    if "output" not in inv.given:
        raise UserError("give the campaign folder with -rmb_output DIR")
    d = s.output
    if any(c.isspace() for c in str(Path(d).resolve())):
        raise UserError(
            f"-rmb_output {d}: the path {Path(d).resolve()} holds white space, which "
            "a PETSc option value of the runs cannot carry; choose another folder"
        )
    if s.campaign_task >= 0 or s.campaign_status:
        if inv.case_files:
            raise UserError(
                f"{'-rmb_campaign_task' if s.campaign_task >= 0 else '-rmb_campaign_status'}"
                f" reads the runs from {d}/campaign.json; give no options files"
            )
        if s.campaign_task >= 0:
            return slurm.run_task(d, s.campaign_task, srun=s.campaign_srun)
        st = state.load_state(d)
        if st is None:
            raise UserError(f"-rmb_output {d}: no campaign.json there")
        _log.info(state.status_table(st))
        return 0
    state.check_folder(d)  # a folder that cannot be made is refused before anything is written
    if os.environ.get("OMPI_COMM_WORLD_SIZE") or os.environ.get("PMI_SIZE"):
        raise UserError(
            "run the campaign command without mpirun/srun; it starts the runs' "
            "ranks itself (-rmb_campaign_ranks)"
        )
    cores = local.available_cores()
    ranks = s.campaign_ranks
    jobs = s.campaign_jobs or max(1, cores // ranks)
    on_slurm = bool(s.campaign_slurm or s.campaign_submit)
    if jobs * ranks > cores and not s.campaign_oversubscribe and not on_slurm:
        raise UserError(
            f"-rmb_campaign_jobs {jobs} x -rmb_campaign_ranks {ranks} = {jobs * ranks} "
            f"ranks, but this machine has {cores} cores; lower them or add "
            "-rmb_campaign_oversubscribe"
        )
    launcher = shlex.split(s.campaign_launcher)
    if ranks > 1 and not on_slurm and not (launcher and shutil.which(launcher[0])):
        raise UserError(
            f"-rmb_campaign_launcher {s.campaign_launcher}: "
            f"'{(launcher or [''])[0]}' is not a program on PATH"
        )
    if on_slurm:  # every check before anything is written
        slurm.check_time(s.campaign_time, s.campaign_signal)
        slurm.check_srun(s.campaign_srun)
        if s.campaign_slurm:
            slurm.check_script_path(s.campaign_slurm)
        if s.campaign_submit:
            slurm.check_submittable({})
    p = plan.build_plan(inv)
    st = state.open_campaign(d, p, s, argv)
    with state.session_lock(d):
        if s.campaign_submit:
            slurm.check_submittable(st)  # no earlier job of the campaign still queued
        state.save_state(d, st)
        if not on_slurm:
            runner = local.LocalRunner(
                d, st, jobs, ranks, s.campaign_retries, s.campaign_launcher, s.campaign_oversubscribe
            )
            return runner.run()
        path = slurm.write_script(
            s.campaign_slurm or Path(d) / slurm.SCRIPT_NAME,
            d,
            st,
            ranks,
            s.campaign_jobs,
            s.campaign_time,
            s.campaign_signal,
            s.campaign_srun,
        )
    if not s.campaign_submit:
        _log.info(
            f"wrote {path}: {len(st['runs'])} array tasks of {ranks} rank(s); submit with "
            f"'sbatch {path}' (again to continue), follow with 'python -m pyrmb campaign "
            f"-rmb_output {d} -rmb_campaign_status'"
        )
        return 0
    # after the lock: the array's tasks take it (shared) as soon as they start
    job = slurm.submit(path, d)
    _log.info(
        f"submitted {path} as SLURM job {job} ({len(st['runs'])} array tasks of {ranks} rank(s)); "
        f"follow with 'squeue -j {job}' and 'python -m pyrmb campaign -rmb_output {d} "
        "-rmb_campaign_status'"
    )
    return 0
