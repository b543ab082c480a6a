"""Verlet skin of the real-space pair list.

Verlet skin of the real-space pair list (docs/numerics.md#real-space-pair-lists): a list kept
for moved blobs gives exactly (bitwise) the products of a fresh build, and those equal the
kernel summed pair by pair over the brute-force pair set.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from conftest import child_env
from helpers import fused_coefficients
from pyrmb.mobility.periodic import PeriodicRPY
from pyrmb.mobility.periodic.pairlist import NeighbourList
from pyrmb.mobility.periodic.realspace import RealSpaceTable

sys.path.insert(0, str(Path(__file__).parent))
import skin_mpi_script  # noqa: E402

SKIN_SCRIPT = Path(__file__).parent / "skin_mpi_script.py"
MPIRUN = shutil.which("mpirun")
L, RC, XI = 6.0, 1.1, 2.0
RADII = [0.2, 0.3]


def cloud(n=500, seed=4):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, L, (n, 3))
    x[:20, 0] = L - 1e-3  # next to a face: these cross it and wrap when moved
    s = rng.integers(0, 2, n)
    return x, s, rng


def moved(x, rng, step):
    """The positions x moved by less than `step` per blob, wrapped into [0, L)."""
    d = rng.standard_normal(x.shape)
    d *= step / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.0, 1.0, (len(x), 1))
    d[:20, 0] = np.abs(d[:20, 0])  # the blobs at the face leave the box
    y = x + d
    return y - L * np.floor(y / L)


def brute_velocity(x, s, f, tb):
    """Real-space velocities summed pair by pair, without a list.

    u_t = mu_self f_t + sum over pairs within r_c of F f_j + (G - F)/r^2 (r.f_j) r, with the
    coefficients evaluated pair by pair (no list).
    """
    d = x[:, None, :] - x[None, :, :]
    d -= L * np.rint(d / L)
    r2 = np.einsum("tjd,tjd->tj", d, d)
    np.fill_diagonal(r2, np.inf)
    u = tb.self_value[s][:, None] * f
    for t, j in zip(*np.nonzero(r2 < RC * RC)):
        F, D = fused_coefficients(tb, r2[t, j], s[t], s[j])
        u[t] += F * f[j] + D * (d[t, j] @ f[j]) * d[t, j]
    return u


def test_refreshed_list_equals_fresh_build_and_the_pairwise_kernel():
    x0, s, rng = cloud()
    tb = RealSpaceTable(RADII, XI, RC * 1.001)
    kept = NeighbourList(tb, L, RC, skin=0.3)
    assert kept.skin == 0.3 and kept.nc >= 3
    gid = np.arange(len(x0))
    kept.build(x0, gid, s, x0, s)
    f = rng.standard_normal(x0.shape)
    for _ in range(3):
        x1 = moved(x0, rng, 0.149)  # every blob by less than skin/2
        kept.refresh(x1, x1)
        fresh = NeighbourList(tb, L, RC, skin=0.3)
        fresh.build(x1, gid, s, x1, s)
        assert kept.n_pairs == fresh.n_pairs
        u = kept.apply(f, f)
        assert np.array_equal(u, fresh.apply(f, f))
        ref = brute_velocity(x1, s, f, tb)
        assert np.abs(u - ref).max() <= 1e-13 * np.abs(ref).max()


def test_backend_keeps_the_list_within_half_the_skin_and_rebuilds_beyond():
    x0, s, rng = cloud(800, 5)
    a = np.array(RADII)[s]
    kept = PeriodicRPY(MPI.COMM_SELF, L, RADII, tol=1e-5, xi=1.5 * XI)
    kept.update(x0, a)
    half = 0.5 * kept.nlist.skin
    assert half > 0.0 and kept.nlist.nc >= 3
    f = rng.standard_normal(x0.shape)
    for step, refreshes in ((0.9 * half, 1), (0.9 * half, 1), (1.1 * half, 0)):
        x1 = moved(x0, rng, step)
        x1[0] = x0[0] + [step, 0.0, 0.0]  # one blob at the full step
        x1 -= L * np.floor(x1 / L)
        before = kept.list_refreshes
        kept.update(x1, a)
        assert kept.list_refreshes - before == refreshes
        fresh = PeriodicRPY(MPI.COMM_SELF, L, RADII, tol=1e-5, xi=1.5 * XI, skin_over_rc=0.0)
        fresh.update(x1, a)
        assert kept.nlist.n_pairs == fresh.nlist.n_pairs
        assert np.array_equal(kept.apply(f), fresh.apply(f))
        fresh.destroy()
        if refreshes == 0:
            x0 = x1
    kept.destroy()


def test_a_common_translation_keeps_the_list_and_its_products():
    """All blobs settling together by several skins (plus small relative moves) keep the list.

    The pair vectors change only by the relative moves, so the kept list is refreshed, not
    rebuilt, and its products equal those of a fresh build bitwise.
    """
    x0, s, rng = cloud(800, 6)
    a = np.array(RADII)[s]
    kept = PeriodicRPY(MPI.COMM_SELF, L, RADII, tol=1e-5, xi=1.5 * XI)
    kept.update(x0, a)
    half = 0.5 * kept.nlist.skin
    f = rng.standard_normal(x0.shape)
    for k in (1, 2, 3):
        x1 = moved(x0, rng, 0.5 * half) + [0.3 * half, -0.2 * half, -3.0 * k * half]
        x1 -= L * np.floor(x1 / L)
        builds = kept.list_builds
        kept.update(x1, a)
        assert kept.list_builds == builds  # refreshed, though every blob moved by > 3 half skins
        fresh = PeriodicRPY(MPI.COMM_SELF, L, RADII, tol=1e-5, xi=1.5 * XI, skin_over_rc=0.0)
        fresh.update(x1, a)
        assert kept.nlist.n_pairs == fresh.nlist.n_pairs
        assert np.array_equal(kept.apply(f), fresh.apply(f))
        fresh.destroy()
    kept.destroy()


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
def test_kept_lists_with_halos_agree_across_ranks(tmp_path):
    """Kept pair lists with real-space halos agree across ranks.

    2 ranks with real-space halos keep the list of the build (its slab layout) while the
    blobs migrate between slabs: the products equal those of one rank to 1e-12 relative.
    """
    u1, counts1 = skin_mpi_script.run(MPI.COMM_SELF)
    assert counts1[:2] == [1, 3]
    out = tmp_path / "u2.npy"
    env = child_env(NUMBA_NUM_THREADS="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    res = subprocess.run(
        [MPIRUN, "-n", "2", sys.executable, str(SKIN_SCRIPT), str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    got = np.load(out)
    u2, counts2 = got[:-1], [int(c) for c in got[-1]]
    assert counts2 == [1, 3, 1]  # one build, three refreshes, halos
    assert np.linalg.norm(u2 - u1) / np.linalg.norm(u1) < 1e-12
