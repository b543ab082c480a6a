"""Sedimentation runs: restart equals an uninterrupted run, signals, determinism, ranks, errors."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import ROOT, run_pyrmb

#: A small periodic case: 8 spheres at phi = 0.1, loose Ewald tolerance, 12 rk2a steps.
BASE = ["run", "-rmb_shapes", "sphere42:8", "-rmb_phi", "0.1", "-rmb_seed", "3",
        "-rmb_mobility", "periodic", "-rmb_ewald_tol", "1e-4", "-rmb_dt", "0.2", "-rmb_quiet",
        "-mob_ksp_rtol", "1e-8"]


def frames(folder):
    with h5py.File(os.path.join(folder, "trajectory.h5"), "r") as f:
        return {k: f["frames"][k][()] for k in ("step", "time", "q", "theta", "u", "omega")}


def run(folder, steps, n=1, extra=()):
    return run_pyrmb(BASE + ["-rmb_output", str(folder), "-rmb_steps", str(steps),
                             "-rmb_checkpoint_every", "4", *extra], n=n, check=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ref")
    run(folder, 12)
    return frames(folder)


def assert_same_frames(a, b, rtol):
    assert np.array_equal(a["step"], b["step"])
    for k in ("time", "q", "theta", "u", "omega"):
        scale = np.abs(a[k]).max()
        assert np.abs(a[k] - b[k]).max() <= rtol * scale, k


def test_frames_and_unit_quaternions(reference):
    assert list(reference["step"]) == list(range(13))
    assert np.allclose(np.linalg.norm(reference["theta"], axis=2), 1.0, atol=1e-12)
    assert np.all(reference["u"][:, :, 2].mean(axis=1) < 0)      # it sediments


def test_same_seed_same_trajectory(reference, tmp_path):
    run(tmp_path, 12)
    assert_same_frames(reference, frames(tmp_path), rtol=0.0)


def test_restart_after_steps_equals_uninterrupted(reference, tmp_path):
    run(tmp_path, 6)                                   # checkpoint at step 4 and final step 6
    run(tmp_path, 12, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


def test_restart_after_sigkill_between_checkpoints(reference, tmp_path):
    cmd = [sys.executable, "-m", "pyrmb"] + BASE + ["-rmb_output", str(tmp_path), "-rmb_steps", "12",
                                                     "-rmb_checkpoint_every", "4"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    traj = os.path.join(tmp_path, "trajectory.h5")
    deadline = time.time() + 120
    while time.time() < deadline:       # wait for a checkpoint and a frame after it
        time.sleep(0.05)
        try:
            with h5py.File(traj, "r", locking=False) as f:
                n = f["frames/step"].shape[0]
        except (OSError, KeyError):
            continue
        if n >= 7 and os.path.exists(os.path.join(tmp_path, "checkpoint.h5")):
            break
    proc.kill()
    proc.wait()
    run(tmp_path, 12, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


def test_sigterm_checkpoints_and_restart(reference, tmp_path):
    cmd = [sys.executable, "-m", "pyrmb"] + BASE + ["-rmb_output", str(tmp_path), "-rmb_steps", "12",
                                                     "-rmb_checkpoint_every", "100"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    traj = os.path.join(tmp_path, "trajectory.h5")
    deadline = time.time() + 120
    while time.time() < deadline:
        time.sleep(0.05)
        try:
            with h5py.File(traj, "r", locking=False) as f:
                if f["frames/step"].shape[0] >= 3:
                    break
        except (OSError, KeyError):
            continue
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 4, err
    assert "interrupted by signal" in out + err
    with h5py.File(os.path.join(tmp_path, "checkpoint.h5"), "r") as f:
        assert f.attrs["step"] < 12          # it stopped early, with a checkpoint
    run(tmp_path, 12, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


def test_corrupt_newest_checkpoint_falls_back(reference, tmp_path):
    run(tmp_path, 9)           # checkpoints at 4, 8 and the final 9: prev = 8
    with open(os.path.join(tmp_path, "checkpoint.h5"), "r+b") as fh:
        fh.truncate(100)
    proc = run(tmp_path, 12, extra=["-rmb_restart"])
    assert "falling back" in (proc.stderr + proc.stdout).lower() or "previous" in (proc.stderr + proc.stdout).lower()
    assert_same_frames(reference, frames(tmp_path), rtol=1e-12)


@pytest.mark.mpi
def test_two_ranks_agree_and_restart(reference, tmp_path):
    run(tmp_path / "a", 12, n=2)
    assert_same_frames(reference, frames(tmp_path / "a"), rtol=1e-6)
    run(tmp_path / "b", 6, n=2)
    run(tmp_path / "b", 12, n=2, extra=["-rmb_restart"])
    assert_same_frames(frames(tmp_path / "a"), frames(tmp_path / "b"), rtol=1e-12)


@pytest.mark.parametrize("args, message", [
    (["-rmb_phi", "0.7"], "-rmb_phi 0.7"),
    (["-rmb_dt", "-1"], "-rmb_dt -1: must be > 0"),
    (["-rmb_dt", "0"], "-rmb_dt 0: must be > 0"),
    (["-rmb_restart"], "no loadable checkpoint"),
])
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
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path), "-rmb_steps", "4", "-rmb_restart",
                             "-rmb_shapes", "sphere42:9"], timeout=120)
    assert proc.returncode == 2 and "case" in proc.stderr


def test_end_time_before_start(tmp_path):
    run(tmp_path, 4)       # t = 0.8 t_s
    proc = run_pyrmb(BASE + ["-rmb_output", str(tmp_path), "-rmb_t_end", "0.5", "-rmb_restart"], timeout=120)
    assert proc.returncode == 2 and "-rmb_t_end 0.5" in proc.stderr


@pytest.mark.mpi
def test_sigterm_on_two_ranks_and_restart(tmp_path):
    ref = tmp_path / "ref"
    run(ref, 10, n=2)
    folder = tmp_path / "run"
    cmd = ["mpirun", "-n", "2", "--oversubscribe", sys.executable, "-m", "pyrmb"] + BASE + [
        "-rmb_output", str(folder), "-rmb_steps", "10", "-rmb_checkpoint_every", "100"]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    traj = folder / "trajectory.h5"
    deadline = time.time() + 120
    while time.time() < deadline:
        time.sleep(0.05)
        try:
            with h5py.File(traj, "r", locking=False) as f:
                if f["frames/step"].shape[0] >= 3:
                    break
        except (OSError, KeyError):
            continue
    # signal the ranks themselves, as a batch system does (scancel/srun signal every task)
    ranks = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert len(ranks) == 2
    for pid in ranks:
        os.kill(int(pid), signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode != 0
    assert "interrupted by signal" in out + err, out + err
    with h5py.File(folder / "checkpoint.h5", "r") as f:
        assert f.attrs["step"] < 10
    run(folder, 10, n=2, extra=["-rmb_restart"])
    assert_same_frames(frames(ref), frames(folder), rtol=1e-12)


@pytest.mark.mpi
def test_sigkill_on_two_ranks_and_restart(tmp_path):
    ref = tmp_path / "ref"
    run(ref, 10, n=2)
    folder = tmp_path / "run"
    cmd = ["mpirun", "-n", "2", "--oversubscribe", sys.executable, "-m", "pyrmb"] + BASE + [
        "-rmb_output", str(folder), "-rmb_steps", "10", "-rmb_checkpoint_every", "4"]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    traj = folder / "trajectory.h5"
    deadline = time.time() + 120
    while time.time() < deadline:     # a checkpoint (step 4) and frames after it
        time.sleep(0.05)
        try:
            with h5py.File(traj, "r", locking=False) as f:
                if f["frames/step"].shape[0] >= 7:
                    break
        except (OSError, KeyError):
            continue
    for pid in subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split():
        os.kill(int(pid), signal.SIGKILL)
    proc.communicate(timeout=120)
    assert proc.returncode != 0
    run(folder, 10, n=2, extra=["-rmb_restart"])
    assert_same_frames(frames(ref), frames(folder), rtol=1e-12)
