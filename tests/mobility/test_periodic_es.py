"""The ES spreading window (-rmb_ewald_window es) against the classical Ewald reference.

Error of M F below the tolerance at 1e-3, 1e-4, 1e-6 and 1e-9 (tests/mobility/ewald_reference.py), the
window's transform against adaptive quadrature, interpolation the adjoint of spreading, M
symmetric positive definite, and the same M F on 1, 2 and 4 ranks (docs/numerics.md#es-window).

Run under mpirun as a script (``python test_periodic_es.py OUT.npy``) it saves the products of
``mpi_products`` on rank 0.
"""

import dataclasses
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from scipy.integrate import quad

sys.path.insert(0, str(Path(__file__).parent))
from test_periodic_reference import CASES, cloud, product, reference, rel  # noqa: E402

from pyrmb.mobility.periodic import PeriodicRPY

from pyrmb.mobility.periodic import gridding  # noqa: E402
from pyrmb.mobility.periodic.es_window import es_candidates, es_fourier, es_weights  # noqa: E402
from pyrmb.mobility.periodic.parameters import _kcut_s, choose_parameters, next_smooth  # noqa: E402

MPIRUN = shutil.which("mpirun")
TOLS = (1e-3, 1e-4, 1e-6, 1e-9)


@pytest.mark.parametrize("tol", TOLS)
@pytest.mark.parametrize("case", ["equal", "unequal"])
def test_es_cloud_against_ewald_reference(case, tol):
    N, L, radii = CASES[case]
    x, f, a = cloud(N, L, radii, N)
    u, b = product(L, radii, x, f, a, tol=tol, window="es")
    assert b.params.window == "es" and b.params.eta_g == 0.0
    assert rel(u, reference(case)) < tol


@pytest.mark.parametrize("tol", TOLS)
@pytest.mark.parametrize("case", ["equal", "unequal"])
def test_every_es_candidate_against_ewald_reference(case, tol):
    """Each candidate support (the cost model picks one by blob count) meets the tolerance."""
    N, L, radii = CASES[case]
    x, f, a = cloud(N, L, radii, N)
    p0, s = choose_parameters(L, radii, tol, N, window="es"), _kcut_s(tol)
    for w, beta, u in es_candidates(tol, s):
        M = max(next_smooth(u * 2.0 * p0.xi * s * L / math.pi + 2.0), 8)
        p = dataclasses.replace(p0, P=w, beta=beta, u=u, M=M)
        b = PeriodicRPY(MPI.COMM_WORLD, L, radii, tol=tol, params=p, window="es")
        b.update(x, a)
        assert rel(b.apply(f), reference(case)) < tol, (w, beta, u)
        b.destroy()


@pytest.mark.parametrize("tol", TOLS)
def test_es_transform_against_adaptive_quadrature(tol):
    """Phi_1(y) = 2 int_0^1 exp(beta (sqrt(1 - z^2) - 1)) cos(y z) dz on the grid's band (y <= pi w/2)."""
    for w, beta, _ in es_candidates(tol, _kcut_s(tol)):
        y = np.linspace(0.0, math.pi * w / 2.0, 7)
        got = es_fourier(y, w, beta)
        fine = es_fourier(y, w, beta, factor=2)
        ref = [
            2.0
            * quad(
                lambda z, t=t: math.exp(beta * (math.sqrt(1.0 - z * z) - 1.0)) * math.cos(t * z),
                0,
                1,
                epsabs=0.0,
                epsrel=1e-13,
                limit=400,
                points=(0.5, 0.9, 0.99),  # unsplit, w = 6, beta = 12 stopped at 4.5e-12 (roundoff)
            )[0]
            for t in y
        ]
        # converged to rounding relative to Phi_1(0) (the band edge cancels: Phi_1 is small there)
        assert np.max(np.abs(got - fine)) < 1e-13 * fine[0]
        assert np.max(np.abs(got - ref)) < 1e-12 * fine[0]
        assert np.all(got > 0.0)  # the deconvolution divides by it


@pytest.mark.parametrize("w, beta", [(6, 10.2), (7, 13.3)])
def test_es_interpolation_is_adjoint_of_spreading(w, beta):
    """<J G, f> = h^3 <G, S f> to rounding (J = interpolation, S = spreading), odd and even w."""
    rng = np.random.default_rng(3)
    L, M, n = 3.0, 20, 60
    x = rng.uniform(-L, 2 * L, (n, 3))
    f = rng.standard_normal((n, 3))
    wt, idx, centre = es_weights(x, L, M, w, beta)
    sp = np.zeros(n, dtype=np.int64)
    order, bstart = gridding.colour_blocks(centre, M, w, gridding.node_key(idx, w))
    grid = np.zeros((1, M, M, M, 3))
    gridding.spread(order, bstart, wt, idx, sp, f, grid)
    G = rng.standard_normal(grid.shape)
    Jg = gridding.interpolate(order, wt, idx, sp, G, L / M)
    lhs, rhs = np.vdot(Jg, f), (L / M) ** 3 * np.vdot(G, grid)
    assert abs(lhs - rhs) < 1e-13 * np.linalg.norm(Jg) * np.linalg.norm(f)
    # each blob's weights are the window at its w nearest nodes: the peak is 1 at the blob
    assert np.all(wt.max(axis=2) <= 1.0) and np.all(wt.max(axis=2) > math.exp(-beta / 8))


def test_es_mobility_symmetric_positive_definite():
    L, radii = 3.0, [0.25, 0.15]
    x, _, a = cloud(24, L, radii, 5)
    b = PeriodicRPY(MPI.COMM_WORLD, L, radii, tol=1e-4, window="es")
    b.update(x, a)
    n = 3 * x.shape[0]
    Mm = np.column_stack([b.apply(e.reshape(-1, 3)).ravel() for e in np.eye(n)])
    assert np.max(np.abs(Mm - Mm.T)) < 1e-12 * np.max(np.abs(Mm))
    assert np.linalg.eigvalsh(0.5 * (Mm + Mm.T)).min() > 0.0


def test_es_recipe_honours_window_choice_and_grid():
    p = choose_parameters(6.0, [0.25], 1e-4, 2000, window="es")
    q = choose_parameters(6.0, [0.25], 1e-4, 2000)
    assert (p.window, q.window) == ("es", "gaussian")
    assert p.P < q.P  # the point of the window: a narrower support at the same tolerance
    assert math.pi * p.M / p.L >= p.u * 2.0 * p.xi * _kcut_s(1e-4)
    assert "ES window" in PeriodicRPY(MPI.COMM_WORLD, 6.0, [0.25], tol=1e-4, window="es", n_blobs=9).view()


def mpi_products(comm):
    """The products M f of fixed clouds with the ES window (distributed, replicated; odd, even w)."""
    out = []
    for layout, tol, N, L in (
        # w = 6 (even; the recipe aimed at the tolerance takes the odd w = 5 at 1e-3)
        ("distributed", 1e-4, 300, 5.0),
        ("replicated", 1e-4, 300, 5.0),
        ("distributed", 1e-6, 300, 5.0),
    ):
        x, f, a = cloud(N, L, [0.2435531, 0.1746], 7)
        cuts = {1: [0, N], 2: [0, N // 3, N], 4: [0, N // 4, 2 * N // 3, N, N]}[comm.size]
        lo, hi = cuts[comm.rank], cuts[comm.rank + 1]
        b = PeriodicRPY(comm, L, [0.2435531, 0.1746], tol=tol, xi=2.0, grid=layout, window="es")
        b.update(x[lo:hi], a[lo:hi])
        u = b.apply(f[lo:hi])
        us = comm.gather(u, root=0)
        out.append(np.vstack(us) if comm.rank == 0 else None)
        out.append(b.params.P)
        b.destroy()
    return out


#: 2 ranks in the default suite, 4 (oversubscribed on the 2-core machines) in the slow one.
RANK_COUNTS = [2, pytest.param(4, marks=pytest.mark.slow)]


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
@pytest.mark.parametrize("n", RANK_COUNTS)
def test_es_ranks_agree(tmp_path, n):
    ref = mpi_products(MPI.COMM_SELF)
    assert ref[1] % 2 == 0 and ref[5] % 2 == 1  # even (ghosts w/2) and odd supports
    assert rel(ref[0], ref[2]) < 1e-12
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    out = tmp_path / f"u_{n}.npy"
    cmd = [MPIRUN, "-n", str(n), sys.executable, __file__, str(out)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    got = np.load(out)
    for i, u in enumerate(got):
        assert rel(u, ref[2 * i]) < 1e-12, (n, i)


if __name__ == "__main__":
    res = mpi_products(MPI.COMM_WORLD)
    if MPI.COMM_WORLD.rank == 0:
        np.save(sys.argv[1], np.stack(res[0::2]))


@pytest.mark.slow
def test_es_run_restart_equals_uninterrupted(tmp_path):
    """A run with -rmb_ewald_window es restarted at step 6 equals the uninterrupted run.

    Slow: the default suite checks the ES window's restart bit for bit in
    tests/cli/test_reliability_restart.py::test_restart_keeps_the_checkpoints_integrator_and_window.
    """
    from helpers import BASE, assert_same_frames, frames

    from conftest import run_pyrmb

    def run(folder, steps, extra=()):
        args = BASE + ["-rmb_ewald_window", "es", "-rmb_output", str(folder), "-rmb_steps", str(steps)]
        return run_pyrmb(args + ["-rmb_checkpoint_every", "4", *extra], check=True)

    run(tmp_path / "ref", 12)
    run(tmp_path / "cut", 6)
    run(tmp_path / "cut", 12, extra=["-rmb_restart"])
    assert_same_frames(frames(tmp_path / "ref"), frames(tmp_path / "cut"), rtol=1e-12)
