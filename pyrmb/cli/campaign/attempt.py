"""One attempt of one campaign run: its argument list, restart or fresh start, the result.

A run folder with a loadable checkpoint continues with ``-rmb_restart``.  Files of an attempt
that died before its first checkpoint are renamed ``<name>.partial<k>`` (never deleted) and the
run starts afresh.  A checkpoint that already reaches the end of the run makes it done without
a launch (a campaign process killed between the end of a run and its record).
"""

from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path

from pyrmb import io as rmbio
from pyrmb.errors import UserError
from pyrmb.cli.campaign.state import now, this_host

__all__ = [
    "EXIT_INTERRUPTED",
    "run_argv",
    "prepare",
    "record_complete",
    "record_start",
    "record_end",
    "read_progress",
    "checkpoint_step",
    "failure_message",
    "eligible",
]

#: Exit status of an interrupted run (pyrmb.cli.commands.run.EXIT_INTERRUPTED; not imported, since
#: that module imports petsc4py).
EXIT_INTERRUPTED = 4
#: Relative slack when comparing a checkpoint's time with the end time.
END_TIME_RTOL = 1e-9
#: Bytes read from the end of a log for the newest progress line.
LOG_TAIL_BYTES = 8192
_STEP = re.compile(r"^step\s+(\d+)\b.*?([0-9.]+)\s*ms/step", re.M)


def eligible(rec, retries) -> bool:
    """Whether a run is to be launched: not done and with at most ``retries`` failures so far."""
    return rec["status"] != "done" and len(rec["failures"]) <= retries


def run_argv(d, rec) -> list:
    """The ``python -m pyrmb run`` argument list of a run: its options, phi, seed and folder.

    No restart flag (see :func:`prepare`).
    """
    argv = [sys.executable, "-m", "pyrmb", "run"]
    for name, value in rec["options"]:
        argv.append("-" + name)
        if value is not None:
            argv.append(value)
    return argv + [
        "-rmb_phi",
        repr(float(rec["phi"])),
        "-rmb_seed",
        str(rec["seed"]),
        "-rmb_output",
        str((Path(d) / rec["folder"]).resolve()),
    ]


def _checkpoint(folder):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return rmbio.load_checkpoint(folder)
    except UserError:
        return None


def checkpoint_step(folder) -> int | None:
    """The step of the loadable checkpoint in a run folder (what a restart continues from).

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder.

    Returns
    -------
    int or None
        None if the folder has no loadable checkpoint (the next attempt starts afresh).
    """
    ck = _checkpoint(Path(folder))
    return None if ck is None else int(ck["step"])


def _reaches_end(folder: Path, ck, rec) -> bool:
    if rec["t_end"] > 0:
        try:
            t_s = float(rmbio.read_trajectory(folder / rmbio.TRAJECTORY_NAME).attrs["t_s"])
        except (UserError, KeyError, OSError):
            return False
        return ck["time"] >= rec["t_end"] * t_s * (1 - END_TIME_RTOL)
    return ck["step"] >= rec["steps_total"]


def prepare(d, rec) -> tuple:
    """The next attempt of a run: fresh, from its checkpoint, or none.

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder.
    rec : dict
        The run's record.

    Returns
    -------
    argv : list of str or None
        None when the folder's checkpoint shows the run finished.
    log : str or None
        The attempt's log path relative to d.
    note : str
        What the attempt does, in words.
    """
    folder = Path(d) / rec["folder"]
    folder.mkdir(parents=True, exist_ok=True)
    attempt = rec["attempts"] + 1
    argv = run_argv(d, rec)
    ck = _checkpoint(folder)
    if ck is not None:
        if _reaches_end(folder, ck, rec):
            return None, None, f"its checkpoint is at the end (step {ck['step']})"
        argv.append("-rmb_restart")
        note = f"restart from step {ck['step']}"
    else:
        moved = rmbio.run_files(folder)  # every file a run writes, as the run guard sees them
        if moved:
            rmbio.set_aside(folder, moved, k=attempt)
        note = "fresh start" + (
            f" (no loadable checkpoint; {', '.join(moved)} renamed *.partial{attempt})" if moved else ""
        )
    return argv, f"{rec['folder']}/run.{attempt}.log", note


def record_complete(rec) -> None:
    """Mark a run done without a launch: its checkpoint reaches its end (see :func:`prepare`)."""
    rec.update(status="done", interrupted=False, step=rec["steps_total"], pid=None)


def record_start(rec, log, pid) -> None:
    """Mark a run running: attempt count, log, process id, host and start time."""
    rec.update(
        status="running",
        attempts=rec["attempts"] + 1,
        log=log,
        pid=pid,
        host=this_host(),
        started=now(),
        interrupted=False,
    )


def record_end(rec, rc, stopped: bool, retries: int, log_file, wall: float, folder=None) -> str:
    """Store the result of an attempt in the run's record.

    Parameters
    ----------
    rec : dict
        The run's record.
    rc : int
        The exit status.
    stopped : bool
        The campaign signalled the run (any exit status then means interrupted).
    retries : int
        Failures allowed before the run counts as failed.
    log_file : str or os.PathLike
        The attempt's log (progress and error lines).
    wall : float
        Wall time of the attempt, in seconds.
    folder : str or os.PathLike, optional
        The run folder (default: the folder of `log_file`).  An interrupted run's ``step``
        becomes that of its checkpoint (0 without one: the next attempt starts afresh), not
        that of its last progress line.

    Returns
    -------
    str
        'done', 'interrupted', 'retry' or 'failed'.
    """
    rec["exit_status"] = rc
    rec["pid"] = None
    rec["ended"] = now()
    rec["wall_seconds"] = float(rec.get("wall_seconds") or 0.0) + wall
    step, sps = read_progress(log_file)
    if step is not None:
        rec["step"] = step
        rec["s_per_step"] = sps
    if rc == 0:
        record_complete(rec)
        return "done"
    if stopped or rc == EXIT_INTERRUPTED:
        ck_step = checkpoint_step(Path(log_file).parent if folder is None else folder)
        rec.update(status="pending", interrupted=True, step=ck_step or 0)
        return "interrupted"
    rec["failures"].append(
        {
            "attempt": rec["attempts"],
            "exit_status": rc,
            "log": rec["log"],
            "time": now(),
            "message": failure_message(log_file),
        }
    )
    rec["interrupted"] = False
    rec["status"] = "pending" if len(rec["failures"]) <= retries else "failed"
    return "retry" if rec["status"] == "pending" else "failed"


def _tail(log_file) -> str:
    """The last ``LOG_TAIL_BYTES`` of a log file as text ('' if unreadable)."""
    try:
        with open(log_file, "rb") as fh:
            fh.seek(0, 2)
            fh.seek(max(0, fh.tell() - LOG_TAIL_BYTES))
            return fh.read().decode("utf-8", "replace")
    except OSError:
        return ""


def read_progress(log_file) -> tuple:
    """Step and seconds per step of the newest progress line of a run's log.

    Parameters
    ----------
    log_file : str or os.PathLike

    Returns
    -------
    tuple
        (step, seconds per step) from ``step N ... X ms/step``, or (None, None).
    """
    m = list(_STEP.finditer(_tail(log_file)))
    if not m:
        return None, None
    return int(m[-1].group(1)), float(m[-1].group(2)) / 1e3


def failure_message(log_file) -> str:
    """The run's own error line (``pyrmb run: error: ...``), else the last line of its log."""
    lines = [x.strip() for x in _tail(log_file).splitlines() if x.strip()]
    for x in reversed(lines):
        if "error" in x.lower():
            return x
    return lines[-1] if lines else "(empty log)"
