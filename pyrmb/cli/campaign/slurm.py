"""SLURM: a job-array script with one task per run, its submission, and the command of one task.

The script holds no run options (they are in ``DIR/campaign.json``): each array task runs
``python -m pyrmb campaign -rmb_output DIR -rmb_campaign_task $SLURM_ARRAY_TASK_ID``, which
exits at once for a finished run and otherwise starts the run under ``srun`` with P ranks,
from its checkpoint if it has one.

MPI under ``srun``: Debian's Open MPI starts only through PMIx ("OMPI was not built with SLURM's
PMI support" otherwise).  When ``srun --mpi=list`` offers ``pmix`` where the script is written,
the script exports ``SLURM_MPI_TYPE=pmix`` (unless the job's environment sets another type);
``-rmb_campaign_srun 'srun --mpi=pmi2'`` replaces ``srun`` by other words instead.

``--signal=TERM@S`` makes SLURM send SIGTERM to the ranks S seconds before the time limit: each
run checkpoints and exits with status 4, and the task then requeues itself (``scontrol requeue``
of ``${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}``; ``--requeue``, ``--open-mode=append`` so
that SLURM's output file is not truncated), so the run continues without a person.  A run exits
with status 4 only after a step and its checkpoint, so every requeue makes progress.  A failed
run is retried by the next submission, at most ``-rmb_campaign_retries`` times in all.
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
from pyrmb.cli.campaign import attempt
from pyrmb.cli.campaign.state import load_state, now, session_lock, update_state

__all__ = [
    "check_time",
    "time_seconds",
    "check_script_path",
    "check_srun",
    "srun_words",
    "mpi_type_offered",
    "write_script",
    "check_submittable",
    "submit",
    "run_task",
    "SLURM_LOG_DIR",
    "SCRIPT_NAME",
    "REQUEUE_DELAY_SECONDS",
]

#: Folder of DIR that receives SLURM's own output of each array task.
SLURM_LOG_DIR = "slurm"
#: The script that ``-rmb_campaign_submit`` writes into DIR when no ``-rmb_campaign_slurm`` is given.
SCRIPT_NAME = "campaign.sh"
#: Largest ``--signal`` lead that SLURM takes (sbatch: ``sig_time`` in 0..65535), in seconds.
SIGNAL_LEAD_MAX = 65535
#: The MPI plugin of ``srun`` that Open MPI needs.
PMIX = "pmix"
#: Seconds after the requeue at which a requeued task may start again.  SLURM keeps a begin time
#: that is still in the future when the task has ended; one already past it replaces by its
#: credential lifetime + 1 s (121 s by default), so ``StartTime=now`` from inside the task is lost.
REQUEUE_DELAY_SECONDS = 10
#: Seconds that ``srun --mpi=list``, ``sbatch`` and ``squeue`` may take.
SLURM_COMMAND_TIMEOUT = 60

_log = logging.getLogger(__name__)
_TIME = re.compile(r"^(\d+-)?\d{1,3}(:\d{2}){0,2}$")


def time_seconds(time_limit) -> int:
    """A SLURM time limit in seconds.

    Parameters
    ----------
    time_limit : str
        ``minutes``, ``minutes:seconds``, ``hours:minutes:seconds``, ``days-hours``,
        ``days-hours:minutes`` or ``days-hours:minutes:seconds`` (sbatch ``--time``).

    Returns
    -------
    int
        The limit in seconds (0: no limit).

    Raises
    ------
    UserError
        If it is not a SLURM time.
    """
    if not _TIME.match(time_limit):
        raise UserError(
            f"-rmb_campaign_time {time_limit}: not a SLURM time (minutes, [days-]hours:minutes:seconds)"
        )
    days, _, rest = time_limit.rpartition("-")
    fields = [int(x) for x in rest.split(":")]
    if days:  # days-hours[:minutes[:seconds]]
        h, m, s = (fields + [0, 0])[:3]
        return ((int(days) * 24 + h) * 60 + m) * 60 + s
    if len(fields) == 3:
        h, m, s = fields
    else:  # minutes[:seconds]
        h, (m, s) = 0, (fields + [0])[:2]
    return (h * 60 + m) * 60 + s


def check_time(time_limit, signal_seconds=None) -> None:
    """Check a SLURM time limit and, if given, the SIGTERM lead before it.

    Parameters
    ----------
    time_limit : str
        ``-rmb_campaign_time`` (see :func:`time_seconds`).
    signal_seconds : int, optional
        ``-rmb_campaign_signal``: seconds before the limit at which the runs get SIGTERM; it must
        be shorter than the limit (a limit of 0 means none) and at most ``SIGNAL_LEAD_MAX``.

    Raises
    ------
    UserError
        Naming the option(s) and the values.
    """
    limit = time_seconds(time_limit)
    if signal_seconds is None:
        return
    if signal_seconds > SIGNAL_LEAD_MAX:
        raise UserError(
            f"-rmb_campaign_signal {signal_seconds}: SLURM takes a signal lead of at most {SIGNAL_LEAD_MAX} s"
        )
    if limit > 0 and signal_seconds >= limit:
        raise UserError(
            f"-rmb_campaign_signal {signal_seconds}: the signal would come before the job starts: "
            f"-rmb_campaign_time {time_limit} is {limit} s; give a lead shorter than {limit} s "
            "(or a longer time)"
        )


def check_script_path(path) -> None:
    """Check that the job-array script can be written at `path`, before anything else is written.

    A probe creates and removes the temporary file that :func:`write_script` writes first.

    Parameters
    ----------
    path : str or os.PathLike
        ``-rmb_campaign_slurm``.

    Raises
    ------
    UserError
        For a folder, a missing folder, or a place where no file can be made.
    """
    p = Path(path)
    if p.is_dir():
        raise UserError(f"-rmb_campaign_slurm {path}: is a folder; give the file name of the script")
    if not p.parent.is_dir():
        raise UserError(f"-rmb_campaign_slurm {path}: the folder {p.parent} does not exist")
    probe = p.with_name(p.name + ".tmp")
    try:
        probe.open("w").close()
        probe.unlink()
    except OSError as e:
        raise UserError(
            f"-rmb_campaign_slurm {path}: cannot write a file in {p.parent} ({e.strerror}); "
            "give a writable path"
        ) from None


def check_srun(words) -> list:
    """Split ``-rmb_campaign_srun`` into words.

    Parameters
    ----------
    words : str
        The command that starts a run's ranks inside a task (empty: ``srun``).

    Returns
    -------
    list of str

    Raises
    ------
    UserError
        If the quoting is broken.
    """
    try:
        return shlex.split(words)
    except ValueError as e:
        raise UserError(f"-rmb_campaign_srun {words}: {e} (give words, e.g. 'srun --mpi=pmix')") from None


def srun_words(words="") -> list:
    """The launcher of a task's run: ``-rmb_campaign_srun`` split, or ``["srun"]``."""
    return check_srun(words) or ["srun"]


def mpi_type_offered(name=PMIX) -> bool:
    """Whether ``srun --mpi=list`` here lists the MPI plugin `name` (False without srun)."""
    if not shutil.which("srun"):
        return False
    try:
        proc = subprocess.run(
            ["srun", "--mpi=list"],
            capture_output=True,
            text=True,
            timeout=SLURM_COMMAND_TIMEOUT,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return proc.returncode == 0 and name in (proc.stdout + proc.stderr).split()


def _mpi_lines(srun) -> list:
    """The script's lines that choose how ``srun`` starts MPI (see the module docstring)."""
    if srun:
        return [f"# MPI: each run starts as {srun} --ntasks=P ... (-rmb_campaign_srun)"]
    if mpi_type_offered(PMIX):
        return [
            "# MPI: Open MPI starts under srun only through PMIx (srun --mpi=list offered pmix",
            "# where this script was written); a SLURM_MPI_TYPE of the job's environment wins.",
            f'export SLURM_MPI_TYPE="${{SLURM_MPI_TYPE:-{PMIX}}}"',
        ]
    return [
        "# MPI: srun --mpi=list offered no pmix where this script was written, so srun uses the",
        "# cluster's MpiDefault; choose with -rmb_campaign_srun 'srun --mpi=TYPE' or SLURM_MPI_TYPE.",
    ]


def write_script(path, d, state, ranks, jobs, time_limit, signal_seconds, srun="") -> Path:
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
    srun : str, optional
        ``-rmb_campaign_srun``: the words that start a run's ranks (empty: ``srun``, with
        ``SLURM_MPI_TYPE=pmix`` when offered).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    UserError
        If a value is bad or the script cannot be written.
    """
    check_time(time_limit, signal_seconds)
    check_srun(srun)
    d = Path(d).resolve()
    n = len(state["runs"])
    array = f"0-{n - 1}" + (f"%{jobs}" if jobs > 0 else "")
    q = shlex.quote
    task = [sys.executable, "-m", "pyrmb", "campaign", "-rmb_output", str(d)]
    task += ["-rmb_campaign_srun", srun] if srun else []
    task += ["-rmb_campaign_task"]
    job = "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
    lines = [
        "#!/bin/bash",
        f"# pyrmb campaign {d}: {n} runs, one array task each, {ranks} rank(s) per run.",
        f"#   submit:  sbatch {q(str(path))}   (again after a failure: continues the unfinished runs)",
        f"#   follow:  squeue --me; python -m pyrmb campaign -rmb_output {q(str(d))} -rmb_campaign_status",
        "# A run stopped by the signal before the time limit checkpoints (exit 4) and its task",
        "# requeues itself; SLURM_RESTART_COUNT counts the requeues.",
        f"#SBATCH --job-name={q('pyrmb-' + d.name)}",
        f"#SBATCH --array={array}",
        f"#SBATCH --ntasks={ranks}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --signal=TERM@{signal_seconds}",
        f"#SBATCH --output={d / SLURM_LOG_DIR}/%A_%a.out",
        "#SBATCH --open-mode=append",
        "#SBATCH --requeue",
        "set -uo pipefail",
        f"cd {q(os.getcwd())}",
        'export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}"',
        *_mpi_lines(srun),
        " ".join(q(w) for w in task) + ' "${SLURM_ARRAY_TASK_ID:?not inside a SLURM array job}"',
        "rc=$?",
        f'if [ "$rc" -eq {attempt.EXIT_INTERRUPTED} ] && [ -n "${{SLURM_ARRAY_JOB_ID:-}}" ]; then',
        f'    echo "pyrmb campaign: task {job} interrupted with its checkpoint;'
        ' requeued (restarts so far: ${SLURM_RESTART_COUNT:-0})"',
        f'    scontrol requeue "{job}" &&',
        f'        scontrol update JobId="{job}" StartTime=now+{REQUEUE_DELAY_SECONDS}',
        "fi",
        'exit "$rc"',
        "",
    ]
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        (d / SLURM_LOG_DIR).mkdir(exist_ok=True)
        tmp.write_text("\n".join(lines))
        tmp.chmod(0o755)
        os.replace(tmp, path)
    except OSError as e:
        raise UserError(f"-rmb_campaign_slurm {path}: cannot write the script ({e.strerror})") from None
    return path


def check_submittable(state) -> None:
    """Refuse a submission while an earlier job of the campaign is still queued or running.

    Parameters
    ----------
    state : dict
        The campaign's state (``slurm_jobs``: the jobs submitted so far).

    Raises
    ------
    UserError
        If ``sbatch`` is not on PATH, or ``squeue`` lists a job of the campaign.
    """
    if not shutil.which("sbatch"):
        raise UserError("-rmb_campaign_submit: sbatch is not on PATH (submit on a SLURM login node)")
    jobs = [j["job"] for j in state.get("slurm_jobs", []) if isinstance(j, dict) and "job" in j]
    if not jobs or not shutil.which("squeue"):
        return
    try:
        proc = subprocess.run(
            ["squeue", "-h", "-o", "%i", "-j", ",".join(map(str, jobs))],
            capture_output=True,
            text=True,
            timeout=SLURM_COMMAND_TIMEOUT,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.SubprocessError):
        return
    active = proc.stdout.split() if proc.returncode == 0 else []
    if active:
        raise UserError(
            f"-rmb_campaign_submit: job {active[0].split('_')[0]} of this campaign is still queued or "
            "running (squeue); wait for it or scancel it, then submit again"
        )


def submit(script, d) -> str:
    """Submit the job-array script with ``sbatch`` and record the job id in campaign.json.

    Parameters
    ----------
    script : str or os.PathLike
        The script written by :func:`write_script`.
    d : str or os.PathLike
        The campaign folder.

    Returns
    -------
    str
        The job id.

    Raises
    ------
    UserError
        If sbatch fails (its own last error line is quoted).
    """
    try:
        proc = subprocess.run(
            ["sbatch", "--parsable", str(script)],
            capture_output=True,
            text=True,
            timeout=SLURM_COMMAND_TIMEOUT,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.SubprocessError) as e:
        raise UserError(f"-rmb_campaign_submit: sbatch {script}: {e}") from None
    job = proc.stdout.strip().split(";")[0]
    if proc.returncode != 0 or not job.isdigit():
        said = [x for x in (proc.stderr + proc.stdout).splitlines() if x.strip()]
        raise UserError(
            f"-rmb_campaign_submit: sbatch {script} failed (exit {proc.returncode}): "
            f"{said[-1].strip() if said else 'no output'}; the script is written, submit it by hand"
        )
    with update_state(d) as st:
        st.setdefault("slurm_jobs", []).append({"job": job, "script": str(script), "submitted": now()})
    return job


def run_task(d, index, ranks=None, srun="") -> int:
    """Carry out one run of the campaign under ``srun`` (the command of an array task).

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder.
    index : int
        The run's index in campaign.json.
    ranks : int, optional
        Ranks of the run (default: the campaign's).
    srun : str, optional
        ``-rmb_campaign_srun``: the words that start the ranks (default ``srun``).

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
    launcher = srun_words(srun)
    if not shutil.which(launcher[0]):
        raise UserError(
            f"-rmb_campaign_task: {launcher[0]} is not on PATH (this is the command of a SLURM "
            "array task; locally, run the campaign without -rmb_campaign_task)"
        )
    settings = state["settings"]
    ranks = ranks or settings["ranks"]
    retries = settings["retries"]
    env = os.environ
    task_id = (
        f"{env['SLURM_ARRAY_JOB_ID']}_{env.get('SLURM_ARRAY_TASK_ID', index)}"
        if "SLURM_ARRAY_JOB_ID" in env
        else env.get("SLURM_JOB_ID")
    )
    restarts = int(env.get("SLURM_RESTART_COUNT") or 0)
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
            cmd = launcher + [f"--ntasks={ranks}", "--kill-on-bad-exit=1"] + argv
            fh = open(Path(d) / log, "w")
            fh.write(
                f"# pyrmb campaign: attempt {rec['attempts'] + 1} of {rec['id']}, {note}, "
                f"SLURM job {env.get('SLURM_JOB_ID', '?')} (task {task_id}, restart {restarts})\n"
                f"# argv: {cmd}\n"
            )
            fh.flush()
            proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            attempt.record_start(rec, log, proc.pid)
            rec["slurm_job"] = env.get("SLURM_JOB_ID")
            rec["slurm_task"] = task_id
            rec["slurm_restarts"] = restarts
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
