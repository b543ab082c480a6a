"""The children the tests start: an mpirun from an MPI-initialised test process runs its ranks.

A test process that has imported petsc4py.PETSc is an MPI singleton, whose variables
(OMPI_COMMAND, OMPI_MCA_ess, PMIX_*, ...) are in its C environment; a pytest-xdist worker
also has its controller's in os.environ. ``conftest.child_env`` removes them and keeps the
set-up's (docs/performance.md#the-test-suites).
"""

import os
import subprocess
import sys

import pytest
from petsc4py import PETSc  # noqa: F401 (MPI_Init: this process is a singleton)

from conftest import child_env
from helpers import MPIRUN

#: Rank 0 prints the number of ranks of its world.
SIZE_OF_WORLD = [sys.executable, "-c", "from mpi4py import MPI; w = MPI.COMM_WORLD; w.rank or print(w.size)"]


def singleton_variables():
    """The OMPI_* and PMIX_* variables of this process's C environment (a child's view of it)."""
    out = subprocess.run(["env", "-0"], capture_output=True, text=True, check=True).stdout
    pairs = (item.split("=", 1) for item in out.split("\0") if "=" in item)
    return {k: v for k, v in pairs if k.startswith(("OMPI_", "PMIX_"))}


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
def test_mpirun_runs_its_ranks_with_child_env_where_a_worker_would_fail(monkeypatch):
    """With the singleton's variables in os.environ (as in an xdist worker) mpirun fails; child_env's runs."""
    inherited = singleton_variables()
    assert "OMPI_MCA_ess" in inherited and any(k.startswith("PMIX_") for k in inherited), inherited
    for k, v in inherited.items():
        monkeypatch.setenv(k, v)
    cmd = [MPIRUN, "-n", "2", *SIZE_OF_WORLD]
    # what every launcher did before child_env: an mpirun that exits 1 without a word
    raw = subprocess.run(cmd, env=dict(os.environ), capture_output=True, text=True, timeout=120)
    assert raw.returncode != 0, raw.stdout
    env = child_env(NUMBA_NUM_THREADS="1")
    assert not {"OMPI_MCA_ess", "OMPI_COMMAND", "PMIX_RANK", "PMIX_NAMESPACE"} & set(env)
    for kept in ("OMPI_MCA_rmaps_base_oversubscribe", "OMPI_ALLOW_RUN_AS_ROOT"):
        assert env.get(kept) == os.environ.get(kept), kept  # the set-up's (rmb.sh) stay
    assert env["NUMBA_NUM_THREADS"] == "1"
    clean = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert clean.returncode == 0 and clean.stdout.split() == ["2"], clean.stdout + clean.stderr
