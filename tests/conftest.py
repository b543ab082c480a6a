"""Test set-up: PETSc is initialised once (no command-line options) before any test imports it."""

import os
import subprocess
import sys

import petsc4py

petsc4py.init([sys.argv[0]])

import pytest  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_pyrmb(args, n=1, timeout=300, cwd=None, check=False):
    """Run `python -m pyrmb ARGS` (under mpirun -n N if N > 1); returns CompletedProcess."""
    cmd = [sys.executable, "-m", "pyrmb"] + list(args)
    if n > 1:
        cmd = ["mpirun", "-n", str(n), "--oversubscribe"] + cmd
    env = dict(os.environ, NUMBA_NUM_THREADS="1" if n > 1 else os.environ.get("NUMBA_NUM_THREADS", "2"))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd or ROOT, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def solve_json(config, preset, n=1, L=None, rtol=1e-9):
    """``solve -rmb_config CONFIG -options_file PRESET`` (periodic, box L) on n ranks: its JSON record."""
    import json

    args = ["solve", "-rmb_mobility", "periodic", "-rmb_config", str(config), "-rmb_format", "json"]
    args += (["-rmb_L", str(L)] if L else []) + ["-options_file", preset, "-mob_ksp_rtol", str(rtol)]
    proc = run_pyrmb(args, n=n, check=True)
    return json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1])


@pytest.fixture
def pyrmb_cli():
    return run_pyrmb
