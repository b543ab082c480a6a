"""The two readings of the paper's gravity force per particle.

-rmb_force_per: the two readings of the paper's 'gravity force per particle f = 1'
(docs/reproduction.md#which-reading-of-psi0-b-and-f).

Stokes flow is linear, so a force of n f on a body of n blobs with steric strength psi0 gives, in
units of R and t_s = R/U0, exactly the trajectory of the force f per body with strength psi0/n.
A wrong implementation (the option ignored, or the factor applied to the steric force or to one
species only) fails one of the assertions below.
"""

import numpy as np
import pytest

from conftest import run_pyrmb
from pyrmb import io as rmbio

N_BLOBS = 42  # sphere42
PSI0 = 0.011
# two spheres closer than the blob extent (2 x 1.135 R), so the steric force acts from step 0
CONFIG = "sphere42 0 0 0 1 0 0 0\nsphere42 2.15 0.3 0.2 0.9238795325112867 0 0.3826834323650898 0\n"
RUN = [
    "run",
    "-rmb_mobility",
    "free",
    "-rmb_dt",
    "0.05",
    "-rmb_steps",
    "6",
    "-rmb_quiet",
    "-rmb_checkpoint_every",
    "3",
    "-mob_ksp_rtol",
    "1e-10",
]


def run(tmp_path, name, *extra, n=1):
    cfg = tmp_path / "two.txt"
    cfg.write_text(CONFIG)
    out = tmp_path / name
    run_pyrmb(RUN + ["-rmb_config", str(cfg), "-rmb_output", str(out), *extra], n=n, timeout=300, check=True)
    return rmbio.read_trajectory(out)


#: 2 ranks in ./rmb.sh slow: the reading of -rmb_force_per is the same on every rank, and a
#: run's rank independence is checked by tests/cli/test_run.py::test_two_ranks_agree_and_restart.
@pytest.mark.parametrize("n", [1, pytest.param(2, marks=[pytest.mark.mpi, pytest.mark.slow])])
def test_force_per_blob_is_the_weaker_repulsion_in_units_of_t_s(tmp_path, n):
    blob = run(tmp_path, "blob", "-rmb_force_per", "blob", "-rmb_psi0", f"{PSI0!r}", n=n)
    body = run(tmp_path, "body", "-rmb_force_per", "body", "-rmb_psi0", f"{PSI0 / N_BLOBS!r}", n=n)
    paper = run(tmp_path, "paper", "-rmb_psi0", f"{PSI0!r}", n=n)  # default: per body
    assert np.isclose(blob.U0, N_BLOBS * body.U0, rtol=1e-12)
    assert np.isclose(blob.attrs["t_s"], body.attrs["t_s"] / N_BLOBS, rtol=1e-12)
    assert np.allclose(blob.time / blob.attrs["t_s"], body.time / body.attrs["t_s"], rtol=1e-12)
    assert np.allclose(blob.q, body.q, rtol=0, atol=1e-9)
    assert np.allclose(blob.theta, body.theta, rtol=0, atol=1e-9)
    assert np.allclose(blob.u / blob.U0, body.u / body.U0, rtol=0, atol=1e-8)
    # the steric force matters here: the paper's reading moves the pair apart measurably more
    sep = lambda t: np.linalg.norm(t.q[-1, 1] - t.q[-1, 0])
    assert sep(paper) - sep(body) > 1e-3
    assert "-rmb_force_per blob" in blob.attrs["options"]
