"""The local campaign runner: K runs at once, each on P ranks, as subprocesses.

A run on one rank is ``python -m pyrmb run ...``; on P > 1 ranks it is the launcher
(``-rmb_campaign_launcher``, default ``mpirun --bind-to none``) with ``-n P``.  Each is started
from an argument list in its own session, its output going to ``<run folder>/run.<attempt>.log``.

SIGTERM or SIGINT to the campaign: every running run is sent SIGTERM (the rank processes, as a
batch system does; Open MPI's mpirun does not pass it on), each finishes its step, checkpoints
and exits with status 4; the campaign records them as pending and exits with status 4.  A
second signal kills the runs at once (they continue from their last checkpoint next time).
"""

from __future__ import annotations

import logging
import os
import shlex
import signal
import subprocess
import time
from pathlib import Path

from pyrmb.errors import UserError
from pyrmb.cli.campaign import attempt
from pyrmb.cli.campaign.state import counts, save_state, this_host

__all__ = ["LocalRunner", "available_cores", "EXIT_RUNS_FAILED"]

#: Exit status of a campaign that ended with runs that failed more often than allowed.
EXIT_RUNS_FAILED = 1
#: Seconds between polls of the running subprocesses.
POLL_SECONDS = 0.2
#: Seconds between reads of the running runs' logs (step counts for the ETA).
LOG_POLL_SECONDS = 5.0

_log = logging.getLogger(__name__)


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def children(pid: int) -> list:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(entry))
    return out


def _check_not_alive(d, rec):
    """Refuse to restart a run recorded as running whose process is still alive here.

    A record of a dead process is stale and passes.

    Raises
    ------
    UserError
        If the process (an orphan of a killed campaign process) still runs the run's folder.
    """
    pid = rec.get("pid")
    if not pid or rec.get("host") != this_host():
        return
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            cmd = fh.read().decode("utf-8", "replace")
    except OSError:
        return
    if str((Path(d) / rec["folder"]).resolve()) in cmd:
        raise UserError(
            f"run {rec['id']} is still running as process {pid} (left by an earlier "
            "campaign process); wait for it or stop it first"
        )


def _stamp() -> str:
    """The wall-clock time as HH:MM:SS, for the progress lines."""
    return time.strftime("%H:%M:%S")


def _duration(s: float) -> str:
    """A duration in seconds as text in s, min or h."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class LocalRunner:
    """Run the eligible runs of a campaign as subprocesses, K at once on P ranks each.

    Progress lines go to the ``pyrmb.cli.campaign.local`` logger.

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder.
    state : dict
        The campaign's state (updated and saved as the runs progress).
    jobs : int
        Runs at once (K).
    ranks : int
        Ranks per run (P).
    retries : int
        Failures allowed per run.
    launcher : str
        The MPI launcher command line (``-n P`` is appended).
    oversubscribe : bool
        Pass ``--oversubscribe`` to the launcher.
    """

    def __init__(self, d, state, jobs, ranks, retries, launcher, oversubscribe):
        self.d, self.state = Path(d), state
        self.jobs, self.ranks, self.retries = jobs, ranks, retries
        self.launcher = shlex.split(launcher)
        self.oversubscribe = oversubscribe
        self.running = {}  # index -> (Popen, log file handle, t0)
        self.stop_signal = None
        self.killed = False
        self.signalled = self.kill_sent = False
        self.last_log_poll = 0.0

    # -------------------------------------------------------------- launching
    def _env(self):
        env = dict(os.environ)
        if self.ranks == 1 and "NUMBA_NUM_THREADS" not in env:
            env["NUMBA_NUM_THREADS"] = str(max(1, available_cores() // self.jobs))
        return env

    def _command(self, argv):
        if self.ranks == 1:
            return argv
        return (
            self.launcher
            + ["-n", str(self.ranks)]
            + (["--oversubscribe"] if self.oversubscribe else [])
            + argv
        )

    def _start(self, i):
        rec = self.state["runs"][i]
        argv, log, note = attempt.prepare(self.d, rec)
        if argv is None:
            attempt.record_complete(rec)
            save_state(self.d, self.state)
            _log.info(f"[{_stamp()}] done   {rec['id']}: {note}")
            return
        cmd = self._command(argv)
        fh = open(self.d / log, "w")
        fh.write(f"# pyrmb campaign: attempt {rec['attempts'] + 1} of {rec['id']}, {note}\n# argv: {cmd}\n")
        fh.flush()
        proc = subprocess.Popen(
            cmd,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=self._env(),
            start_new_session=True,
        )
        attempt.record_start(rec, log, proc.pid)
        self.running[i] = (proc, fh, time.monotonic())
        save_state(self.d, self.state)
        _log.info(
            f"[{_stamp()}] start  {rec['id']} (attempt {rec['attempts']}, {self.ranks} "
            f"rank(s), {note}); log {self.d / log}"
        )

    def _finish(self, i, rc):
        proc, fh, t0 = self.running.pop(i)
        fh.close()
        rec = self.state["runs"][i]
        wall = time.monotonic() - t0
        folder = self.d / rec["folder"]
        outcome = attempt.record_end(
            rec, rc, self.stop_signal is not None, self.retries, self.d / rec["log"], wall, folder
        )
        save_state(self.d, self.state)
        log = self.d / rec["log"]
        if outcome == "done":
            _log.info(f"[{_stamp()}] done   {rec['id']} in {_duration(wall)} | {self._progress()}")
        elif outcome == "interrupted":
            step = attempt.checkpoint_step(folder)  # what the next attempt continues from
            _log.info(
                f"[{_stamp()}] stopped {rec['id']} (exit {rc}); "
                + (
                    f"its checkpoint is at step {step}: it continues from there next time"
                    if step is not None
                    else "it has no checkpoint yet: it starts afresh next time"
                )
            )
        else:
            f = rec["failures"][-1]
            more = (
                f"retry {len(rec['failures'])} of {self.retries}"
                if outcome == "retry"
                else f"no retries left (-rmb_campaign_retries {self.retries})"
            )
            _log.info(
                f"[{_stamp()}] FAILED {rec['id']} exit {rc} (attempt {rec['attempts']}; "
                f"{more}): {f['message']} | log {log} | {self._progress()}"
            )
        return outcome

    # -------------------------------------------------------------- signals
    def _handler(self, signum, frame):
        """Signal handler: only sets flags; the main loop signals the runs (no I/O inside a handler)."""
        if self.stop_signal is None:
            self.stop_signal = signum
        else:
            self.killed = True

    def _deliver(self):
        if self.stop_signal is not None and not self.signalled:
            self.signalled = True
            _log.info(
                f"[{_stamp()}] signal {self.stop_signal}: stopping {len(self.running)} "
                "run(s), each checkpoints; a second signal kills them"
            )
            self._signal_runs(signal.SIGTERM)
        if self.killed and not self.kill_sent:
            self.kill_sent = True
            _log.info(f"[{_stamp()}] second signal: killing {len(self.running)} run(s)")
            self._signal_runs(signal.SIGKILL)

    def _signal_runs(self, signum):
        for proc, _, _ in self.running.values():
            pids = [proc.pid] if self.ranks == 1 else (children(proc.pid) or [proc.pid])
            if signum == signal.SIGKILL and proc.pid not in pids:
                pids.append(proc.pid)
            for pid in pids:
                try:
                    os.kill(pid, signum)
                except ProcessLookupError:
                    pass

    # -------------------------------------------------------------- progress
    def _poll_logs(self):
        for i in self.running:
            rec = self.state["runs"][i]
            step, sps = attempt.read_progress(self.d / rec["log"])
            if step is not None:
                rec["step"], rec["s_per_step"] = step, sps

    def eta_seconds(self):
        """Estimated seconds until the campaign ends.

        Remaining steps of the unfinished runs times the measured seconds per step (of the same case,
        else of any case), shared over the concurrent jobs.

        Returns
        -------
        float or None
            None before any measurement.
        """
        runs = self.state["runs"]
        by_case, every = {}, []
        for r in runs:
            # a finished run: its wall time over all attempts per step (start-up included);
            # otherwise the step time of the run's own progress lines
            sps = (
                r["wall_seconds"] / r["steps_total"]
                if r["status"] == "done" and r["wall_seconds"] and r["steps_total"]
                else r.get("s_per_step")
            )
            if sps:
                by_case.setdefault(r["case"], []).append(sps)
                every.append(sps)
        if not every:
            return None
        left = [r for r in runs if attempt.eligible(r, self.retries)]
        total = 0.0
        for r in left:
            sps = by_case.get(r["case"], every)
            total += max(r["steps_total"] - r.get("step", 0), 0) * sum(sps) / len(sps)
        return total / max(1, min(self.jobs, len(left)))

    def _progress(self):
        c = counts(self.state)
        eta = self.eta_seconds()
        return (
            f"{c['done']}/{len(self.state['runs'])} done, {c['running']} running, "
            f"{c['pending']} pending, {c['failed']} failed | ETA "
            + ("unknown (no step time measured yet)" if eta is None else _duration(eta))
        )

    # -------------------------------------------------------------- main loop
    def run(self) -> int:
        """Run the campaign until every eligible run ended, or a signal stopped it.

        Returns
        -------
        int
            The exit status: 0 all done, 1 runs failed, 4 stopped (or runs still pending).
        """
        runs = self.state["runs"]
        for r in runs:  # a 'running' record of a dead process, or a
            if r["status"] == "running":  # failed run given more retries
                _check_not_alive(self.d, r)
                step = attempt.checkpoint_step(self.d / r["folder"])  # what it continues from
                r.update(status="pending", interrupted=True, pid=None, step=step or 0)
            if r["status"] == "failed" and attempt.eligible(r, self.retries):
                r["status"] = "pending"
        save_state(self.d, self.state)
        queue = [i for i, r in enumerate(runs) if attempt.eligible(r, self.retries)]
        c = counts(self.state)
        _log.info(
            f"[{_stamp()}] campaign {self.d}: {len(runs)} runs, {c['done']} done, "
            f"{len(queue)} to run, {c['failed']} failed; {self.jobs} at once on "
            f"{self.ranks} rank(s) each"
        )
        old = {s: signal.signal(s, self._handler) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            while (queue and self.stop_signal is None) or self.running:
                while queue and self.stop_signal is None and len(self.running) < self.jobs:
                    self._start(queue.pop(0))
                time.sleep(POLL_SECONDS)
                self._deliver()
                for i in list(self.running):
                    rc = self.running[i][0].poll()
                    if rc is not None and self._finish(i, rc) == "retry":
                        queue.append(i)
                if time.monotonic() - self.last_log_poll > LOG_POLL_SECONDS:
                    self._poll_logs()
                    self.last_log_poll = time.monotonic()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        c = counts(self.state)
        if self.stop_signal is not None:
            _log.info(
                f"[{_stamp()}] campaign stopped by signal {self.stop_signal}: {c['done']} "
                f"done, {c['pending']} pending, {c['failed']} failed; repeat the same "
                "command to continue"
            )
            return attempt.EXIT_INTERRUPTED
        _log.info(
            f"[{_stamp()}] campaign {self.d}: {c['done']} of {len(runs)} runs done, {c['failed']} failed"
        )
        if c["failed"]:
            return EXIT_RUNS_FAILED
        return attempt.EXIT_INTERRUPTED if c["pending"] else 0
