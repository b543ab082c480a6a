"""Study: body blocks with the close pairs of bodies inverted together (one rank only).

``PairBlockPC`` is BodyBlockPC except that bodies closer than PAIR_DISTANCE (centres, units of R)
are matched in pairs (greedy, closest first), and each pair's free-space two-body saddle block
is inverted exactly: lambda = M2^-1 (s + K2 U), U = -N2 (g + K2^T M2^-1 s), N2 = (K2^T M2^-1 K2)^-1.
The question: does the near-field coupling of close pairs limit the body-block iterations?
(Each body is in one pair at most; ``clusterpc.ClusterPC`` takes all neighbours,
docs/numerics.md#what-limits-the-body-block-iterations.)

    PYTHONPATH=studies/precond python -m pyrmb tune ... -rmb_tune_presets body_block,studies/precond/pair.opts

``NearFieldPC`` and ``group_block`` are shared with ``clusterpc``.
"""

import os

import numpy as np
import scipy.linalg

from pyrmb.solve.preconditioners import _ProblemPC
from pyrmb.mobility.rpy import rpy_matrix
from pyrmb.bodies.shapes import body_kinematics

PAIR_DISTANCE = float(os.environ.get("PAIR_DISTANCE", "2.4"))


def centre_geometry(p):
    """Centre differences d (m, m, 3) at the minimum image and distances (m, m) of problem p's bodies."""
    L = getattr(p.backend, "L", 0.0)
    d = p.q[:, None, :] - p.q[None, :, :]
    if L > 0:
        d -= L * np.rint(d / L)
    return d, np.linalg.norm(d, axis=2)


def group_block(p, bodies, d):
    """The free-space saddle block of a group of bodies, each at its minimum image next to the first.

    Returns (blob indices, Cholesky factor of M, W = M^-1 K, N = (K^T W)^-1): then
    U = -N (g + W^T s) and lambda = M^-1 s + W U solve the group's block.
    """
    a, starts = bodies[0], p.layout.body_blob_offsets
    idx, rs, Ks = [], [], []
    for b in bodies:
        ib = np.arange(starts[b], starts[b + 1])
        qb = p.q[a] - d[a, b]  # body b at its minimum image next to a
        rb = p.r[ib] + (qb - p.q[b])
        idx.append(ib)
        rs.append(rb)
        Ks.append(body_kinematics(rb - qb))
    idx = np.concatenate(idx)
    c = scipy.linalg.cho_factor(rpy_matrix(np.vstack(rs), p.layout.blob_radius[idx], p.backend.eta))
    W = scipy.linalg.cho_solve(c, scipy.linalg.block_diag(*Ks))
    N = np.linalg.inv(scipy.linalg.block_diag(*Ks).T @ W)
    return idx, c, W, N


def solve_group(block, s, g, bodies):
    """(lambda, U) of a group block (``group_block``) for the residual parts s (blobs), g (bodies)."""
    idx, c, W, N = block
    sc = s[idx].ravel()
    U = -N @ (g[bodies].ravel() + W.T @ sc)
    return scipy.linalg.cho_solve(c, sc) + W @ U, U


class NearFieldPC(_ProblemPC):
    """Body blocks, then ``correct`` from dense blocks made by ``rebuild`` at each configuration."""

    def __init__(self):
        super().__init__()
        self._q = None

    def apply(self, pc, x, y):
        if self._q is not self.problem.q:
            self.rebuild(self.problem)
            self._q = self.problem.q
        s, g = self.problem.split(x, readonly=True)
        lam, U = self.problem.split(y)
        self.problem.body_block_inverse(s, g, lam, U)
        self.correct(s, g, lam, U)


class PairBlockPC(NearFieldPC):
    def rebuild(self, p):
        d, dist = centre_geometry(p)
        iu = np.triu_indices(len(p.q), 1)
        used = np.zeros(len(p.q), bool)
        self.pairs = []
        for k in np.argsort(dist[iu]):
            a, b = iu[0][k], iu[1][k]
            if dist[a, b] >= PAIR_DISTANCE:
                break
            if used[a] or used[b]:
                continue
            used[a] = used[b] = True
            self.pairs.append((np.array([a, b]), group_block(p, [a, b], d)))
        self.n_paired = int(used.sum())

    def correct(self, s, g, lam, U):
        for bodies, block in self.pairs:
            lp, Up = solve_group(block, s, g, bodies)
            lam[block[0]] = lp.reshape(-1, 3)
            U[bodies] = Up.reshape(-1, 6)

    def view(self, pc, viewer):
        viewer.printfASCII(f"  study: body blocks with close pairs (< {PAIR_DISTANCE} R) inverted together\n")
