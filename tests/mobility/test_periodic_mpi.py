"""The periodic product M f is the same on 1, 2 and 4 ranks.

1, 2 and 4 ranks give the same M f (to 1e-12 relative), for both grid layouts, with and
without real-space halos.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).parent))
import periodic_mpi_script  # noqa: E402
from helpers import MPIRUN, mpirun_script  # noqa: E402

SCRIPT = Path(__file__).parent / "periodic_mpi_script.py"


def run(n, tmp):
    return mpirun_script(SCRIPT, n, tmp / f"u_{n}.npy")


#: 2 ranks in the default suite, 4 (oversubscribed on the 2-core machines) in the slow one.
RANK_COUNTS = [2, pytest.param(4, marks=pytest.mark.slow)]


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
@pytest.mark.parametrize("n", RANK_COUNTS)
def test_ranks_agree(tmp_path, n):
    periodic_mpi_script.main(tmp_path / "u_1.npy", MPI.COMM_SELF)
    ref = np.load(tmp_path / "u_1.npy")
    # rows: 400 blobs distributed, 400 replicated, 900 distributed with real-space halos
    parts = {"distributed": slice(0, 400), "replicated": slice(400, 800), "halo": slice(800, 1700)}
    r = ref[parts["replicated"]]
    assert np.linalg.norm(ref[parts["distributed"]] - r) / np.linalg.norm(r) < 1e-12
    u = run(n, tmp_path)
    for name, s in parts.items():
        base = r if name != "halo" else ref[s]
        assert np.linalg.norm(u[s] - base) / np.linalg.norm(base) < 1e-12, (n, name)
