"""A restart never extends a damaged trajectory, nor continues a run whose inputs changed.

docs/reliability.md#restarts: a restart checks the trajectory it appends to (every frame up to
the checkpoint's readable, written and in order) and refuses, leaving every file byte for byte
as it was; the analysis refuses frames that were never written; a restart refuses a body file
edited under the same path (its digest is recorded), and a step limit below the checkpoint.
"""

import hashlib
import shutil

import h5py
import numpy as np
import pytest

from conftest import run_pyrmb
from pyrmb import io as rmbio
from pyrmb.errors import UserError
from pyrmb.bodies.quaternion import random_unit
from test_faults import assert_clean_error

#: 8 spheres at phi 0.1, periodic, a loose Ewald tolerance, a frame per step.
RUN = [
    "run",
    "-rmb_shapes",
    "sphere42:8",
    "-rmb_phi",
    "0.1",
    "-rmb_seed",
    "3",
    "-rmb_mobility",
    "periodic",
    "-rmb_ewald_tol",
    "1e-3",
    "-rmb_dt",
    "0.2",
    "-rmb_quiet",
    "-rmb_frame_every",
    "1",
    "-rmb_checkpoint_every",
    "4",
]
#: Where the issue's probe cut its trajectory (of about 1.27 MB): frame data lies beyond it.
CUT_BYTES = 600_000
RANKS = [1, pytest.param(2, marks=pytest.mark.mpi)]


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def folder_digests(folder):
    return {p.name: digest(p) for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run of 12 steps (checkpoints at 8 and 12)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    run_pyrmb(RUN + ["-rmb_steps", "12", "-rmb_output", str(out)], check=True, timeout=300)
    return out


def synthetic_trajectory(path, n_frames=60, m=8, seed=0):
    """A trajectory of n_frames written frames (unit quaternions, non-zero velocities)."""
    rng = np.random.default_rng(seed)
    shapes = [dict(name="s", a=0.5, volume=4.18879, U0=0.05, U_St=0.05, r_ref=np.eye(3))]
    attrs = {k: 1.0 for k in rmbio.REQUIRED_ATTRS}
    attrs.update(case="s:8", options="", ts_type="rk", mobility="free")
    w = rmbio.TrajectoryWriter(path, attrs, shapes, np.zeros(m, dtype=int))
    for k in range(n_frames):
        w.append(
            k,
            0.1 * k,
            rng.standard_normal((m, 3)),
            random_unit(rng, m),
            rng.standard_normal((m, 3)),
            rng.standard_normal((m, 3)),
            5,
            1e-6,
        )
    w.close()
    return path


def test_check_continuable_refuses_a_cut_file_and_leaves_its_bytes(tmp_path):
    path = synthetic_trajectory(tmp_path / "trajectory.h5")
    rmbio.check_continuable(path, 60, 59)  # intact: continuable
    with open(path, "r+b") as fh:
        fh.truncate(CUT_BYTES)
    before = digest(path)
    with pytest.raises(UserError, match="frame"):
        rmbio.check_continuable(path, 60, 59)
    assert digest(path) == before and path.stat().st_size == CUT_BYTES


def test_check_continuable_refuses_frames_after_the_checkpoint(tmp_path):
    path = synthetic_trajectory(tmp_path / "trajectory.h5")
    with pytest.raises(UserError, match="after the checkpoint's step 30"):
        rmbio.check_continuable(path, 60, 30)
    with pytest.raises(UserError, match="60 frames, 61 are needed"):
        rmbio.check_continuable(path, 61, 70)


@pytest.mark.parametrize("field", ["u", "theta", "q", "step"])
def test_frames_never_written_are_refused_by_the_readers(tmp_path, field):
    path = synthetic_trajectory(tmp_path / "trajectory.h5")
    with h5py.File(path, "r+") as f:
        d = f["frames"][field]
        d[10:20] = 0
    with pytest.raises(UserError, match="frame 1[01] of /frames/" + field):
        rmbio.check_frames(path)
    if field == "step":  # the small datasets are checked when the file is opened
        with pytest.raises(UserError, match="damaged"):
            rmbio.read_trajectory(path)
        return
    traj = rmbio.read_trajectory(path)
    traj.read(field, 0, 10)  # the frames before the damage read as they are
    with pytest.raises(UserError, match=f"frame 10 of /frames/{field} .*damaged"):
        traj.read(field, 0, 30)
    with pytest.raises(UserError, match=f"frame 1[0-9] of /frames/{field}"):
        traj.read_frames(field, [5, 15, 25])


@pytest.mark.parametrize("n", RANKS)
def test_restart_refuses_a_cut_trajectory_and_changes_nothing(finished, tmp_path, n):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    with open(run / "trajectory.h5", "r+b") as fh:
        fh.truncate(CUT_BYTES)
    before = folder_digests(run)
    proc = run_pyrmb(RUN + ["-rmb_steps", "20", "-rmb_restart", "-rmb_output", str(run)], n=n, timeout=300)
    assert_clean_error(proc, "run", "-rmb_restart: cannot continue the trajectory")
    assert folder_digests(run) == before
    proc = run_pyrmb(["analyze", str(run), "-o", str(tmp_path / "analysis")], timeout=300)
    assert proc.returncode == 2 and "trajectory" in proc.stderr and "Traceback" not in proc.stderr


def test_restart_refuses_a_body_file_edited_under_its_path(tmp_path):
    from pyrmb.bodies.shapes import load_shape

    body = tmp_path / "body.vertex"
    r = load_shape("sphere42").r_ref
    body.write_text(f"{len(r)}\n" + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in r))
    args = ["-rmb_shapes", f"{body}:8", "-rmb_output", str(tmp_path / "run")]
    run_pyrmb(RUN[:1] + RUN[3:] + args + ["-rmb_steps", "4"], check=True, timeout=300)
    body.write_text(f"{len(r)}\n" + "".join(f"{1.5 * x!r} {1.5 * y!r} {1.5 * z!r}\n" for x, y, z in r))
    before = folder_digests(tmp_path / "run")
    proc = run_pyrmb(RUN[:1] + RUN[3:] + args + ["-rmb_steps", "8", "-rmb_restart"], timeout=300)
    assert_clean_error(proc, "run", f"the shape file {body} changed since the run started")
    assert folder_digests(tmp_path / "run") == before


def test_restart_refuses_a_step_limit_below_the_checkpoint(finished, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = folder_digests(run)
    proc = run_pyrmb(RUN + ["-rmb_steps", "10", "-rmb_restart", "-rmb_output", str(run)], timeout=300)
    assert_clean_error(proc, "run", "-rmb_steps 10: the run is already at step 12")
    assert folder_digests(run) == before


def test_restart_keeps_the_checkpoints_integrator_and_window(tmp_path):
    """Not given again, ab2 and the ES window of a checkpoint are kept (and said), bit for bit."""
    fast = ["-rmb_integrator", "ab2", "-rmb_ewald_window", "es"]
    run_pyrmb(RUN + fast + ["-rmb_steps", "8", "-rmb_output", str(tmp_path / "ref")], check=True, timeout=300)
    run_pyrmb(RUN + fast + ["-rmb_steps", "4", "-rmb_output", str(tmp_path / "cut")], check=True, timeout=300)
    proc = run_pyrmb(
        RUN + ["-rmb_steps", "8", "-rmb_restart", "-rmb_output", str(tmp_path / "cut")], timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert "kept from the checkpoint (not given): -rmb_integrator ab2, -rmb_ewald_window es" in proc.stdout
    with (
        h5py.File(tmp_path / "ref" / "trajectory.h5") as a,
        h5py.File(tmp_path / "cut" / "trajectory.h5") as b,
    ):
        for k in ("step", "q", "theta", "u", "omega"):
            assert np.array_equal(a["frames"][k][()], b["frames"][k][()]), k
        assert "-rmb_ewald_window es" in b["segments/options"][1].decode()


def test_a_checkpoint_naming_neither_ran_with_rk2a_and_the_gaussian_window():
    """The rule for checkpoints written before the integrator and window were recorded."""
    import dataclasses

    from pyrmb.io.run_folder import kept_numerics
    from pyrmb.options import read_config

    other_defaults = dataclasses.replace(read_config({}), integrator="ab2", ewald_window="es")
    legacy = {"options": "-rmb_phi 0.1 -rmb_shapes sphere42:8"}
    assert kept_numerics(legacy, {}, other_defaults) == {"integrator": "rk2a", "ewald_window": "gaussian"}
    given = {"rmb_integrator": "ab2"}
    assert kept_numerics(legacy, given, other_defaults) == {"ewald_window": "gaussian"}
    assert kept_numerics(legacy, {}, read_config({})) == {}
