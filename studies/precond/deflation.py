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
- DEFLATION_FAR=1 (with DEFLATION_NEAR > 0): add the periodic far field of each column's
  force moments up to degree PROXY_DEGREE (1 or 2), carried by proxy points at PROXY_H times
  the largest blob offset.  The shipped form (columns without U part, proxies turning with the
  body) is pyrmb.solve.preconditioners.MultipoleDeflationPC (solvers/body_multipoles.opts).
- DEFLATION_ADDITIVE=1: the additive coarse correction y = Z E^-1 Z^T r + P^-1 r instead.
- PAIR_DISTANCE, MU_LO, MU_HI: add the modes of every pair of bodies closer than PAIR_DISTANCE
  with eigenvalue outside [MU_LO, MU_HI] (the generalised eigenproblem of the pair, dense).
  PAIR_NO_U=1 leaves out their U part.  The shipped form of the pair modes, without the U part
  and with the symmetric threshold, is pyrmb.solve.preconditioners.PairDeflationPC
  (solvers/body_pairs.opts).

Results: docs/numerics.md#coarse-spaces-of-force-free-body-modes.
"""

import os
import time

import numpy as np
import scipy.linalg
import scipy.sparse

from pyrmb.solve.multipole_deflation import moment_matrix, polynomial_fields, proxy_offsets
from pyrmb.solve.preconditioners import _ProblemPC

DEFLATION_MODES = os.environ.get("DEFLATION_MODES", "strain")
#: Singular values of a body's mode block below this fraction of its largest are dropped.
RANK_TOL = 1e-6
#: 0: A Z exact (one product per column).  d > 0: A Z from the free-space self block and the
#: free-space blob couplings to the bodies whose centres are closer than d (minimum image) only.
DEFLATION_NEAR = float(os.environ.get("DEFLATION_NEAR", "0"))
#: 1: add the periodic far field of every column's force dipole to the near A Z (proxies).
DEFLATION_FAR = os.environ.get("DEFLATION_FAR", "0") == "1"
#: Proxy offset h as a fraction of the largest blob offset of any body.
PROXY_H = float(os.environ.get("PROXY_H", "0.5"))
#: 1: additive coarse correction y = Z E^-1 Z^T r + P^-1 r (no A Z in the apply).
DEFLATION_ADDITIVE = os.environ.get("DEFLATION_ADDITIVE", "0") == "1"
#: Moments of the force carried by the proxies: 1 (dipoles, 6 proxies) or 2 (14 proxies).
PROXY_DEGREE = int(os.environ.get("PROXY_DEGREE", "1"))
#: Pairs of bodies closer than this (centres, minimum image) add their slow modes; 0: none.
PAIR_DISTANCE = float(os.environ.get("PAIR_DISTANCE", "0"))
#: A pair's modes with eigenvalue below MU_LO or above MU_HI are added.
MU_LO = float(os.environ.get("MU_LO", "0.5"))
MU_HI = float(os.environ.get("MU_HI", "1.6"))
#: Eigenvalues of the coarse matrix below this fraction of the largest are dropped (pseudo-inverse).
EIG_TOL = 1e-10


def mode_fields(d, which):
    """Incident velocity fields on blob offsets d (n,3): list of (n,3) arrays."""
    degree = {"strain": 1, "quad": 2, "cubic": 3}.get(which)
    if degree is None:
        raise ValueError(f"DEFLATION_MODES must be strain, quad or cubic, got {which!r}")
    F = polynomial_fields(d, degree)
    return [F[:, j].reshape(-1, 3) for j in range(F.shape[1])]


def _null_of_KT(r, q):
    """Orthonormal basis (3n, 3n - 6) of the blob forces on one body with no net force or torque."""
    from pyrmb.bodies.shapes import body_kinematics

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
        from pyrmb.mobility.rpy import rpy_matrix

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
        from pyrmb.mobility.rpy import rpy_block, rpy_matrix
        from pyrmb.bodies.shapes import body_kinematics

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
                AZ[np.ix_(used, rows_a)] += lam @ rpy_block(ra, a_blob[ia], p.r[bi], a_blob[bi], eta).T
        if DEFLATION_FAR:
            self._add_far_dipoles(p, AZ, Zcsr, d, dist)
        return AZ

    def _add_far_dipoles(self, p, AZ, Zcsr, d, dist):
        """Add to the near A Z the periodic far field of each column's low force moments (proxies).

        Every body b carries proxy points q_b + h o_p (PROXY_DEGREE 1: the six o_p = +-e_k;
        2: those and the eight cube corners (+-1, +-1, +-1)).  A blob force density lam on b is
        replaced by the proxy forces Pi_b lam of least norm with the same moments
        sum_i lam_i d_i^alpha, |alpha| <= PROXY_DEGREE (d_i the blob offsets).  The correction is
        Pi^T (C_per - C_near) Pi with C_per the periodic RPY mobility of all proxies (``BodyEwald``)
        and C_near its free-space part between the proxies of one body and of the body pairs closer
        than DEFLATION_NEAR, which the near A Z already has blob by blob.  So far pairs couple
        through their low moments with the full periodic sum (the stresslet sum is only
        conditionally convergent: truncating it is what the near coupling misses), and near pairs
        and each body gain the low-moment part of their periodic images.
        """
        from pyrmb.mobility.periodic.body_mobility import BodyEwald
        from pyrmb.mobility.rpy import rpy_block

        lay, eta = p.layout, p.backend.eta
        starts = lay.body_blob_offsets
        nb = lay.n_local_bodies
        h = PROXY_H * float(np.max(np.linalg.norm(p.r - p.q[lay.blob_body], axis=1)))
        offs = proxy_offsets(h, PROXY_DEGREE)
        npb = offs.shape[0]
        proxy_pinv = np.linalg.pinv(moment_matrix(offs, PROXY_DEGREE))  # (3 npb, 3 n_mom)
        xp = (p.q[:, None, :] + offs[None]).reshape(-1, 3)
        a_p = float(lay.blob_radius.min())
        ew = BodyEwald(p.backend.L, [a_p], eta)
        n_p = xp.shape[0]
        zeros = np.zeros(n_p, dtype=np.int64)
        C = ew.rows(xp, np.arange(n_p), zeros, xp, zeros).reshape(nb, 3 * npb, nb, 3 * npb)
        for b in range(nb):
            for a in np.flatnonzero(dist[b] < DEFLATION_NEAR):  # includes b itself
                xa = p.q[b] - d[b, a]  # a's centre at its image next to b
                C[b, :, a, :] -= rpy_block(xp[npb * b : npb * (b + 1)], a_p, xa + offs, a_p, eta)
        C = C.reshape(3 * npb * nb, 3 * npb * nb)
        m = AZ.shape[0]
        PZ = np.zeros((nb, 3 * npb, m))
        Pis = []
        for b in range(nb):
            lrows = np.arange(3 * starts[b], 3 * starts[b + 1])
            offsets = p.r[starts[b] : starts[b + 1]] - p.q[b]
            Pi = proxy_pinv @ moment_matrix(offsets, PROXY_DEGREE)  # (3 npb, 3 n_b)
            Pis.append(Pi)
            sub = Zcsr[lrows]
            used = np.unique(sub.indices)
            if used.size:
                PZ[b][:, used] = Pi @ sub[:, used].toarray()
        V = (C @ PZ.reshape(-1, m)).reshape(nb, 3 * npb, m)  # proxy velocities
        for b in range(nb):
            AZ[:, 3 * starts[b] : 3 * starts[b + 1]] += (Pis[b].T @ V[b]).T
        print(
            f"# far moments: degree {PROXY_DEGREE}, h = {h:.3f}, proxy radius {a_p:.3f}, {n_p} proxies",
            flush=True,
        )

    def apply(self, pc, x, y):
        p = self.problem
        if self._q is not p.q:
            self.rebuild(p)
            self._q = p.q
        s, g = p.split(x, readonly=True)
        r = np.concatenate([s.ravel(), g.ravel()])
        c = self.Einv @ (self.Z.T @ r)
        r2 = r if DEFLATION_ADDITIVE else r - self.AZ.T @ c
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
