"""Bad inputs and faults, each on 1 and 2 ranks.

Bad inputs and faults, each on 1 and 2 ranks: one error line, exit status 2, no
traceback, no MPI_ABORT banner; nothing lost or overwritten; restarts only where they are sound.

The default suite runs one 2-rank case per mechanism: an option value refused
(test_bad_option_value), a file's content refused (test_non_finite_in_files), an error PETSc
raises (test_unknown_petsc_type), PETSc's per-rank option report (test_misspelt_...), a write
failure on the writing rank (test_checkpoint_write_failure_...) and a refused restart that then
starts afresh (test_no_loadable_checkpoint_...); the other 2-rank cases run in ./rmb.sh slow
(RANKS_SLOW).

Tiny problems: 2-4 sphere42 bodies, free space or a small periodic box, a few steps.
"""

import os
import resource
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from conftest import ROOT, child_env, run_pyrmb
from pyrmb import io as rmbio

RANKS = [1, pytest.param(2, marks=pytest.mark.mpi)]
#: Cases whose 2-rank mechanism a default test of this file checks: the 2-rank variant is slow.
RANKS_SLOW = [1, pytest.param(2, marks=[pytest.mark.mpi, pytest.mark.slow])]


def with_ranks(cases, first_two_ranks=True):
    """Parameters (*case, n): every case on 1 rank, the first also on 2 ranks.

    The 2-rank property is one mechanism per test (every rank detects the error and exits 2
    without an abort), so the default suite checks it with one case; the other cases run on 2
    ranks in the slow suite (all of them with ``first_two_ranks=False``: another test checks
    the mechanism).
    """
    out = []
    for i, case in enumerate(cases):
        case = case if isinstance(case, tuple) else (case,)
        out.append(pytest.param(*case, 1))
        marks = [pytest.mark.mpi] + ([pytest.mark.slow] if i or not first_two_ranks else [])
        out.append(pytest.param(*case, 2, marks=marks))
    return out


#: Two spheres 3 R apart (no overlap) in free space.
PAIR = "sphere42 0 0 0 1 0 0 0\nsphere42 3 0 0 1 0 0 0\n"
#: A small free-space run: 4 spheres from the MC at phi 0.05, steps of 0.2 t_s.
RUN = [
    "run",
    "-rmb_shapes",
    "sphere42:4",
    "-rmb_phi",
    "0.05",
    "-rmb_seed",
    "5",
    "-rmb_mobility",
    "free",
    "-rmb_dt",
    "0.2",
    "-rmb_quiet",
    "-rmb_checkpoint_every",
    "2",
    "-mob_ksp_rtol",
    "1e-10",
]


def error_lines(proc, command):
    return [ln for ln in proc.stderr.splitlines() if ln.startswith(f"pyrmb {command}: error:")]


def assert_clean_error(proc, command, message, status=2):
    """Exit status, exactly one error line containing `message`, no traceback or abort."""
    lines = error_lines(proc, command)
    assert proc.returncode == status, proc.stderr
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and "MPI_ABORT" not in proc.stderr, proc.stderr
    assert "PETSC ERROR" not in proc.stderr and "SEGV" not in proc.stderr, proc.stderr


def write(path, text):
    path.write_text(text)
    return str(path)


def solve(tmp_path, n, extra, config=PAIR):
    cfg = write(tmp_path / "cfg.txt", config)
    return run_pyrmb(["solve", "-rmb_mobility", "free", "-rmb_config", cfg, *extra], n=n, timeout=120)


# ------------------------------------------------------------------ 1. overlapping bodies
OVERLAPS = {
    "coincident": (
        "sphere42 1 1 1 1 0 0 0\nsphere42 4 1 1 1 0 0 0\nsphere42 1 1 1 1 0 0 0\n",
        [],
        "{cfg}:1 and {cfg}:3: the bodies (sphere42, sphere42) overlap by 2 R",
    ),
    "periodic_image": (
        "sphere42 0.25 5 5 1 0 0 0\nsphere42 9.75 5 5 1 0 0 0\n",
        ["-rmb_mobility", "periodic", "-rmb_L", "10", "-rmb_ewald_tol", "1e-3"],
        "overlap by 1.5 R (hard-particle geometry of the Monte Carlo, minimum image)",
    ),
    # cube-cube by the separating-axis test: centres 1.5 apart, side 1.612 (aligned faces)
    "cubes": (
        "cube125 0 0 0 1 0 0 0\ncube125 1.5 0 0 1 0 0 0\n",
        [],
        "the bodies (cube125, cube125) overlap by 0.112",
    ),
}


@pytest.mark.parametrize("case, n", with_ranks(sorted(OVERLAPS), first_two_ranks=False))
def test_overlapping_bodies_refused(tmp_path, case, n):
    text, extra, message = OVERLAPS[case]
    proc = solve(tmp_path, n, extra, config=text)
    assert_clean_error(proc, "solve", message.format(cfg=tmp_path / "cfg.txt"))
    assert "-rmb_allow_overlaps" in proc.stderr


@pytest.mark.parametrize("n", RANKS_SLOW)
def test_overlaps_allowed_with_option_and_warned_once(tmp_path, n):
    proc = solve(
        tmp_path, n, ["-rmb_allow_overlaps"], config="sphere42 0 0 0 1 0 0 0\nsphere42 1.5 0 0 1 0 0 0\n"
    )  # partial overlap
    assert proc.returncode == 0, proc.stderr
    warns = [ln for ln in proc.stderr.splitlines() if "overlap by 0.5 R" in ln]
    assert len(warns) == 1 and warns[0].startswith("pyrmb solve: warning:"), proc.stderr


# ------------------------------------------------------------------ 2. unused / misspelt options
@pytest.mark.parametrize("n", RANKS)
def test_misspelt_petsc_options_warned_once_with_suggestion(tmp_path, n):
    proc = solve(
        tmp_path, n, ["-mob_ksp_rtoll", "1e-3", "-mob_ksp_typ", "gmres", "-rmb_L", "10", "-options_left"]
    )
    assert proc.returncode == 0, proc.stderr
    for bad, good in (("-mob_ksp_rtoll 1e-3", "-mob_ksp_rtol"), ("-mob_ksp_typ gmres", "-mob_ksp_type")):
        lines = [ln for ln in proc.stderr.splitlines() if f"option {bad} was not used" in ln]
        assert len(lines) == 1 and f"did you mean {good}?" in lines[0], proc.stderr
    left = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.startswith("Option left:")]
    names = sorted(ln.split()[2] for ln in left)
    # -options_left lists exactly the misspelt ones (once per rank), never the -rmb_* we read
    assert set(names) == {"name:-mob_ksp_rtoll", "name:-mob_ksp_typ"}, left


# ------------------------------------------------------------------ 3. unknown PETSc types
@pytest.mark.parametrize(
    "option, value, kind, n",
    with_ranks(
        [
            ("-mob_ksp_type", "nosuchksp", "KSP"),
            ("-mob_pc_type", "nosuchpc", "PC"),
            ("-dyn_ts_type", "nosuchts", "TS"),
        ]
    ),
)
def test_unknown_petsc_type(tmp_path, option, value, kind, n):
    proc = solve(tmp_path, n, [option, value])
    assert_clean_error(proc, "solve", f"error: {option} {value}: unknown {kind} type")


# ------------------------------------------------------------------ 4. non-finite numbers
PAIRS_PRESET = ["-options_file", "solvers/body_pairs.opts"]
MULTIPOLES_PRESET = ["-options_file", "solvers/body_multipoles.opts"]


@pytest.mark.parametrize(
    "args, message, n",
    with_ranks(
        [
            (["-rmb_force", "nan,0,-1"], "-rmb_force nan,0,-1: not three finite numbers"),
            (["-rmb_torque", "0,inf,0"], "-rmb_torque 0,inf,0: not three finite numbers"),
            (["-mob_ksp_rtol", "nan"], "-mob_ksp_rtol nan: not a finite number"),
            # the options of a PCPYTHON preconditioner, read by its setFromOptions
            (PAIRS_PRESET + ["-mob_pc_pairs_sigma", "1.5"], "-mob_pc_pairs_sigma 1.5: must lie in (0, 1)"),
            (PAIRS_PRESET + ["-mob_pc_pairs_distance", "0"], "-mob_pc_pairs_distance 0: must be positive"),
            (PAIRS_PRESET + ["-mob_pc_pairs_reuse", "-1"], "-mob_pc_pairs_reuse -1: must be 0 or positive"),
            (
                MULTIPOLES_PRESET + ["-mob_pc_multipoles_degree", "4"],
                "-mob_pc_multipoles_degree 4: must be 1, 2 or 3",
            ),
            (
                MULTIPOLES_PRESET + ["-mob_pc_multipoles_far", "3"],
                "-mob_pc_multipoles_far 3: must be 0, 1 or 2",
            ),
        ]
    ),
)
def test_bad_option_value(tmp_path, args, message, n):
    assert_clean_error(solve(tmp_path, n, args), "solve", message)


@pytest.mark.parametrize("n", RANKS)
def test_non_finite_in_files(tmp_path, n):
    proc = solve(tmp_path, n, [], config="sphere42 0 0 0 1 0 0 0\nsphere42 3 nan 0 1 0 0 0\n")
    assert_clean_error(proc, "solve", "cfg.txt:2: field 3 ('y') is nan, not a finite number")
    write(tmp_path / "ball.vertex", "3 0.5\n0 0 0\n0 0 inf\n1 0 0\n")
    proc = solve(tmp_path, n, [], config="ball.vertex 0 0 0 1 0 0 0\n")
    assert_clean_error(proc, "solve", "ball.vertex:3: blob position (0, 0, inf) is not finite")
    write(tmp_path / "opts", "-mob_ksp_rtol inf\n")
    proc = solve(tmp_path, n, ["-options_file", str(tmp_path / "opts")])
    assert_clean_error(proc, "solve", "-mob_ksp_rtol inf: not a finite number")


# ------------------------------------------------------------------ 5. missing -options_file
@pytest.mark.parametrize("n", RANKS_SLOW)
def test_missing_options_file(tmp_path, n):
    proc = solve(tmp_path, n, ["-options_file", str(tmp_path / "nope.opts")])
    assert_clean_error(proc, "solve", f"-options_file {tmp_path / 'nope.opts'}: no such file")
    nested = write(tmp_path / "outer.opts", f"-options_file {tmp_path / 'inner.opts'}\n")
    proc = solve(tmp_path, n, ["-options_file", nested])
    assert_clean_error(proc, "solve", f"-options_file {tmp_path / 'inner.opts'}: no such file")


# ------------------------------------------------------------------ 6. write failures
@pytest.mark.parametrize("command, n", with_ranks(["init", "run"], first_two_ranks=False))
def test_output_below_a_regular_file(tmp_path, command, n):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    args = {"init": ["init", "-rmb_shapes", "sphere42:4", "-rmb_phi", "0.05"], "run": RUN}[command]
    proc = run_pyrmb(args + ["-rmb_output", str(blocker / "sub")], n=n, timeout=180)
    assert_clean_error(proc, command, f"cannot write {blocker / 'sub'}: Not a directory")


#: Bytes a file may grow to in the full-disk probe: more than an empty trajectory, its XDMF and
#: a checkpoint of 4 bodies, less than the first frame's chunks (4 x 256 KiB, docs/formats.md).
FILE_SIZE_LIMIT = 600_000


def limited_file_size(limit):
    """preexec_fn: files larger than `limit` bytes cannot be written (EFBIG, as a full disk)."""

    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def frames(folder):
    with h5py.File(os.path.join(folder, "trajectory.h5"), "r") as f:
        return {k: f["frames"][k][()] for k in ("step", "time", "q", "theta", "u", "omega")}


@pytest.fixture(scope="module")
def reference_runs(tmp_path_factory):
    """A finished 4-step run per rank count (never modified: copy it first)."""
    out = {}
    for n in (1, 2):
        folder = tmp_path_factory.mktemp(f"ref{n}")
        run_pyrmb(RUN + ["-rmb_output", str(folder), "-rmb_steps", "4"], n=n, timeout=300, check=True)
        out[n] = folder
    return out


def run_file_bytes(run):
    """{relative path: bytes} of every file a run wrote (the ParaView folders included)."""
    out = {}
    for name in rmbio.run_files(run):
        paths = sorted((run / name).rglob("*")) if (run / name).is_dir() else [run / name]
        out.update({str(p.relative_to(run)): p.read_bytes() for p in paths if p.is_file()})
    return out


def copy_run(reference_runs, n, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(reference_runs[n], dst)
    return dst


@pytest.mark.parametrize("n", [1])
def test_write_failure_during_run_then_restart(reference_runs, tmp_path, n):
    """A trajectory that cannot grow fails the run, and a restart continues.

    The trajectory cannot grow past its first chunk (as on a full disk): one error line with
    the step of the last good checkpoint (step 0), and a restart continues bit-identically.
    One rank only: under mpirun the file-size limit also breaks Open MPI's own shared-memory
    files; the 2-rank write failure is test_checkpoint_write_failure_keeps_the_good_one.
    """
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "pyrmb"] + RUN + ["-rmb_output", str(out), "-rmb_steps", "4"]
    if n > 1:
        cmd = ["mpirun", "-n", str(n), "--oversubscribe"] + cmd
    # PMIx's shared-memory store would hit the file-size limit too: its hash store has no files
    env = child_env(NUMBA_NUM_THREADS="1", PMIX_MCA_gds="hash")
    proc = subprocess.run(
        cmd,
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
        preexec_fn=limited_file_size(FILE_SIZE_LIMIT),
    )
    assert_clean_error(proc, "run", f"cannot write {out / 'trajectory.h5'}: File too large")
    assert "the last good checkpoint is at step 0" in error_lines(proc, "run")[0]
    assert rmbio.load_checkpoint(out)["step"] == 0
    run_pyrmb(
        RUN + ["-rmb_output", str(out), "-rmb_steps", "4", "-rmb_restart"], n=n, timeout=180, check=True
    )
    ref, got = frames(reference_runs[n]), frames(out)
    assert np.array_equal(ref["step"], got["step"])
    for k in ("time", "q", "theta", "u", "omega"):
        assert np.array_equal(ref[k], got[k]), k


@pytest.mark.parametrize("n", RANKS)
def test_checkpoint_write_failure_keeps_the_good_one(reference_runs, tmp_path, n):
    """A checkpoint that cannot be written keeps the good one.

    A checkpoint that cannot be written (its temporary name is taken by a directory) leaves
    checkpoint.h5 as it was and names the step of that checkpoint.
    """
    run = copy_run(reference_runs, n, tmp_path)
    before = (run / "checkpoint.h5").read_bytes()
    (run / "checkpoint.h5.tmp").mkdir()
    proc = run_pyrmb(RUN + ["-rmb_output", str(run), "-rmb_steps", "6", "-rmb_restart"], n=n, timeout=180)
    assert_clean_error(proc, "run", f"cannot write {run / 'checkpoint.h5.tmp'}")
    assert "the last good checkpoint is at step 4" in error_lines(proc, "run")[0]
    assert (run / "checkpoint.h5").read_bytes() == before


# ------------------------------------------------------------------ 7./8. fresh start and guard
@pytest.mark.parametrize("n", RANKS)
def test_no_loadable_checkpoint_fresh_start_allowed(reference_runs, tmp_path, n):
    run = copy_run(reference_runs, n, tmp_path)
    for name in ("checkpoint.h5", "checkpoint.prev.h5"):
        (run / name).write_bytes(b"killed while writing")
    proc = run_pyrmb(RUN + ["-rmb_output", str(run), "-rmb_steps", "4", "-rmb_restart"], n=n, timeout=180)
    assert_clean_error(proc, "run", "no loadable checkpoint")
    assert "run without -rmb_restart to start afresh" in proc.stderr
    proc = run_pyrmb(RUN + ["-rmb_output", str(run), "-rmb_steps", "4"], n=n, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert "starting afresh" in proc.stderr
    # nothing lost: the unloadable files are set aside, not deleted
    assert (run / "checkpoint.h5.partial1").read_bytes() == b"killed while writing"
    assert (run / "trajectory.h5.partial1").is_file()
    ref, got = frames(reference_runs[n]), frames(run)
    assert all(np.array_equal(ref[k], got[k]) for k in ref)


@pytest.mark.parametrize("n", RANKS_SLOW)
def test_guard_sees_every_run_file(reference_runs, tmp_path, n, keep="checkpoint.prev.h5"):
    """trajectory.h5 is gone but a loadable checkpoint is there: a fresh run must not start."""
    run = copy_run(reference_runs, n, tmp_path)
    for name in rmbio.run_files(run):
        if name != keep:
            shutil.rmtree(run / name) if (run / name).is_dir() else os.remove(run / name)
    before = (run / keep).read_bytes()
    proc = run_pyrmb(RUN + ["-rmb_output", str(run), "-rmb_steps", "4"], n=n, timeout=180)
    assert_clean_error(proc, "run", f"holds a run already ({keep};")
    assert sorted(os.listdir(run)) == [keep] and (run / keep).read_bytes() == before


# ------------------------------------------------------------------ 9. restarts and physics
PHYSICS_CHANGES = [
    ("-rmb_force", "0,0,-1", "0,0,-2"),
    ("-rmb_torque", "0,0,0", "0,0,1"),
    ("-rmb_psi0", "0.011", "0.02"),
    ("-rmb_steric_b", "0.1", "0.2"),
    ("-rmb_eta", "1", "2"),
]


@pytest.mark.parametrize("n", RANKS_SLOW)
def test_restart_refuses_physics_change(reference_runs, tmp_path, n):
    """All five changes at once: the one error line names each with its old and new value."""
    run = copy_run(reference_runs, n, tmp_path)
    before = run_file_bytes(run)
    extra = [w for option, _, new in PHYSICS_CHANGES for w in (option, new)]
    proc = run_pyrmb(
        RUN + ["-rmb_output", str(run), "-rmb_steps", "6", "-rmb_restart", *extra], n=n, timeout=180
    )
    assert_clean_error(proc, "run", "these options change the physics")
    for option, old, new in PHYSICS_CHANGES:
        assert f"{option} {old} in the checkpoint, {new} now" in error_lines(proc, "run")[0]
    assert before == run_file_bytes(run)


@pytest.mark.parametrize("n", RANKS_SLOW)
def test_restart_with_new_numerics_is_a_segment(reference_runs, tmp_path, n):
    run = copy_run(reference_runs, n, tmp_path)
    run_pyrmb(
        RUN
        + [
            "-rmb_output",
            str(run),
            "-rmb_steps",
            "6",
            "-rmb_restart",
            "-rmb_dt",
            "0.1",
            "-dyn_ts_rk_type",
            "4",
        ],
        n=n,
        timeout=180,
        check=True,
    )
    seg = rmbio.read_segments(run)
    assert [s["step"] for s in seg] == [0, 4] and seg[1]["frame"] == 4
    assert seg[0]["changed"] == {}
    assert seg[1]["changed"]["-rmb_dt"] == ["0.2", "0.1"]
    assert seg[1]["changed"]["-dyn_ts_rk_type"] == ["2a", "4"]
    f = frames(run)
    t_s = rmbio.read_trajectory(run).attrs["t_s"]
    assert list(f["step"]) == list(range(7))
    assert np.allclose(np.diff(f["time"]) / t_s, [0.2] * 4 + [0.1] * 2, rtol=1e-12)


# ------------------------------------------------------------------ 11. one fallback message
@pytest.mark.parametrize("n", RANKS_SLOW)
def test_checkpoint_fallback_said_once(reference_runs, tmp_path, n):
    run = copy_run(reference_runs, n, tmp_path)
    with open(run / "checkpoint.h5", "r+b") as fh:
        fh.truncate(100)
    proc = run_pyrmb(
        RUN + ["-rmb_output", str(run), "-rmb_steps", "6", "-rmb_restart"], n=n, timeout=180, check=True
    )
    text = proc.stdout + proc.stderr
    assert text.count("falling back") == 1 and "RuntimeWarning" not in text, text


# ------------------------------------------------------------------ 12. reference speeds
@pytest.mark.parametrize("n", RANKS_SLOW)
def test_zero_force_has_no_reference_speed(tmp_path, n):
    proc = run_pyrmb(RUN + ["-rmb_output", str(tmp_path / "o"), "-rmb_force", "0,0,0"], n=n, timeout=120)
    assert_clean_error(proc, "run", "-rmb_force 0,0,0: the reference speed U0")


SCALE = 4.0


@pytest.mark.parametrize("n", RANKS_SLOW)
def test_force_and_psi0_scaling_leaves_the_run_in_units_of_R_and_t_s(reference_runs, tmp_path, n):
    """Scaling F and psi0 leaves the run in units of R and t_s unchanged.

    F -> 4 F and psi0 -> 4 psi0 multiply every velocity by 4 (Stokes flow is linear), so
    t_s = R/U0 is 4 times shorter and, in units of R and t_s, the trajectory and every
    normalised observable are those of the reference run.
    """
    from pyrmb.analysis.case_analysis import analyze_folders

    out = tmp_path / "scaled"
    run_pyrmb(
        RUN
        + [
            "-rmb_output",
            str(out),
            "-rmb_steps",
            "4",
            "-rmb_force",
            f"0,0,{-SCALE}",
            "-rmb_psi0",
            f"{0.011 * SCALE}",
        ],
        n=n,
        timeout=180,
        check=True,
    )
    ref, got = rmbio.read_trajectory(reference_runs[n]), rmbio.read_trajectory(out)
    assert np.isclose(got.U0, SCALE * ref.U0, rtol=1e-12)
    assert np.isclose(got.attrs["t_s"], ref.attrs["t_s"] / SCALE, rtol=1e-12)
    for s_ref, s_got in zip(ref.shapes, got.shapes):
        assert np.isclose(s_got.U0, SCALE * s_ref.U0, rtol=1e-12)
        assert np.isclose(s_got.U_St, SCALE * s_ref.U_St, rtol=1e-12)
    assert np.allclose(got.time / got.attrs["t_s"], ref.time / ref.attrs["t_s"], rtol=1e-12, atol=1e-14)
    assert np.allclose(got.q, ref.q, rtol=0, atol=1e-9)
    assert np.allclose(got.theta, ref.theta, rtol=0, atol=1e-9)
    assert np.allclose(got.u / got.U0, ref.u / ref.U0, rtol=0, atol=1e-8)
    assert np.allclose(got.omega / got.U0, ref.omega / ref.U0, rtol=0, atol=1e-8)
    a, b = (analyze_folders([p], transient=0.0)[0] for p in (reference_runs[n], out))
    assert np.allclose(a.t, b.t, rtol=1e-12)
    assert np.allclose(a.used_t, b.used_t, rtol=1e-7, atol=1e-12)
    for key in a.stats:
        assert np.allclose(a.stats[key], b.stats[key], rtol=1e-6, atol=1e-10, equal_nan=True), key
