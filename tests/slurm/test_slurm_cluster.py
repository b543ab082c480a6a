"""The campaign on a real SLURM cluster: ``./rmb.sh slurm`` starts one (docs/campaigns.md).

One campaign of three identical cases (8 sphere42 bodies in free space, 40 steps, 2 ranks per
run through ``srun``) is submitted as a job array by ``campaign -rmb_campaign_submit``:
- ``ref`` runs undisturbed;
- ``sig`` is sent SIGTERM before its time limit (``scancel --signal=TERM``, which reaches the
  job steps as ``--signal=TERM@S`` does): it checkpoints, exits 4, and its task requeues itself;
- ``kill`` is killed hard after a periodic checkpoint, then requeued by hand.  SIGKILL goes to
  its srun step (``scancel --signal=KILL JOB.0``): SLURM takes ``scancel --signal=KILL JOB`` for a
  cancel, which sends SIGTERM first (and the run checkpoints cleanly).
Every task must finish, the two disturbed runs bit-identical to ``ref``; ``analyze`` reads the
result.  Without a reachable cluster (SLURM_CONF, slurmctld) every test is skipped, saying so.
"""

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import ROOT

pytestmark = pytest.mark.slurm

CASES = ("ref", "sig", "kill")  # array tasks 0, 1, 2 (one phi, one seed)
STEPS, CHECKPOINT_EVERY = 40, 4
CASE = f"""# 8 spheres in free space, {STEPS} steps on 2 ranks: about 20 s per run under srun
-rmb_shapes sphere42:8
-rmb_mobility free
-rmb_dt 0.1
-rmb_steps {STEPS}
-rmb_mc_sweeps 10
-rmb_checkpoint_every {CHECKPOINT_EVERY}
-rmb_progress_every 1
"""
#: The step id of a task's run: each attempt's only srun.
RUN_STEP = 0
#: The step whose progress line triggers SIGTERM to `sig` and SIGKILL to `kill` (after the
#: periodic checkpoint at step 8).
SIGNAL_AT_STEP, KILL_AT_STEP = 6, 10
#: Seconds the whole campaign may take (three runs one after the other, one requeue delay).
CAMPAIGN_SECONDS = 900
POLL_SECONDS = 0.2
SLURM_COMMANDS = ("sbatch", "squeue", "scontrol", "scancel", "srun", "sinfo")


def _unreachable() -> str | None:
    """Why no cluster can be used, or None."""
    conf = os.environ.get("SLURM_CONF")
    if not conf:
        return "SLURM_CONF is not set: these tests need a SLURM cluster; run them with ./rmb.sh slurm"
    missing = [c for c in SLURM_COMMANDS if not shutil.which(c)]
    if missing:
        return f"{', '.join(missing)} not on PATH (SLURM_CONF={conf}); run them with ./rmb.sh slurm"
    try:
        ping = subprocess.run(["scontrol", "ping"], capture_output=True, text=True, timeout=30)
    except subprocess.TimeoutExpired:
        return f"scontrol ping timed out (SLURM_CONF={conf})"
    if ping.returncode != 0 or "UP" not in ping.stdout:
        return f"slurmctld of SLURM_CONF={conf} does not answer: {(ping.stdout + ping.stderr).strip()}"
    return None


def slurm(*args, check=True):
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=60)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, args))}: exit {proc.returncode}: {proc.stderr}")
    return proc.stdout


def state(d):
    return json.loads((Path(d) / "campaign.json").read_text())


def log_text(d, case, attempt):
    path = Path(d) / case / "phi0.05_seed1" / f"run.{attempt}.log"
    return path.read_text() if path.exists() else ""


def reached(d, case, attempt, step):
    return re.search(rf"^step\s+{step}\b", log_text(d, case, attempt), re.M) is not None


def active(job):
    return slurm("squeue", "-h", "-o", "%i %T", "-j", job, check=False).split("\n")


class Campaign:
    """The submitted campaign and the story of its disturbances."""

    def __init__(self, d, job, first_submission, second_submission):
        self.d, self.job = d, job
        self.first, self.second = first_submission, second_submission

    def task(self, case):
        return f"{self.job}_{CASES.index(case)}"

    def wait(self, what, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(POLL_SECONDS)
        raise AssertionError(
            f"timed out after {timeout} s waiting for {what}\nsqueue:\n{slurm('squeue', check=False)}\n"
            + "\n".join(
                f"--- {case} attempt {a}:\n{log_text(self.d, case, a)[-2000:]}"
                for case in CASES
                for a in (1, 2)
            )
        )

    def requeue_now(self, case):
        """Requeue a finished task and let it start at once (not after SLURM's ~121 s)."""
        task = self.task(case)
        slurm("scontrol", "requeue", task)
        self.wait(f"{task} pending", lambda: "PENDING" in " ".join(active(task)), 60)
        slurm("scontrol", "update", f"JobId={task}", "StartTime=now")


@pytest.fixture(scope="module")
def cluster():
    reason = _unreachable()
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope="module")
def campaign(cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("slurm_campaign")
    for case in CASES:
        (tmp / f"{case}.opts").write_text(CASE)
    d = tmp / "c"
    cmd = [sys.executable, "-m", "pyrmb", "campaign", *(str(tmp / f"{c}.opts") for c in CASES)]
    cmd += ["-rmb_campaign_phi", "0.05", "-rmb_campaign_seeds", "1", "-rmb_campaign_ranks", "2"]
    cmd += ["-rmb_campaign_time", "00:10:00", "-rmb_campaign_signal", "60"]
    cmd += ["-rmb_output", str(d), "-rmb_campaign_submit"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert first.returncode == 0, first.stdout + first.stderr
    (job,) = [j["job"] for j in state(d)["slurm_jobs"]]
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    c = Campaign(d, job, first, second)
    # sig: SIGTERM to its job steps (the ranks) while it steps
    c.wait("sig to step 6", lambda: reached(d, "sig", 1, SIGNAL_AT_STEP), CAMPAIGN_SECONDS)
    slurm("scancel", "--signal=TERM", c.task("sig"))
    # kill: SIGKILL after its checkpoint at step 8, then a requeue by hand
    c.wait("kill to step 10", lambda: reached(d, "kill", 1, KILL_AT_STEP), CAMPAIGN_SECONDS)
    slurm("scancel", "--signal=KILL", f"{c.task('kill')}.{RUN_STEP}")
    c.wait("kill's task to end", lambda: active(c.task("kill")) == [""], 120)
    c.requeue_now("kill")
    c.wait(
        "every run done and the array gone",
        lambda: active(job) == [""] and all(r["status"] == "done" for r in state(d)["runs"]),
        CAMPAIGN_SECONDS,
    )
    return c


def frames(c, case):
    with h5py.File(c.d / case / "phi0.05_seed1" / "trajectory.h5", "r") as f:
        return {k: f["frames"][k][()] for k in f["frames"]}, dict(f.attrs)


def run_of(c, case):
    return state(c.d)["runs"][CASES.index(case)]


def test_submitted_array_every_task_finishes(campaign):
    c = campaign
    assert f"as SLURM job {c.job}" in c.first.stdout, c.first.stdout
    st = state(c.d)
    assert [r["status"] for r in st["runs"]] == ["done"] * 3
    assert [r["slurm_task"] for r in st["runs"]] == [c.task(case) for case in CASES]
    ref = run_of(c, "ref")
    assert ref["attempts"] == 1 and ref["failures"] == [] and ref["step"] == STEPS
    f, _ = frames(c, "ref")
    assert f["step"].tolist() == list(range(STEPS + 1))
    # a second submission while the array was queued or running was refused, nothing submitted
    assert c.second.returncode == 2 and f"job {c.job} of this campaign is still queued" in c.second.stderr
    assert len(st["slurm_jobs"]) == 1


def test_signalled_task_checkpoints_requeues_itself_and_continues_bit_identically(campaign):
    c = campaign
    r = run_of(c, "sig")
    first = log_text(c.d, "sig", 1)
    assert "interrupted by signal 15" in first and "checkpoint written" in first, first[-1000:]
    m = re.search(r"restart from step (\d+)", log_text(c.d, "sig", 2))
    assert m and SIGNAL_AT_STEP <= int(m.group(1)) < STEPS, log_text(c.d, "sig", 2)[:500]
    assert r["attempts"] == 2 and r["failures"] == [] and r["slurm_restarts"] == 1
    # SLURM's output of the task, appended over the requeue (--open-mode=append)
    out = (c.d / "slurm" / f"{c.task('sig')}.out").read_text()
    assert "interrupted with its checkpoint; requeued" in out and out.count(": started (") == 2, out
    ref, _ = frames(c, "ref")
    sig, _ = frames(c, "sig")
    assert sig.keys() == ref.keys()
    for k in ref:
        assert np.array_equal(sig[k], ref[k]), k


def test_hard_killed_task_reruns_from_its_checkpoint(campaign):
    c = campaign
    r = run_of(c, "kill")
    killed = log_text(c.d, "kill", 1)
    assert "interrupted by signal" not in killed and "# done" not in killed, killed[-1000:]
    (failure,) = r["failures"]  # the killed attempt counts as a failure, retried from its checkpoint
    assert failure["attempt"] == 1 and failure["exit_status"] not in (0, 4), failure
    m = re.search(r"restart from step (\d+)", log_text(c.d, "kill", 2))
    assert m, log_text(c.d, "kill", 2)[:500]
    step = int(m.group(1))  # a periodic checkpoint, not one written at a clean stop
    assert 0 < step < STEPS and step % CHECKPOINT_EVERY == 0, step
    assert r["attempts"] == 2 and r["slurm_restarts"] == 1 and r["status"] == "done"
    ref, _ = frames(c, "ref")
    killed, _ = frames(c, "kill")
    for k in ref:
        assert np.array_equal(killed[k], ref[k]), k


def test_two_rank_runs_through_srun(campaign):
    c = campaign
    for case in CASES:
        _, attrs = frames(c, case)
        assert attrs["n_ranks"] == 2, case
        head = log_text(c.d, case, 1).splitlines()[1]
        assert head.startswith("# argv: ['srun', '--ntasks=2'"), head
    assert 'export SLURM_MPI_TYPE="${SLURM_MPI_TYPE:-pmix}"' in (c.d / "campaign.sh").read_text()


def test_analyze_over_the_result(campaign):
    c = campaign
    out = c.d / "analysis"
    proc = subprocess.run(
        [sys.executable, "-m", "pyrmb", "analyze", str(c.d), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 done, 0 failed" in proc.stdout, proc.stdout
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(CASES)
    assert {row["case"].split(":")[0] for row in rows} == set(CASES)
    # three bit-identical runs: one set of statistics (U_sed, sigma, Gamma, N_Uz, the transient)
    statistics = {tuple((k, v) for k, v in row.items() if k not in ("case", "family")) for row in rows}
    assert len(statistics) == 1, rows
