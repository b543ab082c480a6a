"""1, 2 and 4 ranks give the same M f (to 1e-12 relative), for both grid layouts."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).parent / "periodic_mpi_script.py"
MPIRUN = shutil.which("mpirun")


def run(n, layout, tmp):
    out = tmp / f"u_{n}_{layout}.npy"
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [MPIRUN, "-n", str(n), sys.executable, str(SCRIPT), str(out), layout]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return np.load(out)


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
def test_ranks_agree(tmp_path):
    ref = run(1, "replicated", tmp_path)
    for n in (1, 2, 4):
        for layout in ("distributed", "replicated"):
            if n == 1 and layout == "replicated":
                continue
            u = run(n, layout, tmp_path)
            assert np.linalg.norm(u - ref) / np.linalg.norm(ref) < 1e-12, (n, layout)
