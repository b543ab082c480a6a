"""Sedimentation runs: restart equals an uninterrupted run, signals, determinism, ranks, errors."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import ROOT, child_env, run_pyrmb
from helpers import BASE, assert_same_frames, frames
from pyrmb.cli.campaign.local import children  # rank processes of an mpirun (from /proc)


def run(folder, steps, n=1, extra=()):
    return run_pyrmb(
        BASE + ["-rmb_output", str(folder), "-rmb_steps", str(steps), "-rmb_checkpoint_every", "4", *extra],
        n=n,
        check=True,
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ref")
    run(folder, 12)
    return frames(folder)


@pytest.fixture(scope="module")
def reference2(tmp_path_factory):
    """The same run on 2 ranks, uninterrupted."""
    folder = tmp_path_factory.mktemp("ref2")
    run(folder, 12, n=2)
    return frames(folder)


def start_and_wait(folder, n, checkpoint_every, min_frames):
    """Start a 12-step run in the background and wait for its first frames.

    Start a 12-step run in the background; return the Popen once `min_frames` frames are on
    disk (and a checkpoint, if one is due before that).
    """
    cmd = (
        [sys.executable, "-m", "pyrmb"]
        + BASE
        + ["-rmb_output", str(folder), "-rmb_steps", "12", "-rmb_checkpoint_every", str(checkpoint_every)]
    )
    if n > 1:
        cmd = ["mpirun", "-n", str(n), "--oversubscribe"] + cmd
    env = child_env(NUMBA_NUM_THREADS="1" if n > 1 else os.environ.get("NUMBA_NUM_THREADS", "2"))
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    need_checkpoint = checkpoint_every < min_frames
    deadline = time.time() + 120
    while time.time() < deadline:
        time.sleep(0.05)
        try:
            with h5py.File(os.path.join(folder, "trajectory.h5"), "r", locking=False) as f:
                n_frames = f["frames/step"].shape[0]
        except (OSError, KeyError):
            continue
        if n_frames >= min_frames and (
            not need_checkpoint or os.path.exists(os.path.join(folder, "checkpoint.h5"))
        ):
            return proc
    proc.kill()
    raise AssertionError("the background run did not write its frames in time")


def signal_ranks(proc, n, signum):
    """Signal every rank process, as a batch system does (mpirun's children when n > 1)."""
    pids = [proc.pid] if n == 1 else children(proc.pid)
    assert len(pids) == n
    for pid in pids:
        os.kill(pid, signum)


RANKS = [1, pytest.param(2, marks=pytest.mark.mpi)]


#: The 2-rank restart after a kill is in ./rmb.sh slow: the default suite restarts on 2 ranks in
#: test_two_ranks_agree_and_restart and after a kill on 1 rank here.
KILL_RANKS = [1, pytest.param(2, marks=[pytest.mark.mpi, pytest.mark.slow])]


@pytest.mark.parametrize("n", KILL_RANKS)
def test_restart_after_sigkill_between_checkpoints(reference, reference2, tmp_path, n):
    proc = start_and_wait(tmp_path, n, checkpoint_every=4, min_frames=7)  # checkpoint 4, frames to 6+
    signal_ranks(proc, n, signal.SIGKILL)
    proc.communicate(timeout=120)
    assert proc.returncode != 0
    run(tmp_path, 12, n=n, extra=["-rmb_restart"])
    assert_same_frames(reference if n == 1 else reference2, frames(tmp_path), rtol=1e-12)


@pytest.mark.parametrize("n", RANKS)
def test_sigterm_checkpoints_and_restart(reference, reference2, tmp_path, n):
    proc = start_and_wait(tmp_path, n, checkpoint_every=100, min_frames=3)
    signal_ranks(proc, n, signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 4, err  # EXIT_INTERRUPTED (mpirun passes it on)
    assert "interrupted by signal" in out + err
    with h5py.File(os.path.join(tmp_path, "checkpoint.h5"), "r") as f:
        assert f.attrs["step"] < 12  # it stopped early, with a checkpoint
    run(tmp_path, 12, n=n, extra=["-rmb_restart"])
    assert_same_frames(reference if n == 1 else reference2, frames(tmp_path), rtol=1e-12)


def test_frames_and_unit_quaternions(reference):
    assert list(reference["step"]) == list(range(13))
    assert np.allclose(np.linalg.norm(reference["theta"], axis=2), 1.0, atol=1e-12)
    assert np.all(reference["u"][:, :, 2].mean(axis=1) < 0)  # it sediments


def test_same_seed_same_trajectory(reference, tmp_path):
    run(tmp_path, 12)
    assert_same_frames(reference, frames(tmp_path), rtol=0.0)


@pytest.mark.slow
def test_restart_after_steps_equals_uninterrupted(reference, tmp_path):
    """Slow: test_restart_of_a_checkpoint_with_the_old_ts_option_names restarts the same way."""
    run(tmp_path, 6)  # checkpoint at step 4 and final step 6
    run(tmp_path, 12, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


def test_restart_of_a_checkpoint_with_the_old_ts_option_names(reference, tmp_path):
    """A checkpoint written when the TS prefix was rmb_ records -rmb_ts_* names: it continues exactly."""
    from pyrmb.io import CHECKPOINT_NAME, CHECKPOINT_PREV_NAME, read_segments

    run(tmp_path, 6)  # checkpoint at step 4 and final step 6
    for name in (CHECKPOINT_NAME, CHECKPOINT_PREV_NAME):
        with h5py.File(os.path.join(tmp_path, name), "r+") as f:
            options = f.attrs["options"]
            assert "-dyn_ts_type" in options
            f.attrs["options"] = options.replace("-dyn_ts_", "-rmb_ts_")
    run(tmp_path, 12, extra=["-rmb_restart"])
    # the run length is the only change: no TS option is taken for a changed one
    assert read_segments(os.path.join(tmp_path, "trajectory.h5"))[1]["changed"] == {"-rmb_steps": ["6", "12"]}
    # as test_restart_after_steps_equals_uninterrupted: the first run's last step ends on its
    # end time (matchstep), one rounding of the time away from the sum of the steps
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


def test_old_ts_option_names_refused_with_their_replacement(tmp_path):
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path / "o"), "-rmb_ts_rk_type", "3bs"], timeout=120)
    assert proc.returncode == 2 and "-dyn_ts_rk_type" in proc.stderr and "-rmb_ts_rk_type" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "o").exists()


def test_corrupt_newest_checkpoint_falls_back(reference, tmp_path):
    run(tmp_path, 9)  # checkpoints at 4, 8 and the final 9: prev = 8
    with open(os.path.join(tmp_path, "checkpoint.h5"), "r+b") as fh:
        fh.truncate(100)
    proc = run(tmp_path, 12, extra=["-rmb_restart"])
    assert (
        "falling back" in (proc.stderr + proc.stdout).lower()
        or "previous" in (proc.stderr + proc.stdout).lower()
    )
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


@pytest.mark.mpi
def test_two_ranks_agree_and_restart(reference, reference2, tmp_path):
    assert_same_frames(reference, reference2, rtol=1e-6)  # 1 vs 2 ranks: solver tolerance
    run(tmp_path, 6, n=2)
    run(tmp_path, 12, n=2, extra=["-rmb_restart"])
    assert_same_frames(reference2, frames(tmp_path), rtol=1e-12)


@pytest.mark.parametrize(
    "args, message",
    [
        (["-rmb_phi", "0.7"], "-rmb_phi 0.7"),
        (["-rmb_dt", "-1"], "-rmb_dt -1: must be > 0"),
        (["-rmb_dt", "0"], "-rmb_dt 0: must be > 0"),
        (["-rmb_restart"], "is no folder, so there is no run to continue"),
    ],
)
def test_bad_run_input(tmp_path, args, message):
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path / "o"), *args], timeout=120)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_unwritable_output_and_no_overwrite(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = run_pyrmb(BASE + ["-rmb_output", str(blocker / "sub")], timeout=120)
    assert proc.returncode == 2 and "-rmb_output" in proc.stderr
    run(tmp_path / "r", 2)
    before = frames(tmp_path / "r")
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path / "r"), "-rmb_steps", "3"], timeout=120)
    assert proc.returncode == 2 and "holds a run already" in proc.stderr
    assert_same_frames(before, frames(tmp_path / "r"), rtol=0.0)


def test_restart_with_other_case_refused(tmp_path):
    run(tmp_path, 2)
    proc = run_pyrmb(
        BASE + ["-rmb_output", str(tmp_path), "-rmb_steps", "4", "-rmb_restart", "-rmb_shapes", "sphere42:9"],
        timeout=120,
    )
    assert proc.returncode == 2 and "case" in proc.stderr


def test_end_time_before_start(tmp_path):
    run(tmp_path, 4)  # t = 0.8 t_s
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path), "-rmb_t_end", "0.5", "-rmb_restart"], timeout=120)
    assert proc.returncode == 2 and "-rmb_t_end 0.5" in proc.stderr
