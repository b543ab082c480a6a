"""Test set-up: PETSc is initialised once (no command-line options) before any test imports it.

Every child process a test starts (mpirun, python) gets ``child_env()``: the environment without
the variables of this process's MPI singleton, which an mpirun refuses (exit 1, no message).
"""

import os
import subprocess
import sys

#: The Open MPI variables a child keeps: those rmb.sh sets (running as root, oversubscription
#: of the 2 cores, the shared-memory copy mechanism). Every other OMPI_* and PMIX_* variable
#: belongs to an MPI singleton (set by MPI_Init when a test process first imports petsc4py.PETSc).
KEPT_MPI_PREFIXES = ("OMPI_ALLOW_RUN_AS_ROOT", "OMPI_MCA_rmaps_base_oversubscribe", "OMPI_MCA_btl_vader")


def is_singleton_variable(name):
    """True if the environment variable ``name`` belongs to an MPI singleton, not to the set-up."""
    return name.startswith(("OMPI_", "PMIX_")) and not name.startswith(KEPT_MPI_PREFIXES)


def child_env(**overrides):
    """The environment of a child process (mpirun, python) that a test starts.

    This process's environment without the variables of an MPI singleton (OMPI_COMMAND,
    OMPI_MCA_ess, OMPI_APP_CTX_NUM_PROCS, PMIX_*, ...), then ``overrides``. The singleton's
    variables are in the C environment of a test process once it has imported petsc4py.PETSc,
    and a pytest-xdist worker inherits its controller's; an mpirun that sees them exits 1
    without a word (docs/performance.md#the-test-suites).
    """
    env = {k: v for k, v in os.environ.items() if not is_singleton_variable(k)}
    env.update(overrides)
    return env


# A pytest-xdist worker starts with its controller's singleton variables: removed (from the C
# environment too) before this process's own MPI_Init, so that it starts its own singleton.
if "PYTEST_XDIST_WORKER" in os.environ:
    for _name in [k for k in os.environ if is_singleton_variable(k)]:
        del os.environ[_name]

import petsc4py  # noqa: E402

petsc4py.init([sys.argv[0]])

import pytest  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_pyrmb(args, n=1, timeout=300, cwd=None, check=False):
    """Run `python -m pyrmb ARGS` (under mpirun -n N if N > 1); returns CompletedProcess."""
    cmd = [sys.executable, "-m", "pyrmb"] + list(args)
    if n > 1:
        cmd = ["mpirun", "-n", str(n), "--oversubscribe"] + cmd
    env = child_env(NUMBA_NUM_THREADS="1" if n > 1 else os.environ.get("NUMBA_NUM_THREADS", "2"))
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
