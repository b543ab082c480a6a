"""SLURM: a job-array script with one task per run, and the command of one array task.

The script holds no run options (they are in ``DIR/campaign.json``): each array task runs
``python -m pyrmb campaign -rmb_output DIR -rmb_campaign_task $SLURM_ARRAY_TASK_ID``, which
exits at once for a finished run and otherwise starts the run under ``srun`` with P ranks,
from its checkpoint if it has one.  ``--signal=TERM@S`` makes SLURM send SIGTERM to the ranks
S seconds before the time limit: each run checkpoints and exits with status 4, so submitting
the same script again continues the unfinished runs.  A failed run is retried by the next
submission, at most ``-rmb_campaign_retries`` times in all.
"""

from __future__ import annotations

import logging
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from pyrmb.errors import UserError
from pyrmb.campaign import attempt
from pyrmb.campaign.state import load_state, session_lock, update_state

__all__ = ["check_time", "write_script", "run_task", "SLURM_LOG_DIR"]

#: Folder of DIR that receives SLURM's own output of each array task.
SLURM_LOG_DIR = "slurm"

_log = logging.getLogger(__name__)
_TIME = re.compile(r"^(\d+-)?\d{1,3}(:\d{2}){0,2}$")


def check_time(time_limit) -> None:
    """Check a SLURM time limit: minutes, or [days-]hours:minutes:seconds.

    Parameters
    ----------
    time_limit : str

    Raises
    ------
    UserError
        If it is not one.
    """
    if not _TIME.match(time_limit):
        raise UserError(
            f"-rmb_campaign_time {time_limit}: not a SLURM time (minutes, [days-]hours:minutes:seconds)"
        )


def write_script(path, d, state, ranks, jobs, time_limit, signal_seconds) -> Path:
    """Write the job-array script of a campaign, one array task per run.

    Parameters
    ----------
    path : str or os.PathLike
        The script to write (atomically, executable).
    d : str or os.PathLike
        The campaign folder.
    state : dict
        The campaign's state.
    ranks : int
        Ranks per run (``--ntasks``).
    jobs : int
        Array tasks at once (``%jobs``; 0: no limit).
    time_limit : str
        ``--time`` of each task.
    signal_seconds : int
        Seconds before the time limit at which SLURM sends SIGTERM to the ranks.

    Returns
    -------
    pathlib.Path
    """
    check_time(time_limit)
    d = Path(d).resolve()
    n = len(state["runs"])
    (d / SLURM_LOG_DIR).mkdir(exist_ok=True)
    array = f"0-{n - 1}" + (f"%{jobs}" if jobs > 0 else "")
    q = shlex.quote
    task = [sys.executable, "-m", "pyrmb", "campaign", "-rmb_output", str(d), "-rmb_campaign_task"]
    lines = [
        "#!/bin/bash",
        f"# pyrmb campaign {d}: {n} runs, one array task each, {ranks} rank(s) per run.",
        f"#   submit:  sbatch {q(str(path))}   (again after a time limit: continues the unfinished runs)",
        f"#   follow:  squeue --me; python -m pyrmb campaign -rmb_output {q(str(d))} -rmb_campaign_status",
        f"#SBATCH --job-name={q('pyrmb-' + d.name)}",
        f"#SBATCH --array={array}",
        f"#SBATCH --ntasks={ranks}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --signal=TERM@{signal_seconds}",
        f"#SBATCH --output={d / SLURM_LOG_DIR}/%A_%a.out",
        "set -euo pipefail",
        f"cd {q(os.getcwd())}",
        'export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}"',
        " ".join(q(w) for w in task) + ' "${SLURM_ARRAY_TASK_ID:?not inside a SLURM array job}"',
        "",
    ]
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines))
    tmp.chmod(0o755)
    os.replace(tmp, path)
    return path


def run_task(d, index, ranks=None) -> int:
    """Carry out one run of the campaign under ``srun`` (the command of an array task).

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder.
    index : int
        The run's index in campaign.json.
    ranks : int, optional
        Ranks of the run (default: the campaign's).

    Returns
    -------
    int
        0 for a run that is (now) done, 4 if it was interrupted, else the run's own exit status
        (1 for a run with no retries left).
    """
    state = load_state(d)
    if state is None:
        raise UserError(f"-rmb_output {d}: no campaign.json (write the campaign first)")
    n = len(state["runs"])
    if not 0 <= index < n:
        raise UserError(f"-rmb_campaign_task {index}: the campaign in {d} has runs 0-{n - 1}")
    if not shutil.which("srun"):
        raise UserError(
            "-rmb_campaign_task: srun is not on PATH (this is the command of a SLURM "
            "array task; locally, run the campaign without -rmb_campaign_task)"
        )
    settings = state["settings"]
    ranks = ranks or settings["ranks"]
    retries = settings["retries"]
    with session_lock(d, shared=True):
        with update_state(d) as st:
            rec = st["runs"][index]
            if rec["status"] == "done":
                _log.info(f"run {index} {rec['id']}: done; nothing to do")
                return 0
            if not attempt.eligible(rec, retries):
                _log.info(
                    f"run {index} {rec['id']}: failed {len(rec['failures'])} times "
                    f"(-rmb_campaign_retries {retries}); last: {rec['failures'][-1]['message']}"
                )
                return 1
            argv, log, note = attempt.prepare(d, rec)
            if argv is None:
                attempt.record_complete(rec)
                _log.info(f"run {index} {rec['id']}: done ({note})")
                return 0
            cmd = ["srun", f"--ntasks={ranks}", "--kill-on-bad-exit=1"] + argv
            fh = open(Path(d) / log, "w")
            fh.write(
                f"# pyrmb campaign: attempt {rec['attempts'] + 1} of {rec['id']}, {note}, "
                f"SLURM job {os.environ.get('SLURM_JOB_ID', '?')}\n# argv: {cmd}\n"
            )
            fh.flush()
            proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            attempt.record_start(rec, log, proc.pid)
            rec["slurm_job"] = os.environ.get("SLURM_JOB_ID")
        _log.info(f"run {index} {rec['id']}: started ({note}); log {Path(d) / log}")
        stopped = []
        # SLURM signals the ranks itself; a signal to this task only waits for them
        old = {
            s: signal.signal(s, lambda signum, frame: stopped.append(signum))
            for s in (signal.SIGTERM, signal.SIGINT)
        }
        t0 = time.monotonic()
        try:
            rc = proc.wait()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            fh.close()
        with update_state(d) as st:
            rec = st["runs"][index]
            outcome = attempt.record_end(
                rec, rc, bool(stopped), retries, Path(d) / log, time.monotonic() - t0
            )
        _log.info(
            f"run {index} {rec['id']}: {outcome} (exit {rc})"
            + (f": {rec['failures'][-1]['message']}" if outcome in ("retry", "failed") else "")
        )
        return 0 if outcome == "done" else (attempt.EXIT_INTERRUPTED if outcome == "interrupted" else rc)
