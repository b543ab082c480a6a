"""Study: body blocks plus a coarse space of per-body force-free modes (deflation, one rank).

The body-block preconditioned saddle operator A P^-1 = I + [E Q, .; 0, 0] acts on blob force
densities with no net force or torque on any body (docs/numerics.md#what-limits-the-body-block-iterations).
The question here: which coarse space of force-free blob forces removes its slow modes, and
how exact must its coarse matrix be?

Coarse space Z: for every body p and every velocity field u_k of MODES (polynomials of the blob
offset d = r - q_p: the five traceless strains, then the quadratic and cubic monomials), the body-block
response z = P^-1 (u_k on p's blobs, 0 elsewhere).  Its lambda part is force- and torque-free,
its U part the body's own rotation in the strain.  Per body the lambda parts are orthonormalised.

Preconditioner (deflation, "A-DEF2"): with E = Z^T A Z, A Z computed exactly (one mobility product
per column, so len(Z) products at every configuration) or from the near field only,

    c = E^-1 Z^T r,   y = Z c + P^-1 (r - (A Z) c).

    PYTHONPATH=studies/precond DEFLATION_MODES=strain python -m pyrmb tune -options_file runs/spheres.opts \
        -rmb_phi 0.1 -rmb_config studies/bench/states/sphere0.1.txt -rmb_allow_overlaps -mob_ksp_rtol 1e-6 \
        -rmb_tune_presets body_block,studies/precond/deflation.opts -rmb_tune_repeats 0 -rmb_tune_step 0

Environment variables:
- DEFLATION_MODES: "strain" (5 per body), "quad" (5 + 18 quadratic), "cubic" (+ 30 cubic), or
  "none"; the directions that are rigid motions on the body's blobs drop out.
- DEFLATION_NEAR: 0 (A Z exact) or d (A Z from the free-space couplings closer than d only).
- PAIR_DISTANCE, MU_LO, MU_HI: add the modes of every pair of bodies closer than PAIR_DISTANCE
  with eigenvalue outside [MU_LO, MU_HI] (the generalised eigenproblem of the pair, dense).
  PAIR_NO_U=1 leaves out their U part.  The shipped form of the pair modes, without the U part
  and with the symmetric threshold, is pyrmb.preconditioners.PairDeflationPC
  (solvers/body_pairs.opts).

Results: docs/numerics.md#coarse-spaces-of-force-free-body-modes.
"""

import itertools
import os
import time

import numpy as np
import scipy.linalg
import scipy.sparse

from pyrmb.preconditioners import _ProblemPC

DEFLATION_MODES = os.environ.get("DEFLATION_MODES", "strain")
#: Singular values of a body's mode block below this fraction of its largest are dropped.
RANK_TOL = 1e-6
#: 0: A Z exact (one product per column).  d > 0: A Z from the free-space self block and the
#: free-space blob couplings to the bodies whose centres are closer than d (minimum image) only.
DEFLATION_NEAR = float(os.environ.get("DEFLATION_NEAR", "0"))
#: Pairs of bodies closer than this (centres, minimum image) add their slow modes; 0: none.
PAIR_DISTANCE = float(os.environ.get("PAIR_DISTANCE", "0"))
#: A pair's modes with eigenvalue below MU_LO or above MU_HI are added.
MU_LO = float(os.environ.get("MU_LO", "0.5"))
MU_HI = float(os.environ.get("MU_HI", "1.6"))
#: Eigenvalues of the coarse matrix below this fraction of the largest are dropped (pseudo-inverse).
EIG_TOL = 1e-10


def _strains():
    """The five traceless symmetric 3x3 matrices of a linear strain (rows: u = E d)."""
    out = []
    for a, b in ((0, 1), (0, 2), (1, 2)):
        E = np.zeros((3, 3))
        E[a, b] = E[b, a] = 1.0
        out.append(E)
    out.append(np.diag([1.0, -1.0, 0.0]))
    out.append(np.diag([0.0, 1.0, -1.0]))
    return out


def mode_fields(d, which):
    """Incident velocity fields on blob offsets d (n,3): list of (n,3) arrays."""
    fields = [d @ E.T for E in _strains()]
    degree = {"strain": 1, "quad": 2, "cubic": 3}.get(which)
    if degree is None:
        raise ValueError(f"DEFLATION_MODES must be strain, quad or cubic, got {which!r}")
    for order in range(2, degree + 1):
        for powers in itertools.combinations_with_replacement(range(3), order):
            mono = np.prod(d[:, list(powers)], axis=1)
            for c in range(3):
                u = np.zeros_like(d)
                u[:, c] = mono
                fields.append(u)
    return fields


def _null_of_KT(r, q):
    """Orthonormal basis (3n, 3n - 6) of the blob forces on one body with no net force or torque."""
    from pyrmb.shapes import body_kinematics

    Kb = body_kinematics(r - q)
    Uk, _, _ = np.linalg.svd(Kb, full_matrices=True)
    return Kb, Uk[:, 6:]


class DeflationPC(_ProblemPC):
    def __init__(self):
        super().__init__()
        self._q = None

    # ------------------------------------------------------------- coarse columns
    def _polynomial_columns(self, p):
        """Sparse (n_rows, m) columns: per body, the body-block responses of MODES, orthonormal in lambda."""
        lay = p.layout
        n3 = 3 * lay.n_local_blobs
        d = p.r - p.q[lay.blob_body]
        fields = mode_fields(d, DEFLATION_MODES)
        k = len(fields)
        resp_l = np.empty((k, lay.n_local_blobs, 3))
        resp_U = np.empty((k, lay.n_local_bodies, 6))
        zero_g = np.zeros((lay.n_local_bodies, 6))
        for j, u in enumerate(fields):
            p.body_block_inverse(u, zero_g, resp_l[j], resp_U[j])
        rows, cols, vals, m = [], [], [], 0
        starts = lay.body_blob_offsets
        for b in range(lay.n_local_bodies):
            bi = slice(starts[b], starts[b + 1])
            Zl = resp_l[:, bi].reshape(k, -1).T
            Zu = resp_U[:, b].T
            # orthonormal in the lambda part (U follows linearly); directions whose lambda is
            # below RANK_TOL drop out: on a sphere |d|^2 is constant, so some quadratic fields
            # are rigid motions there, with lambda = 0
            _, sv, Vt = np.linalg.svd(Zl, full_matrices=False)
            keep = sv > RANK_TOL * sv[0]
            T = Vt[keep].T / sv[keep]
            Zb = np.vstack([Zl @ T, Zu @ T])
            idx = np.concatenate([np.arange(3 * starts[b], 3 * starts[b + 1]), n3 + 6 * b + np.arange(6)])
            rows.append(np.repeat(idx, Zb.shape[1]))
            cols.append(np.tile(m + np.arange(Zb.shape[1]), len(idx)))
            vals.append(Zb.ravel())
            m += Zb.shape[1]
        return rows, cols, vals, m

    def _pair_columns(self, p, m0):
        """Columns of the slow modes of every close pair of bodies (local generalised eigenproblems).

        For bodies a, b with centres closer than PAIR_DISTANCE: with Y the force-free blob forces
        of each body, (Y^T M2 Y) x = mu (Y^T blockdiag(M2) Y) x, M2 the two bodies' free-space
        blob mobility.  mu are the eigenvalues of the pair's body-block preconditioned operator;
        the modes with mu < MU_LO or mu > MU_HI give the columns z = (w, c / (1 - mu)), w = Y x,
        c = N K^T M_p^-1 M2 w per body (the eigenvector of P^-1 A of the pair).
        """
        from pairpc import centre_geometry
        from pyrmb.rpy import rpy_matrix

        lay, eta = p.layout, p.backend.eta
        n3 = 3 * lay.n_local_blobs
        starts = lay.body_blob_offsets
        d, dist = centre_geometry(p)
        rows, cols, vals, m = [], [], [], m0
        mus = []
        for a in range(lay.n_local_bodies):
            for b in range(a + 1, lay.n_local_bodies):
                if dist[a, b] >= PAIR_DISTANCE:
                    continue
                ia = np.arange(starts[a], starts[a + 1])
                ib = np.arange(starts[b], starts[b + 1])
                shift = p.q[a] - d[a, b] - p.q[b]  # body b at its image next to a
                rb = p.r[ib] + shift
                M2 = rpy_matrix(np.vstack([p.r[ia], rb]), lay.blob_radius[np.concatenate([ia, ib])], eta)
                na = 3 * len(ia)
                Ka, Ya = _null_of_KT(p.r[ia], p.q[a])
                Kb, Yb = _null_of_KT(rb, p.q[b] + shift)
                Y = scipy.linalg.block_diag(Ya, Yb)
                Mbd = M2.copy()
                Mbd[:na, na:] = 0.0
                Mbd[na:, :na] = 0.0
                mu, X = scipy.linalg.eigh(Y.T @ M2 @ Y, Y.T @ Mbd @ Y)
                mus.append(mu)
                sel = (mu < MU_LO) | (mu > MU_HI)
                if not sel.any():
                    continue
                W = Y @ X[:, sel]  # (3 na + 3 nb, s)
                MW = M2 @ W
                us = []
                for K, Mp, part in (
                    (Ka, M2[:na, :na], slice(0, na)),
                    (Kb, M2[na:, na:], slice(na, None)),
                ):
                    MinvK = np.linalg.solve(Mp, K)
                    c = np.linalg.solve(K.T @ MinvK, MinvK.T @ MW[part])  # (6, s)
                    us.append(c / (1.0 - mu[sel]) * (os.environ.get("PAIR_NO_U") != "1"))
                # normalise each column in its lambda part
                scale = 1.0 / np.linalg.norm(W, axis=0)
                Zc = np.vstack([W, us[0], us[1]]) * scale
                idx = np.concatenate(
                    [
                        np.arange(3 * starts[a], 3 * starts[a + 1]),
                        np.arange(3 * starts[b], 3 * starts[b + 1]),
                        n3 + 6 * a + np.arange(6),
                        n3 + 6 * b + np.arange(6),
                    ]
                )
                s_ = Zc.shape[1]
                rows.append(np.repeat(idx, s_))
                cols.append(np.tile(m + np.arange(s_), len(idx)))
                vals.append(Zc.ravel())
                m += s_
        n_pairs = len(mus)
        mus = np.concatenate(mus) if mus else np.zeros(0)
        print(
            f"# pairs < {PAIR_DISTANCE}: {n_pairs}, "
            f"eigenvalues {mus.min() if mus.size else 0:.3f} .. {mus.max() if mus.size else 0:.3f}, "
            f"{m - m0} outside [{MU_LO}, {MU_HI}]",
            flush=True,
        )
        return rows, cols, vals, m

    def rebuild(self, p):
        t0 = time.perf_counter()
        lay = p.layout
        n_rows = 3 * lay.n_local_blobs + 6 * lay.n_local_bodies
        rows, cols, vals, m = [], [], [], 0
        if DEFLATION_MODES != "none":
            rows, cols, vals, m = self._polynomial_columns(p)
        if PAIR_DISTANCE > 0:
            r2, c2, v2, m = self._pair_columns(p, m)
            rows, cols, vals = rows + r2, cols + c2, vals + v2
        self.Z = scipy.sparse.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, m)
        )
        self.AZ = self._near_AZ(p) if DEFLATION_NEAR > 0 else self._exact_AZ(p)  # (m, n_rows)
        E = np.asarray(self.Z.T @ self.AZ.T)
        E = 0.5 * (E + E.T)  # = W^T M W, symmetric up to the Ewald error
        ev, V = np.linalg.eigh(E)
        keep = ev > EIG_TOL * ev[-1]  # pseudo-inverse: overlapping pair columns can be dependent
        self.Einv = (V[:, keep] / ev[keep]) @ V[:, keep].T
        print(
            f"# DeflationPC: modes {DEFLATION_MODES}, pairs < {PAIR_DISTANCE}: {m} columns "
            f"(rank {int(keep.sum())}), near {DEFLATION_NEAR}, built in {time.perf_counter() - t0:.1f} s",
            flush=True,
        )

    def _exact_AZ(self, p):
        """A Z by one mobility product per column: (m, n_rows)."""
        x, y = p.x.duplicate(), p.x.duplicate()
        AZ = np.empty((self.Z.shape[1], self.Z.shape[0]))
        for j in range(self.Z.shape[1]):
            self._set(p, x, self.Z[:, j].toarray().ravel())
            p.nest.mult(x, y)
            AZ[j] = np.concatenate([a.ravel() for a in p.split(y, readonly=True)])
        return AZ

    @staticmethod
    def _set(p, vec, v):
        lam, U = p.split(vec)
        n3 = lam.size
        lam[:] = v[:n3].reshape(-1, 3)
        U[:] = v[n3:].reshape(-1, 6)

    def _near_AZ(self, p):
        """A Z with M replaced by its free-space blocks between bodies closer than DEFLATION_NEAR."""
        from pairpc import centre_geometry
        from pyrmb.rpy import rpy_apply, rpy_matrix
        from pyrmb.shapes import body_kinematics

        lay, eta = p.layout, p.backend.eta
        n3 = 3 * lay.n_local_blobs
        d, dist = centre_geometry(p)
        starts = lay.body_blob_offsets
        a_blob = lay.blob_radius
        m = self.Z.shape[1]
        AZ = np.zeros((m, self.Z.shape[0]))
        Zcsr = self.Z.tocsr()
        for b in range(lay.n_local_bodies):
            lrows = np.arange(3 * starts[b], 3 * starts[b + 1])
            urows = n3 + 6 * b + np.arange(6)
            sub = Zcsr[np.concatenate([lrows, urows])]
            used = np.unique(sub.indices)
            if used.size == 0:
                continue
            Zb = sub[:, used].toarray()  # (3 nb + 6, k) the columns' parts on body b
            nb = len(lrows) // 3
            lam, Ub = Zb[: 3 * nb].T, Zb[3 * nb :].T
            bi = np.arange(starts[b], starts[b + 1])
            Kb = body_kinematics(p.r[bi] - p.q[b])
            AZ[np.ix_(used, lrows)] += lam @ rpy_matrix(p.r[bi], a_blob[bi], eta).T - Ub @ Kb.T
            AZ[np.ix_(used, urows)] += -lam @ Kb
            for a in np.flatnonzero((dist[b] < DEFLATION_NEAR) & (np.arange(len(dist)) != b)):
                ia = np.arange(starts[a], starts[a + 1])
                ra = p.r[ia] + (p.q[b] - d[b, a] - p.q[a])  # body a at its image next to b
                rows_a = np.arange(3 * starts[a], 3 * starts[a + 1])
                for c, col in enumerate(used):
                    u = rpy_apply(ra, a_blob[ia], p.r[bi], a_blob[bi], lam[c].reshape(-1, 3), eta)
                    AZ[col, rows_a] += u.ravel()
        return AZ

    def apply(self, pc, x, y):
        p = self.problem
        if self._q is not p.q:
            self.rebuild(p)
            self._q = p.q
        s, g = p.split(x, readonly=True)
        r = np.concatenate([s.ravel(), g.ravel()])
        c = self.Einv @ (self.Z.T @ r)
        r2 = r - self.AZ.T @ c
        n3 = 3 * p.layout.n_local_blobs
        lam, U = p.split(y)
        p.body_block_inverse(r2[:n3], r2[n3:], lam, U)
        zc = self.Z @ c
        lam += zc[:n3].reshape(-1, 3)
        U += zc[n3:].reshape(-1, 6)

    def view(self, pc, viewer):
        viewer.printfASCII(
            f"  study: body blocks deflated by per-body {DEFLATION_MODES} modes and pair modes "
            f"(< {PAIR_DISTANCE})\n"
        )
