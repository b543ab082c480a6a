"""Study: body blocks with the close pairs of bodies inverted together (one rank only).

``PairBlockPC`` is BodyBlockPC except that bodies closer than PAIR_DISTANCE (centres, units of R)
are matched in pairs (greedy, closest first), and each pair's free-space two-body saddle block
is inverted exactly: lambda = M2^-1 (s + K2 U), U = -N2 (g + K2^T M2^-1 s), N2 = (K2^T M2^-1 K2)^-1.
The question: does the near-field coupling of close pairs limit the body-block iterations?

    PYTHONPATH=studies/precond python -m pyrmb tune ... -rmb_tune_presets body_block,studies/precond/pair.opts
"""

import os

import numpy as np
import scipy.linalg

from pyrmb.preconditioners import _ProblemPC
from pyrmb.rpy import rpy_matrix
from pyrmb.shapes import body_kinematics

PAIR_DISTANCE = float(os.environ.get("PAIR_DISTANCE", "2.4"))


class PairBlockPC(_ProblemPC):
    def __init__(self):
        super().__init__()
        self._q = None

    def _rebuild(self):
        p = self.problem
        lay = p.layout
        L = getattr(p.backend, "L", 0.0)
        q = p.q
        m = len(q)
        d = q[:, None, :] - q[None, :, :]
        if L > 0:
            d -= L * np.rint(d / L)
        dist = np.linalg.norm(d, axis=2)
        iu = np.triu_indices(m, 1)
        order = np.argsort(dist[iu])
        used = np.zeros(m, bool)
        self.pairs = []
        starts = lay.body_blob_offsets
        for k in order:
            a, b = iu[0][k], iu[1][k]
            if dist[a, b] >= PAIR_DISTANCE:
                break
            if used[a] or used[b]:
                continue
            used[a] = used[b] = True
            ia = np.arange(starts[a], starts[a + 1])
            ib = np.arange(starts[b], starts[b + 1])
            ra = p.r[ia]
            qb = q[a] - d[a, b]  # body b at its minimum image next to a
            rb = p.r[ib] + (qb - q[b])
            r2 = np.vstack([ra, rb])
            M2 = rpy_matrix(r2, np.r_[lay.blob_radius[ia], lay.blob_radius[ib]], p.backend.eta)
            K2 = np.zeros((3 * len(r2), 12))
            K2[: 3 * len(ia), :6] = body_kinematics(ra - q[a])
            K2[3 * len(ia) :, 6:] = body_kinematics(rb - qb)
            c = scipy.linalg.cho_factor(M2)
            W2 = scipy.linalg.cho_solve(c, K2)
            N2 = np.linalg.inv(K2.T @ W2)
            self.pairs.append((a, b, np.r_[ia, ib], c, W2, N2))
        self.n_paired = int(used.sum())
        self._q = p.q

    def apply(self, pc, x, y):
        if self._q is not self.problem.q:
            self._rebuild()
        s, g = self.problem.split(x, readonly=True)
        lam, U = self.problem.split(y)
        self.problem.body_block_inverse(s, g, lam, U)
        for a, b, idx, c, W2, N2 in self.pairs:
            sp = s[idx].ravel()
            gp = np.r_[g[a], g[b]]
            Up = -N2 @ (gp + W2.T @ sp)
            lp = scipy.linalg.cho_solve(c, sp) + W2 @ Up
            lam[idx] = lp.reshape(-1, 3)
            U[a], U[b] = Up[:6], Up[6:]

    def view(self, pc, viewer):
        viewer.printfASCII(f"  study: body blocks with close pairs (< {PAIR_DISTANCE} R) inverted together\n")
