"""The memory estimate before a run's set-up: its accuracy, the refusal, the set-up progress lines.

docs/reliability.md#memory-before-set-up; the model and its measured constants are pyrmb.memory
and docs/performance.md#memory-per-rank-the-estimate-before-set-up.
"""

import re
import subprocess
import sys
import time

import pytest
from mpi4py import MPI

from conftest import ROOT, child_env, run_pyrmb
from pyrmb import log, memory
from pyrmb.errors import UserError
from pyrmb.dynamics.initial import initial_configuration
from pyrmb.options import read_config
from pyrmb.bodies.packing import montecarlo
from pyrmb.dynamics.system import System, _FirstSolveLines

#: The model's estimate over the measured peak RSS lies in this range.  Measured on the
#: development machine: 0.97-1.06 over 14 runs of 2,700-43,000 blobs (docs/performance.md,
#: the table of the memory model); the wider range leaves room for other builds of the
#: libraries and other allocators, and still fails a model without its base (~0.4 GB of the
#: ~0.4 GB peak of the small run below) or one that adds the Ewald set-up's transients to the
#: sized items instead of taking the larger.
RATIO_RANGE = (0.7, 1.4)
#: The run the issue reported: 8.4 million blobs, about 130 GB on one rank.
HUGE = ["run", "-rmb_shapes", "sphere42:200000", "-rmb_phi", "0.1"]
#: Seconds a refusal may take (the estimate needs no Monte Carlo and no allocation).
REFUSAL_TIMEOUT = 30
#: The error line of a refusal: the estimate and the memory available, per rank, and what to do.
REFUSAL = re.compile(
    r"^pyrmb run: error: the set-up would need about ([\d.]+) GB per rank .*, but ([\d.]+) "
    r"(GB|MB) are available per rank \((MemAvailable|PYRMB_MEMORY_AVAILABLE_MB) .* on the node, "
    r"(\d+) rank\(s\) there\); nothing was started: (.*)$"
)


def config(**options):
    """A Config of -rmb_* options given as name=value."""
    return read_config({f"rmb_{k}": str(v) for k, v in options.items()})


#: Runs argv[1:] and prints the peak RSS of that child in kB.  Linux keeps a process's peak RSS
#: across exec, and a child forked from this (large) test process starts with its peak: run
#: through a small interpreter, the command's peak is its own.
PEAK_OF_CHILD = (
    "import resource, subprocess, sys; "
    "status = subprocess.call(sys.argv[1:]); "
    "print('peak-kB', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); "
    "sys.exit(status)"
)


def peak_rss_bytes(cmd, env=None):
    """Run cmd to its end; (exit status, stdout + stderr, its peak RSS in bytes)."""
    proc = subprocess.run(
        [sys.executable, "-c", PEAK_OF_CHILD, *cmd],
        cwd=ROOT,
        env=child_env() if env is None else env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("peak-kB ")]
    assert lines, proc.stdout
    return proc.returncode, proc.stdout, int(lines[-1].split()[1]) * 1024.0


def test_estimate_within_the_stated_factor_of_a_real_run(tmp_path):
    """The estimate of a small periodic run against the peak RSS of the run itself."""
    options = dict(shapes="sphere42:27", phi=0.1, mobility="periodic", ewald_tol=1e-4)
    argv = [w for k, v in options.items() for w in (f"-rmb_{k}", str(v))]
    cmd = [sys.executable, "-m", "pyrmb", "run", *argv, "-rmb_steps", "1", "-mob_ksp_rtol", "1e-5"]
    cmd += ["-rmb_quiet", "-rmb_output", str(tmp_path / "run")]
    env = child_env(NUMBA_NUM_THREADS="1")
    # the first run may compile numba's kernels (a fresh clone has no cache): the compiler's
    # memory is no part of the run's, so the peak is that of the second, cached run
    status, text, _ = peak_rss_bytes(cmd, env=env)
    assert status == 0, text
    cmd[-1] = str(tmp_path / "run2")
    status, text, peak = peak_rss_bytes(cmd, env=env)
    assert status == 0, text
    estimate = memory.run_estimate(config(**options), ranks=1)["bytes"]
    low, high = RATIO_RANGE
    assert low <= estimate / peak <= high, (estimate / 1e6, peak / 1e6)


def test_items_scale_with_the_ranks_and_the_sizes():
    """The sized items are shared by the ranks, the base is not; the pairs grow with the density."""
    one = memory.estimate_items(n_blobs=10**6, n_bodies=10**4, L=100.0, grid=200, support=11, r_c=4.0)
    two = memory.estimate_items(
        n_blobs=10**6, n_bodies=10**4, L=100.0, grid=200, support=11, r_c=4.0, ranks=2
    )
    assert two["base"] == one["base"] and two["bodies"] == one["bodies"]
    assert two["blobs"] == pytest.approx(one["blobs"] / 2) and two["pairs"] == pytest.approx(one["pairs"] / 2)
    assert one["grid"] / 2 < two["grid"] < one["grid"]  # half the planes plus the ghost planes
    denser = memory.estimate_items(n_blobs=2 * 10**6, n_bodies=10**4, L=100.0, grid=200, support=11, r_c=4.0)
    assert denser["pairs"] == pytest.approx(4 * one["pairs"])  # N rho
    free = memory.estimate_items(n_blobs=10**6, n_bodies=10**4)
    assert free["pairs"] == free["grid"] == free["ewald_setup"] == 0.0
    assert memory.peak_of(one) == pytest.approx(
        one["base"] + one["bodies"] + one["blobs"] + one["pairs"] + one["grid"]
    )
    small = memory.estimate_items(n_blobs=100, n_bodies=2, L=10.0, grid=32, support=7, r_c=3.0)
    assert memory.peak_of(small) == pytest.approx(small["base"] + small["bodies"] + small["ewald_setup"])


#: 2 ranks in ./rmb.sh slow: the refusal on 2 ranks sharing a node is
#: test_the_node_memory_is_shared_among_its_ranks.
@pytest.mark.parametrize("n", [1, pytest.param(2, marks=[pytest.mark.mpi, pytest.mark.slow])])
def test_a_run_that_cannot_fit_is_refused_at_once(tmp_path, n):
    """sphere42:200000 at phi 0.1: one line naming the estimate and the memory, exit 2, no folder."""
    out = tmp_path / "huge"
    t0 = time.time()
    proc = run_pyrmb(HUGE + ["-rmb_output", str(out)], n=n, timeout=REFUSAL_TIMEOUT)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("pyrmb run: error:")]
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(errors) == 1 and REFUSAL.match(errors[0]), proc.stderr
    assert "Traceback" not in proc.stderr and "MPI_ABORT" not in proc.stderr, proc.stderr
    need, available = (float(x) for x in REFUSAL.match(errors[0]).groups()[:2])
    assert need > 50 and available < need  # about 130 GB on one rank, half of it on two
    assert REFUSAL.match(errors[0]).group(5) == str(n)  # the node's ranks share its memory
    assert re.match(
        r"use fewer bodies \(about \d+ fit\) or more ranks on more nodes", REFUSAL.match(errors[0]).group(6)
    )
    assert not out.exists()
    assert time.time() - t0 < REFUSAL_TIMEOUT


def test_a_fake_small_memory_refuses_a_small_run(monkeypatch):
    """PYRMB_MEMORY_AVAILABLE_MB below the estimate: the UserError names both; above it: no error."""
    c = config(shapes="sphere42:8", phi=0.1, mobility="periodic", ewald_tol=1e-3)
    need = memory.run_estimate(c, ranks=1)["bytes"]
    monkeypatch.setenv(memory.MEMORY_VARIABLE, f"{0.5 * need / 1e6:.0f}")
    with pytest.raises(UserError) as info:
        memory.check_memory(MPI.COMM_WORLD, c)
    text = str(info.value)
    assert (
        f"{need / 1e9:.3g} GB per rank" in text
        and f"{0.5 * need / 1e9:.3g} GB are available per rank" in text
    )
    assert memory.MEMORY_VARIABLE in text
    monkeypatch.setenv(memory.MEMORY_VARIABLE, f"{2 * need / 1e6:.0f}")
    assert memory.check_memory(MPI.COMM_WORLD, c)["bytes"] == need
    for bad in ("lots", "-5", "0", "nan"):
        monkeypatch.setenv(memory.MEMORY_VARIABLE, bad)
        with pytest.raises(UserError, match=memory.MEMORY_VARIABLE):
            memory.check_memory(MPI.COMM_WORLD, c)


@pytest.mark.mpi
def test_the_node_memory_is_shared_among_its_ranks(tmp_path, monkeypatch):
    """Memory for one small rank but not for two: 2 ranks on this node are refused, each named."""
    c = config(shapes="sphere42:8", phi=0.1, mobility="periodic", ewald_tol=1e-3)
    need = memory.run_estimate(c, ranks=2)["bytes"]
    node_mb = 1.5 * need / 1e6  # fits one rank, not two
    monkeypatch.setenv(memory.MEMORY_VARIABLE, f"{node_mb:.0f}")
    args = [
        "run",
        "-rmb_shapes",
        "sphere42:8",
        "-rmb_phi",
        "0.1",
        "-rmb_ewald_tol",
        "1e-3",
        "-rmb_steps",
        "1",
    ]
    proc = run_pyrmb(args + ["-rmb_output", str(tmp_path / "o")], n=2, timeout=120)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("pyrmb run: error:")]
    assert proc.returncode == 2 and len(errors) == 1, proc.stderr
    match = REFUSAL.match(errors[0])
    assert match and match.group(5) == "2", errors
    assert "run fewer ranks on the node" in match.group(6)  # even the base of two ranks does not fit
    per_rank = float(match.group(2)) * (1e3 if match.group(3) == "GB" else 1.0)  # MB
    assert per_rank == pytest.approx(node_mb / 2, rel=0.01)
    assert not (tmp_path / "o").exists()


@pytest.fixture
def progress_on(capsys):
    """The run's logging with the set-up progress lines switched on (as before_setup does)."""
    logger = log.configure("run", rank=0)
    logger.setLevel(log.PROGRESS)
    yield capsys
    logger.setLevel("INFO")


def setup_lines(text):
    return [ln for ln in text.splitlines() if ln.startswith("# set-up:")]


def test_a_large_system_reports_its_set_up_stages(progress_on, monkeypatch):
    """More than LARGE_BODIES bodies: the Monte Carlo and the backend and problem each get lines."""
    monkeypatch.setattr(montecarlo, "SLOW_STAGE_SECONDS", 0.0)  # a sweep-count line per chunk
    c = config(shapes=f"sphere42:{log.LARGE_BODIES + 1}", phi=0.05, mobility="free", mc_sweeps=2)
    conf, L, _ = initial_configuration(c)
    system = System(MPI.COMM_SELF, c, conf, L)
    system.problem  # backend and problem built
    lines = setup_lines(progress_on.readouterr().out)
    system.destroy()
    assert any(f"Monte Carlo of {log.LARGE_BODIES + 1} bodies" in ln and "2 sweeps" in ln for ln in lines), (
        lines
    )
    assert any("Monte Carlo done in" in ln for ln in lines), lines
    counts = [
        int(m.group(1))
        for m in map(re.compile(r".*Monte Carlo: (\d+) sweeps of 1001 bodies").match, lines)
        if m
    ]
    assert counts and counts == sorted(counts) and counts[-1] == 2, lines
    assert any("mobility backend ready" in ln for ln in lines), lines
    assert any("mobility problem ready" in ln for ln in lines), lines


def test_the_first_solve_reports_its_start_and_end(progress_on):
    """The KSP monitor of a large system's problem: a line at the first solve's start and end."""
    monitor = _FirstSolveLines()
    for its in (0, 1, 2, 3, 0, 1, 0):  # two solves and the start of a third
        monitor(None, its, 1.0)
    lines = setup_lines(progress_on.readouterr().out)
    assert len(lines) == 2 and lines[0].startswith("# set-up: first solve started"), lines
    assert lines[1].startswith("# set-up: first solve done: 3 iterations"), lines


def test_a_small_system_prints_no_set_up_lines(progress_on):
    """A small default-sized run prints nothing new (its stages take well under SLOW_STAGE_SECONDS)."""
    c = config(shapes="sphere42:27", phi=0.1, mobility="periodic", ewald_tol=1e-4)
    conf, L, _ = initial_configuration(c)
    system = System(MPI.COMM_SELF, c, conf, L)
    system.problem
    system.destroy()
    assert setup_lines(progress_on.readouterr().out) == []


def test_quiet_switches_the_set_up_lines_off(capsys, monkeypatch):
    """before_setup lowers the level to PROGRESS, and with -rmb_quiet leaves it."""
    logger = log.configure("run", rank=0)
    monkeypatch.setenv(memory.MEMORY_VARIABLE, "1e9")
    try:
        memory.before_setup(MPI.COMM_WORLD, config(shapes="sphere42:2", phi=0.01, mobility="free", quiet=1))
        assert not logger.isEnabledFor(log.PROGRESS)
        memory.before_setup(MPI.COMM_WORLD, config(shapes="sphere42:2", phi=0.01, mobility="free"))
        assert logger.isEnabledFor(log.PROGRESS)
    finally:
        logger.setLevel("INFO")
    big = config(shapes=f"sphere42:{log.LARGE_BODIES + 1}", phi=0.05, mobility="free")
    try:
        memory.before_setup(MPI.COMM_WORLD, big)
        assert setup_lines(capsys.readouterr().out)[0].startswith("# set-up: estimated peak memory")
    finally:
        logger.setLevel("INFO")


def test_options_without_a_system_are_left_to_the_run(monkeypatch):
    """Bad shapes or no box: no estimate and no error here (the run's own checks report them)."""
    monkeypatch.setenv(memory.MEMORY_VARIABLE, "1")
    for c in (config(shapes="nosuchshape:3", phi=0.1), config(shapes="sphere42:3")):
        assert memory.check_memory(MPI.COMM_WORLD, c) is None
