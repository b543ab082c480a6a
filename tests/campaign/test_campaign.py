"""python -m pyrmb campaign: expansion, campaign.json, skip/resume/retry, SIGTERM, bad input, SLURM.

The runs are real but tiny: 3 sphere42 bodies in free space, a few rk2a steps on one rank.  A
fake MPI launcher (and a fake srun) stand in for mpirun (and SLURM) where only the campaign's
own logic is tested.
"""

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import ROOT, child_env
from pyrmb.cli.campaign import cli
from pyrmb.cli.campaign.plan import parse_seeds

TINY = """# tiny free-space case: 3 spheres, 6 steps
-rmb_shapes sphere42:3
-rmb_mobility free
-rmb_dt 0.1
-rmb_steps 6
-rmb_mc_sweeps 10
-rmb_checkpoint_every 2
-rmb_progress_every 2
"""
#: Exit statuses of the campaign command (pyrmb.cli.campaign.cli docstring).
DONE, FAILED, BAD_INPUT, INTERRUPTED = 0, 1, 2, 4


def case_file(folder, name="tiny", text=TINY, **override):
    body = text + "".join(f"-rmb_{k} {v}\n" for k, v in override.items())
    path = Path(folder) / f"{name}.opts"
    path.write_text(body)
    return str(path)


def campaign(args, env=None, timeout=240):
    env = child_env(**(env or {}))
    return subprocess.run(
        [sys.executable, "-m", "pyrmb", "campaign", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )


def state(d):
    return json.loads((Path(d) / "campaign.json").read_text())


def steps_of(folder):
    with h5py.File(Path(folder) / "trajectory.h5", "r") as f:
        return f["frames"]["step"][()], f["frames"]["q"][0], dict(f.attrs)


def executable(path, text):
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return path


# ---------------------------------------------------------------------------------------------
# a finished campaign: 1 case x 2 phi x 2 seeds, two runs at once


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("done")
    args = [
        case_file(tmp),
        "-rmb_campaign_phi",
        "0.05,0.1",
        "-rmb_campaign_seeds",
        "1:2",
        "-rmb_campaign_jobs",
        "2",
        "-rmb_output",
        tmp / "c",
    ]
    return tmp / "c", args, campaign(args)


def test_expansion_into_run_folders(done):
    d, _, proc = done
    assert proc.returncode == DONE, proc.stdout + proc.stderr
    st = state(d)
    ids = [r["id"] for r in st["runs"]]
    # seed-major order, every (phi, seed) once
    assert ids == ["tiny/phi0.05_seed1", "tiny/phi0.1_seed1", "tiny/phi0.05_seed2", "tiny/phi0.1_seed2"]
    first = {}
    for r in st["runs"]:
        assert r["status"] == "done" and r["exit_status"] == 0 and r["attempts"] == 1
        assert (d / r["log"]).is_file() and r["failures"] == []
        steps, q0, attrs = steps_of(d / r["folder"])
        assert steps.tolist() == list(range(7))  # an ordinary, complete run
        assert attrs["seed"] == r["seed"]
        assert attrs["phi"] == pytest.approx(r["phi"], rel=1e-12)
        assert f"-rmb_phi {r['phi']!r}" in attrs["options"]
        first.setdefault(r["phi"], []).append(q0)
    for qs in first.values():  # seeds give other initial states
        assert not np.allclose(qs[0], qs[1])
    out = proc.stdout
    assert out.count(" start  ") == 4 and out.count(" done   ") == 4 and "ETA" in out


def test_reinvocation_skips_done_runs(done):
    d, args, _ = done
    before = state(d)
    mtimes = sorted(p.stat().st_mtime_ns for p in d.rglob("trajectory.h5"))
    proc = campaign(args)
    assert proc.returncode == DONE, proc.stdout + proc.stderr
    assert " start " not in proc.stdout and "4 done, 0 to run" in proc.stdout
    assert sorted(p.stat().st_mtime_ns for p in d.rglob("trajectory.h5")) == mtimes
    assert [r["attempts"] for r in state(d)["runs"]] == [r["attempts"] for r in before["runs"]]
    status = campaign(["-rmb_output", d, "-rmb_campaign_status"])
    assert status.returncode == 0 and "4 done" in status.stdout


def test_stale_records_finished_checkpoint_and_partial_files(done, tmp_path):
    """A campaign process killed hard recovers its runs.

    A campaign process killed hard: a run recorded as running whose checkpoint is at the end
    is done without a launch; a run folder without a loadable checkpoint keeps its files
    (renamed *.partial<k>) and the run starts afresh.
    """
    src, args, _ = done
    d = tmp_path / "c"
    shutil.copytree(src, d)
    st = state(d)
    a, b = st["runs"][0], st["runs"][1]
    a.update(status="running", pid=None)
    b.update(status="pending")
    for name in ("checkpoint.h5", "checkpoint.prev.h5"):
        (d / b["folder"] / name).unlink()
    (d / "campaign.json").write_text(json.dumps(st))
    args = [str(x) for x in args]
    args[args.index(str(src))] = str(d)
    proc = campaign(args)
    assert proc.returncode == DONE, proc.stdout + proc.stderr
    assert f"done   {a['id']}: its checkpoint is at the end (step 6)" in proc.stdout
    after = state(d)["runs"]
    assert after[0]["status"] == "done" and after[0]["attempts"] == 1
    assert after[1]["status"] == "done" and after[1]["attempts"] == 2
    assert (d / b["folder"] / "trajectory.h5.partial2").is_file()
    assert steps_of(d / b["folder"])[0].tolist() == list(range(7))
    assert proc.stdout.count(" start  ") == 1


# ---------------------------------------------------------------------------------------------
# SIGTERM of the campaign: every run checkpoints; the next invocation continues them


def start_and_interrupt(args, logs):
    """Start the campaign, SIGTERM it once every log shows a time step; (stdout, stderr, rc)."""
    # child_env: not the C environment of this (MPI-initialised) process
    proc = subprocess.Popen(
        [sys.executable, "-m", "pyrmb", "campaign", *map(str, args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=child_env(),
    )
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if all(p.exists() and "\nstep " in p.read_text() for p in logs):
            break
        time.sleep(0.1)
    assert proc.poll() is None, "the runs ended before they could be interrupted"
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=180)
    return out, err, proc.returncode


#: Steps of the interrupted runs: long enough that a tiny free-space run is still stepping when
#: the signal arrives on a quiet machine (30 steps could finish first).
LONG_STEPS = 400


def test_sigterm_stops_runs_and_next_invocation_continues(tmp_path):
    case = case_file(tmp_path, "long", steps=LONG_STEPS, checkpoint_every=1000, progress_every=2)
    d = tmp_path / "c"
    args = [
        case,
        "-rmb_campaign_phi",
        "0.05",
        "-rmb_campaign_seeds",
        "1,2",
        "-rmb_campaign_jobs",
        "2",
        "-rmb_output",
        d,
    ]
    out, err, rc = start_and_interrupt(args, [d / "long" / f"phi0.05_seed{s}" / "run.1.log" for s in (1, 2)])
    assert rc == INTERRUPTED, out + err
    st = state(d)
    for r in st["runs"]:
        assert r["status"] == "pending" and r["interrupted"] and r["exit_status"] == 4, r
        assert (d / r["folder"] / "checkpoint.h5").is_file()  # written on the signal
        assert 0 < steps_of(d / r["folder"])[0][-1] < LONG_STEPS
    again = campaign(args)
    assert again.returncode == DONE, again.stdout + again.stderr
    for r in state(d)["runs"]:
        assert r["status"] == "done" and r["attempts"] == 2 and r["failures"] == []
        assert "restart from" in (d / r["folder"] / "run.2.log").read_text()
        steps = steps_of(d / r["folder"])[0]
        assert steps.tolist() == list(range(LONG_STEPS + 1))  # continued, no gap, no repeat


@pytest.mark.slow
def test_sigterm_reaches_the_ranks_of_an_mpirun_run(tmp_path):
    """Two ranks under the real mpirun: the campaign signals the rank processes."""
    case = case_file(tmp_path, "long", steps=LONG_STEPS, checkpoint_every=1000, progress_every=2)
    d = tmp_path / "c"
    args = [
        case,
        "-rmb_campaign_phi",
        "0.05",
        "-rmb_campaign_seeds",
        "1,2",
        "-rmb_campaign_jobs",
        "1",
        "-rmb_campaign_ranks",
        "2",
        "-rmb_campaign_oversubscribe",
        "-rmb_output",
        d,
    ]
    out, err, rc = start_and_interrupt(args, [d / "long" / "phi0.05_seed1" / "run.1.log"])
    assert rc == INTERRUPTED, out + err
    first, second = state(d)["runs"]
    assert first["status"] == "pending" and first["interrupted"] and first["exit_status"] == 4
    assert (d / first["folder"] / "checkpoint.h5").is_file()
    assert second["status"] == "pending" and second["attempts"] == 0  # never started
    again = campaign(args, timeout=600)
    assert again.returncode == DONE, again.stdout + again.stderr
    for r in state(d)["runs"]:
        assert r["status"] == "done"
        assert steps_of(d / r["folder"])[0].tolist() == list(range(LONG_STEPS + 1))


# ---------------------------------------------------------------------------------------------
# failures: retried with a log each, bounded over invocations; runs never pass through a shell

FAKE_MPIRUN = """#!/bin/bash
# fake MPI launcher: '-n P [--oversubscribe] CMD...'; fails the first $FAKE_FAILS calls, then
# runs CMD on one rank
shift 2
[ "$1" = "--oversubscribe" ] && shift
n=$(cat "$FAKE_COUNT" 2>/dev/null || echo 0)
echo $((n + 1)) > "$FAKE_COUNT"
if [ "$n" -lt "$FAKE_FAILS" ]; then
    echo "fake launcher: error: simulated failure $((n + 1))"
    exit 7
fi
exec "$@"
"""


def fake_launcher_args(tmp_path, d, retries):
    launcher = executable(tmp_path / "fake_mpirun", FAKE_MPIRUN)
    return [
        case_file(tmp_path),
        "-rmb_campaign_phi",
        "0.05",
        "-rmb_campaign_seeds",
        "1",
        "-rmb_campaign_ranks",
        "2",
        "-rmb_campaign_jobs",
        "1",
        "-rmb_campaign_oversubscribe",
        "-rmb_campaign_launcher",
        str(launcher),
        "-rmb_campaign_retries",
        str(retries),
        "-rmb_output",
        d,
    ]


def test_failed_run_is_retried_with_its_log(tmp_path):
    d = tmp_path / "a;$(touch${IFS}PWNED)'x|y"  # a shell would run the touch
    count = tmp_path / "count"
    proc = campaign(fake_launcher_args(tmp_path, d, 2), env={"FAKE_COUNT": str(count), "FAKE_FAILS": "1"})
    assert proc.returncode == DONE, proc.stdout + proc.stderr
    assert count.read_text().strip() == "2"
    (r,) = state(d)["runs"]
    assert r["status"] == "done" and r["attempts"] == 2 and r["exit_status"] == 0
    (f,) = r["failures"]
    assert f["attempt"] == 1 and f["exit_status"] == 7 and "simulated failure 1" in f["message"]
    assert "simulated failure 1" in (d / f["log"]).read_text()
    assert f["log"] != r["log"] and (d / r["log"]).is_file()
    assert "FAILED tiny/phi0.05_seed1 exit 7 (attempt 1; retry 1 of 2)" in proc.stdout
    assert steps_of(d / r["folder"])[0].tolist() == list(range(7))
    assert not list(tmp_path.rglob("PWNED")) and not (Path(ROOT) / "PWNED").exists()


def test_retries_are_bounded_over_invocations(tmp_path):
    d = tmp_path / "c"
    count = tmp_path / "count"
    env = {"FAKE_COUNT": str(count), "FAKE_FAILS": "99"}
    proc = campaign(fake_launcher_args(tmp_path, d, 1), env=env)
    assert proc.returncode == FAILED, proc.stdout + proc.stderr
    (r,) = state(d)["runs"]
    assert r["status"] == "failed" and r["attempts"] == 2 and r["exit_status"] == 7
    assert [f["attempt"] for f in r["failures"]] == [1, 2]
    assert all((d / f["log"]).is_file() for f in r["failures"])
    assert "no retries left" in proc.stdout
    # the same bound: nothing is launched again
    proc = campaign(fake_launcher_args(tmp_path, d, 1), env=env)
    assert proc.returncode == FAILED and count.read_text().strip() == "2"
    # a larger bound gives the run one more attempt
    proc = campaign(fake_launcher_args(tmp_path, d, 2), env=env)
    assert proc.returncode == FAILED and count.read_text().strip() == "3"
    assert len(state(d)["runs"][0]["failures"]) == 3


# ---------------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing written or deleted


@pytest.mark.parametrize(
    "extra, message",
    [
        (["-rmb_campain_phi", "0.1"], "unknown option -rmb_campain_phi (did you mean -rmb_campaign_phi?)"),
        (
            ["-rmb_campaign_phi", "0.1,0.7"],
            "-rmb_campaign_phi 0.1,0.7: 0.7 is out of range; allowed range is (0, 0.55]",
        ),
        (["-rmb_campaign_phi", "0.1,x"], "'x' is not a number"),
        (["-rmb_campaign_seeds", "5:1"], "-rmb_campaign_seeds 5:1: the range '5:1' is empty"),
        (["-rmb_campaign_seeds", "1:x"], "-rmb_campaign_seeds 1:x: '1:x' is malformed"),
        (["-rmb_campaign_seeds", "1:2:3:4"], "'1:2:3:4' is malformed"),
        (["-rmb_campaign_seeds", "1:3,2"], "seed 2 is given twice"),
        (
            ["-rmb_campaign_ranks", str(os.cpu_count() + 1), "-rmb_campaign_jobs", "1"],
            "lower them or add -rmb_campaign_oversubscribe",
        ),
        (["-rmb_dt", "-1"], "-rmb_dt -1: must be > 0"),
        (
            ["-rmb_output", "two words"],
            "holds white space, which a PETSc option value of the runs cannot carry",
        ),
        (
            ["-rmb_campaign_slurm", "job.sh", "-rmb_campaign_time", "1h"],
            "-rmb_campaign_time 1h: not a SLURM time",
        ),
    ],
)
def test_bad_option_one_line_nothing_written(tmp_path, capsys, extra, message):
    d = tmp_path / "c"
    argv = [case_file(tmp_path)] + ([] if "-rmb_campaign_phi" in extra else ["-rmb_campaign_phi", "0.1"])
    argv += ["-rmb_output", str(d), *extra]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == BAD_INPUT and err.count("\n") == 1 and err.startswith("pyrmb campaign: error: ")
    assert message in err, err
    assert not d.exists()


def test_bad_case_file_and_missing_pieces(tmp_path, capsys):
    d = str(tmp_path / "c")
    bad = case_file(tmp_path, "bad", text=TINY + "-rmb_dtt 0.1\n")
    for argv, message in (
        ([bad, "-rmb_output", d], f"case {bad}: unknown option -rmb_dtt (did you mean -rmb_dt?)"),
        ([str(tmp_path / "nope.opts"), "-rmb_output", d], "nope.opts: cannot read the options file"),
        (["-rmb_campaign_phi", "0.1", "-rmb_output", d], "no case: give one or more options files"),
        ([case_file(tmp_path)], "give the campaign folder with -rmb_output DIR"),
        (
            [case_file(tmp_path, "phase", text=TINY + "-rmb_campaign_seeds 1\n"), "-rmb_output", d],
            "-rmb_campaign_seeds belongs on the campaign command line",
        ),
    ):
        assert cli.main(argv) == BAD_INPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    assert not Path(d).exists()


def test_folder_of_another_campaign_or_corrupt_json_is_left_alone(done, tmp_path, capsys):
    d, args, _ = done
    before = (d / "campaign.json").read_bytes()
    other = [str(a) for a in args]
    other[other.index("0.05,0.1")] = "0.05,0.2"
    assert cli.main(other) == BAD_INPUT
    err = capsys.readouterr().err
    assert "holds a different campaign (-rmb_campaign_phi of case tiny: 0.05,0.1 there, 0.05,0.2 here)" in err
    assert (d / "campaign.json").read_bytes() == before
    # corrupt campaign.json
    c = tmp_path / "corrupt"
    c.mkdir()
    (c / "campaign.json").write_text('{"format": "pyrmb-campaign", "runs": [')
    assert cli.main([case_file(tmp_path), "-rmb_campaign_phi", "0.1", "-rmb_output", str(c)]) == BAD_INPUT
    err = capsys.readouterr().err
    assert "campaign.json: corrupt campaign file (line 1" in err and "nothing was changed" in err
    assert (c / "campaign.json").read_text() == '{"format": "pyrmb-campaign", "runs": ['
    assert sorted(p.name for p in c.iterdir()) == ["campaign.json"]
    # a folder with other files
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    assert (
        cli.main([case_file(tmp_path), "-rmb_campaign_phi", "0.1", "-rmb_output", str(tmp_path / "busy")])
        == BAD_INPUT
    )
    assert "holds files but no campaign.json" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["notes.txt"]


def test_bad_input_through_python_m_pyrmb(tmp_path):
    proc = campaign([case_file(tmp_path), "-rmb_campaign_seeds", "1:", "-rmb_output", tmp_path / "c"])
    assert proc.returncode == BAD_INPUT and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "pyrmb campaign: error: -rmb_campaign_seeds 1:: '1:' is malformed; give a list 1,2,5 or "
        "an inclusive range first:last[:step] of integers >= 0"
    ]


def test_seed_ranges():
    assert parse_seeds("1:15") == list(range(1, 16))
    assert parse_seeds("1:9:4,20") == [1, 5, 9, 20]
    assert parse_seeds("7") == [7]


# ---------------------------------------------------------------------------------------------
# SLURM: the job-array script, and one array task run here with a fake srun

FAKE_SRUN = """#!/bin/bash
# fake srun: records its arguments, drops its options and runs the command on one rank
echo "$@" >> "$FAKE_SRUN_CALLS"
while [ "${1#-}" != "$1" ]; do shift; done
exec "$@"
"""


def test_slurm_script_and_one_array_task(tmp_path, capsys):
    d = tmp_path / "c"
    script = tmp_path / "job.sh"
    rc = cli.main(
        [
            case_file(tmp_path),
            "-rmb_campaign_phi",
            "0.05",
            "-rmb_campaign_seeds",
            "1:3",
            "-rmb_campaign_ranks",
            "2",
            "-rmb_campaign_jobs",
            "2",
            "-rmb_output",
            str(d),
            "-rmb_campaign_slurm",
            str(script),
            "-rmb_campaign_time",
            "1:30:00",
            "-rmb_campaign_signal",
            "120",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    text = script.read_text()
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    for line in (
        "#SBATCH --array=0-2%2",
        "#SBATCH --ntasks=2",
        "#SBATCH --time=1:30:00",
        "#SBATCH --signal=TERM@120",
        f"#SBATCH --output={d.resolve()}/slurm/%A_%a.out",
    ):
        assert line in text.splitlines(), text
    assert (d / "slurm").is_dir() and not list(d.rglob("trajectory.h5"))  # nothing ran
    assert [r["status"] for r in state(d)["runs"]] == ["pending"] * 3
    bindir = tmp_path / "bin"
    bindir.mkdir()
    executable(bindir / "srun", FAKE_SRUN)
    calls = tmp_path / "srun_calls"
    env = child_env(
        PATH=f"{bindir}:{os.environ['PATH']}",
        SLURM_ARRAY_TASK_ID="1",
        SLURM_JOB_ID="77",
        FAKE_SRUN_CALLS=str(calls),
    )
    task = subprocess.run(["bash", str(script)], capture_output=True, text=True, env=env, timeout=240)
    assert task.returncode == 0, task.stdout + task.stderr
    runs = state(d)["runs"]
    assert [r["status"] for r in runs] == ["pending", "done", "pending"]
    assert runs[1]["slurm_job"] == "77"
    assert steps_of(d / runs[1]["folder"])[0].tolist() == list(range(7))
    (call,) = calls.read_text().splitlines()
    assert call.startswith("--ntasks=2 ") and "-rmb_output " + str((d / runs[1]["folder"]).resolve()) in call
    # a resubmission: the finished task exits at once, without srun
    task = subprocess.run(["bash", str(script)], capture_output=True, text=True, env=env, timeout=60)
    assert task.returncode == 0 and "done; nothing to do" in task.stdout
    assert len(calls.read_text().splitlines()) == 1
    bad = subprocess.run(
        ["bash", str(script)],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(env, SLURM_ARRAY_TASK_ID="3"),
    )
    assert bad.returncode == BAD_INPUT and "-rmb_campaign_task 3: the campaign in" in bad.stderr


def test_eta_from_measured_step_times():
    from pyrmb.cli.campaign.local import LocalRunner

    def rec(case, status, steps_total, step=0, sps=None, wall=0.0, failures=()):
        return {
            "case": case,
            "status": status,
            "steps_total": steps_total,
            "step": step,
            "s_per_step": sps,
            "wall_seconds": wall,
            "failures": list(failures),
        }

    runs = [
        rec("a", "done", 10, wall=20.0),  # 2 s/step, start-up included
        rec("a", "running", 10, step=5, sps=1.0),  # 1 s/step from its progress lines
        rec("a", "pending", 10),
        rec("b", "pending", 4),  # no measurement of b: all cases' mean
        rec("b", "failed", 4, failures=[{}] * 3),
    ]  # beyond the retries: not counted
    runner = LocalRunner(
        "unused", {"runs": runs}, jobs=2, ranks=1, retries=2, launcher="mpirun", oversubscribe=False
    )
    mean_a = (2.0 + 1.0) / 2
    expected = ((10 - 5) * mean_a + 10 * mean_a + 4 * mean_a) / 2
    assert runner.eta_seconds() == pytest.approx(expected)
    assert (
        LocalRunner("unused", {"runs": [rec("a", "pending", 10)]}, 1, 1, 2, "mpirun", False).eta_seconds()
        is None
    )


def test_missing_launcher_or_srun_is_one_line(done, tmp_path, capsys):
    d, _, _ = done
    rc = cli.main(
        [
            case_file(tmp_path),
            "-rmb_campaign_phi",
            "0.1",
            "-rmb_campaign_ranks",
            "2",
            "-rmb_campaign_jobs",
            "1",
            "-rmb_campaign_oversubscribe",
            "-rmb_campaign_launcher",
            "no-such-mpirun -x",
            "-rmb_output",
            str(tmp_path / "c"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == BAD_INPUT and "'no-such-mpirun' is not a program on PATH" in err
    assert not (tmp_path / "c").exists()
    proc = campaign(
        ["-rmb_output", d, "-rmb_campaign_task", "0"], env={"PATH": os.path.dirname(sys.executable)}
    )
    assert proc.returncode == BAD_INPUT and "srun is not on PATH" in proc.stderr, proc.stderr


def test_slurm_signal_before_the_time_limit_then_resubmission_continues(tmp_path):
    """A SLURM signal before the time limit interrupts a run that a resubmission continues.

    SLURM's --signal=TERM@S reaches the ranks (here: the run that the fake srun became); the
    task records the run as interrupted, and the same script submitted again continues it.
    """
    d = tmp_path / "c"
    script = tmp_path / "job.sh"
    case = case_file(tmp_path, "long", steps=LONG_STEPS, checkpoint_every=1000, progress_every=2)
    assert (
        cli.main(
            [
                case,
                "-rmb_campaign_phi",
                "0.05",
                "-rmb_campaign_seeds",
                "1",
                "-rmb_output",
                str(d),
                "-rmb_campaign_slurm",
                str(script),
            ]
        )
        == 0
    )
    bindir = tmp_path / "bin"
    bindir.mkdir()
    executable(bindir / "srun", FAKE_SRUN)
    env = child_env(
        PATH=f"{bindir}:{os.environ['PATH']}",
        SLURM_ARRAY_TASK_ID="0",
        FAKE_SRUN_CALLS=str(tmp_path / "calls"),
    )
    task = subprocess.Popen(
        ["bash", str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    log = d / "long" / "phi0.05_seed1" / "run.1.log"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not (log.exists() and "\nstep " in log.read_text()):
        time.sleep(0.1)
    pid = state(d)["runs"][0]["pid"]  # srun's pid: the run itself after the exec
    os.kill(pid, signal.SIGTERM)
    out, err = task.communicate(timeout=180)
    assert task.returncode == INTERRUPTED, out + err
    (r,) = state(d)["runs"]
    assert r["status"] == "pending" and r["interrupted"] and r["exit_status"] == 4
    again = subprocess.run(["bash", str(script)], capture_output=True, text=True, env=env, timeout=240)
    assert again.returncode == 0, again.stdout + again.stderr
    (r,) = state(d)["runs"]
    assert r["status"] == "done" and r["attempts"] == 2
    assert "restart from" in (d / r["folder"] / "run.2.log").read_text()
    assert steps_of(d / r["folder"])[0].tolist() == list(range(LONG_STEPS + 1))
