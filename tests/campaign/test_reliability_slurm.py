"""The campaign's SLURM path without a cluster, with fake SLURM commands on PATH.

Paths and limits are checked first; the script's MPI and requeue lines; -rmb_campaign_submit.

The script is run by bash with fake ``srun``/``scontrol``/``sbatch``/``squeue`` that record their
arguments; the real cluster is tests/slurm (``./rmb.sh slurm``).  The script's path and a signal
lead longer than the job: docs/reliability.md#slurm-scripts.
"""

import json
import os
import stat
import subprocess
from pathlib import Path

import pytest

from conftest import child_env
from pyrmb.cli.campaign import cli
from pyrmb.cli.campaign.slurm import REQUEUE_DELAY_SECONDS, time_seconds

BAD_INPUT, INTERRUPTED = 2, 4

CASE = """-rmb_shapes sphere42:8
-rmb_mobility free
-rmb_dt 0.1
-rmb_steps 4
"""

FAKE_SRUN = """#!/bin/bash
# fake srun: lists pmix for --mpi=list; otherwise records SLURM_MPI_TYPE and its arguments
if [ "${1:-}" = "--mpi=list" ]; then printf 'MPI plugin types are...\\n\\tnone\\n\\tpmix\\n'; exit 0; fi
echo "SLURM_MPI_TYPE=${SLURM_MPI_TYPE:-} $*" >> "$FAKE_CALLS"
exit "${FAKE_SRUN_EXIT:-0}"
"""
FAKE_RECORDER = """#!/bin/bash
# fake scontrol, sbatch, squeue: record the arguments, print $FAKE_OUTPUT_<name>, exit $FAKE_EXIT_<name>
name="$(basename "$0")" && out="FAKE_OUTPUT_$name" && status="FAKE_EXIT_$name"
echo "$name $*" >> "$FAKE_CALLS"
printf '%s' "${!out:-}"
exit "${!status:-0}"
"""


def executable(path, text):
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return path


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """A folder of fake SLURM commands first on PATH; returns (bindir, calls file)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    executable(bindir / "srun", FAKE_SRUN)
    for name in ("scontrol", "sbatch", "squeue"):
        executable(bindir / name, FAKE_RECORDER)
    calls = tmp_path / "calls"
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_CALLS", str(calls))
    return bindir, calls


def calls_of(calls):
    return calls.read_text().splitlines() if calls.exists() else []


def campaign_args(tmp_path, *extra):
    case = tmp_path / "tiny.opts"
    case.write_text(CASE)
    return [str(case), "-rmb_campaign_phi", "0.05", "-rmb_campaign_seeds", "1:2", *map(str, extra)]


def one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pyrmb campaign: error: "), err
    return err[0]


# ---------------------------------------------------------------------------------------------
# docs/reliability.md#slurm-scripts: a script path that cannot be made; a signal lead beyond the job


@pytest.mark.parametrize(
    "script, said",
    [
        ("/proc/campaign.sh", "cannot write a file in /proc"),
        ("{tmp}/no/such/campaign.sh", "the folder {tmp}/no/such does not exist"),
        ("{tmp}", "is a folder"),
    ],
)
def test_unwritable_script_path_is_one_line_and_leaves_nothing(tmp_path, capsys, script, said):
    script, said = script.format(tmp=tmp_path), said.format(tmp=tmp_path)
    d = tmp_path / "c"
    rc = cli.main(campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_slurm", script))
    line = one_error_line(capsys)
    assert rc == BAD_INPUT and f"-rmb_campaign_slurm {script}: " in line and said in line, line
    assert not d.exists()  # no campaign.json, no .campaign.lock
    assert not Path(script + ".tmp").exists()


@pytest.mark.parametrize(
    "time_limit, lead",
    [("00:01:00", 300), ("1", 60), ("0:30", 31), ("1-0", 86400), ("00:10:00", 70000)],
)
def test_signal_lead_not_shorter_than_the_time_limit_is_refused(tmp_path, capsys, time_limit, lead):
    d = tmp_path / "c"
    args = campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_slurm", tmp_path / "job.sh")
    rc = cli.main(args + ["-rmb_campaign_time", time_limit, "-rmb_campaign_signal", str(lead)])
    line = one_error_line(capsys)
    assert rc == BAD_INPUT and f"-rmb_campaign_signal {lead}: " in line, line
    if lead < 65536:
        assert f"-rmb_campaign_time {time_limit} is {time_seconds(time_limit)} s" in line, line
    assert not d.exists() and not (tmp_path / "job.sh").exists()


def test_signal_lead_shorter_than_the_time_limit_is_written(tmp_path, capsys):
    script = tmp_path / "job.sh"
    args = campaign_args(tmp_path, "-rmb_output", tmp_path / "c", "-rmb_campaign_slurm", script)
    assert cli.main(args + ["-rmb_campaign_time", "00:01:00", "-rmb_campaign_signal", "59"]) == 0
    assert "#SBATCH --signal=TERM@59" in script.read_text().splitlines()


@pytest.mark.parametrize(
    "text, seconds",
    [
        ("90", 90 * 60),  # minutes
        ("1:30", 90),  # minutes:seconds
        ("1:30:00", 5400),  # hours:minutes:seconds
        ("2-0", 2 * 86400),  # days-hours
        ("2-1:30", 2 * 86400 + 5400),  # days-hours:minutes
        ("2-1:30:15", 2 * 86400 + 5415),  # days-hours:minutes:seconds
        ("0", 0),  # no limit
    ],
)
def test_slurm_time_in_seconds(text, seconds):
    assert time_seconds(text) == seconds


# ---------------------------------------------------------------------------------------------
# the script: MPI through pmix, --open-mode=append, --requeue, and its requeue of an interrupted task


def write_script(tmp_path, *extra):
    script = tmp_path / "job.sh"
    d = tmp_path / "c"
    args = campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_slurm", script, *extra)
    assert cli.main(args) == 0
    text = script.read_text()
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    return script, d, text.splitlines()


def run_script(script, env_extra):
    env = child_env(**env_extra)
    return subprocess.run(["bash", str(script)], capture_output=True, text=True, env=env, timeout=120)


def test_script_starts_mpi_through_pmix_and_appends_its_output(tmp_path, fake_slurm):
    _, calls = fake_slurm
    script, d, lines = write_script(tmp_path)
    for line in ("#SBATCH --open-mode=append", "#SBATCH --requeue", "#SBATCH --array=0-1"):
        assert line in lines, lines
    assert 'export SLURM_MPI_TYPE="${SLURM_MPI_TYPE:-pmix}"' in lines, lines
    calls.unlink(missing_ok=True)  # the --mpi=list of the writing is not recorded; the task's srun is
    task = run_script(script, {"SLURM_ARRAY_JOB_ID": "55", "SLURM_ARRAY_TASK_ID": "1", "SLURM_JOB_ID": "57"})
    assert task.returncode == 0, task.stdout + task.stderr
    (call,) = calls_of(calls)
    assert call.startswith("SLURM_MPI_TYPE=pmix --ntasks=1 --kill-on-bad-exit=1 "), call
    run = json.loads((d / "campaign.json").read_text())["runs"][1]
    assert run["status"] == "done" and run["slurm_task"] == "55_1" and run["slurm_job"] == "57"
    # a type set in the job's environment wins over the script's pmix
    calls.unlink(missing_ok=True)
    task = run_script(script, {"SLURM_ARRAY_TASK_ID": "0", "SLURM_MPI_TYPE": "pmi2"})
    assert task.returncode == 0 and calls_of(calls)[0].startswith("SLURM_MPI_TYPE=pmi2 "), calls_of(calls)


def test_campaign_srun_replaces_srun_and_its_detection(tmp_path, fake_slurm):
    _, calls = fake_slurm
    script, _, lines = write_script(tmp_path, "-rmb_campaign_srun", "srun --mpi=pmi2")
    assert not any("SLURM_MPI_TYPE" in x and x.startswith("export") for x in lines), lines
    calls.unlink(missing_ok=True)
    task = run_script(script, {"SLURM_ARRAY_TASK_ID": "0"})
    assert task.returncode == 0, task.stdout + task.stderr
    (call,) = calls_of(calls)
    assert call.startswith("SLURM_MPI_TYPE= --mpi=pmi2 --ntasks=1 "), call


def test_broken_campaign_srun_is_one_line(tmp_path, capsys):
    d = tmp_path / "c"
    args = campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_slurm", tmp_path / "job.sh")
    assert cli.main(args + ["-rmb_campaign_srun", "srun 'x"]) == BAD_INPUT
    assert "-rmb_campaign_srun srun 'x: " in one_error_line(capsys) and not d.exists()


@pytest.mark.parametrize(
    "srun_exit, in_array, requeued",
    [(INTERRUPTED, True, True), (1, True, False), (INTERRUPTED, False, False)],
)
def test_interrupted_task_requeues_itself(tmp_path, fake_slurm, srun_exit, in_array, requeued):
    """Exit 4 (checkpointed after a signal) inside an array: the task requeues itself, soon."""
    _, calls = fake_slurm
    script, d, _ = write_script(tmp_path)
    calls.unlink(missing_ok=True)
    env = {"SLURM_ARRAY_TASK_ID": "1", "FAKE_SRUN_EXIT": str(srun_exit)}
    env.update({"SLURM_ARRAY_JOB_ID": "55", "SLURM_JOB_ID": "57"} if in_array else {})
    task = run_script(script, env)
    assert task.returncode == srun_exit, task.stdout + task.stderr
    scontrol = [c for c in calls_of(calls) if c.startswith("scontrol")]
    if requeued:
        assert scontrol == [
            "scontrol requeue 55_1",
            f"scontrol update JobId=55_1 StartTime=now+{REQUEUE_DELAY_SECONDS}",
        ]
        assert "55_1 interrupted with its checkpoint; requeued" in task.stdout
    else:
        assert scontrol == []
    run = json.loads((d / "campaign.json").read_text())["runs"][1]
    assert run["status"] == "pending" and run["interrupted"] == (srun_exit == INTERRUPTED)


# ---------------------------------------------------------------------------------------------
# -rmb_campaign_submit


def test_submit_calls_sbatch_and_records_the_job(tmp_path, fake_slurm, capsys, monkeypatch):
    _, calls = fake_slurm
    d = tmp_path / "c"
    monkeypatch.setenv("FAKE_OUTPUT_sbatch", "123;cluster\n")
    assert cli.main(campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_submit")) == 0
    assert "as SLURM job 123" in capsys.readouterr().out
    script = d / "campaign.sh"
    assert f"sbatch --parsable {script}" in calls_of(calls)
    assert "#SBATCH --array=0-1" in script.read_text().splitlines()
    (job,) = json.loads((d / "campaign.json").read_text())["slurm_jobs"]
    assert job["job"] == "123" and job["script"] == str(script)
    # while squeue still lists a task of job 123, a second submission is refused
    monkeypatch.setenv("FAKE_OUTPUT_squeue", "123_1\n")
    before = (d / "campaign.json").read_text()
    assert cli.main(campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_submit")) == BAD_INPUT
    assert "job 123 of this campaign is still queued or running" in one_error_line(capsys)
    assert (d / "campaign.json").read_text() == before
    # once it is gone, the next submission is recorded after the first
    monkeypatch.setenv("FAKE_OUTPUT_squeue", "")
    monkeypatch.setenv("FAKE_OUTPUT_sbatch", "124\n")
    assert cli.main(campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_submit")) == 0
    jobs = json.loads((d / "campaign.json").read_text())["slurm_jobs"]
    assert [j["job"] for j in jobs] == ["123", "124"]


def test_submit_failure_or_no_sbatch_is_one_line(tmp_path, fake_slurm, capsys, monkeypatch):
    bindir, _ = fake_slurm
    d = tmp_path / "c"
    monkeypatch.setenv("FAKE_OUTPUT_sbatch", "sbatch: error: Batch job submission failed: Invalid account\n")
    monkeypatch.setenv("FAKE_EXIT_sbatch", "1")
    assert cli.main(campaign_args(tmp_path, "-rmb_output", d, "-rmb_campaign_submit")) == BAD_INPUT
    line = one_error_line(capsys)
    assert "sbatch" in line and "failed (exit 1): sbatch: error: Batch job submission failed" in line
    (bindir / "sbatch").unlink()
    monkeypatch.setenv("PATH", str(bindir))  # no sbatch anywhere
    d2 = tmp_path / "c2"
    assert cli.main(campaign_args(tmp_path, "-rmb_output", d2, "-rmb_campaign_submit")) == BAD_INPUT
    assert "sbatch is not on PATH" in one_error_line(capsys) and not d2.exists()
