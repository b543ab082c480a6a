"""Pair deflation: the slow modes of close pairs of bodies as a coarse space of the saddle solve.

docs/numerics.md#pair-deflation.  The body-block preconditioned operator is, on the blob forces
with no net force or torque on any body, the pencil (Y^T M Y, Y^T M_p Y): its eigenvalues mu
spread around 1 with the coupling of the bodies.  For two bodies a, b alone, in the whitened
force-free bases T_a, T_b (T^T M_p T = I, K^T T = 0), the pencil is [[I, S], [S^T, I]] with
S = T_a^T M_ab T_b, so mu = 1 +- sigma_i(S).  The singular vectors of every close pair with
sigma_i > SIGMA give each body a few force-free modes Z_a = T_a X_a; the coarse matrix is
E = Z^T M_near Z, with M_near the free-space blob couplings of the bodies closer than the pair
distance (E_aa = I).  It is built from the configuration alone (no mobility product) and kept
on every rank (``PairDeflation.build``, collective); ``apply`` is the deflation

    c = E^-1 Z^T s,   s' = s - M_near Z c,   then the body blocks on s', and lambda += Z c.
"""

import numpy as np
import scipy.linalg

from pyrmb.bodies.layout import allgather_rows
from pyrmb.mobility.rpy import rpy_block, rpy_matrix

#: Default centre distance (units of R) below which two bodies are a pair (docs/numerics.md#pair-deflation).
PAIR_DISTANCE = 3.2
#: Default threshold on the pair's singular values: its modes with |mu - 1| > SIGMA are kept.
PAIR_SIGMA = 0.25
#: A body's collected pair modes are orthonormalised; directions below this fraction of the
#: largest singular value are dropped (the same mode seen from two pairs).
RANK_TOL = 1e-6


def whitened_basis(shape):
    """Body-frame force-free whitened basis of a shape.

    Returns
    -------
    T : ndarray, shape (3n, 3n - 6)
        K_ref^T T = 0 and T^T M_ref T = I.
    H : ndarray, shape (3n, 3n - 6)
        M_ref T, the blob velocities of those forces on the lone body.
    """
    U, _, _ = np.linalg.svd(shape.K_ref, full_matrices=True)
    Y = U[:, 6:]
    M = rpy_matrix(shape.r_ref, shape.a, shape.eta)
    L = np.linalg.cholesky(Y.T @ M @ Y)
    T = scipy.linalg.solve_triangular(L, Y.T, lower=True).T  # Y L^-T
    return T, M @ T


def _rotate(R, A):
    """(I_n kron R) A for A (3n, k): every blob's 3 rows turned by R (3, 3)."""
    n3, k = A.shape
    return np.einsum("ij,njk->nik", R, A.reshape(n3 // 3, 3, k)).reshape(n3, k)


class CoarseSpace:
    """What the deflation coarse spaces share: the replicated coarse matrix and its application.

    A subclass's ``build`` sets, for every local body a, ``Z[a]`` (its columns, (3 n_a, k_a)),
    ``H[a]`` = M_p Z[a] and ``P[a]``, a list of (b, M_ab Z[b]) over its near bodies; ``off``
    (the column offsets of all bodies), ``m``, and calls ``_factor`` with its rows of E.
    ``_far_velocities(c)`` may add a far part to the residual update (none here).
    """

    def _geometry(self, q):
        """Centre differences d (M, M, 3) at the minimum image and their lengths (M, M)."""
        d = q[:, None, :] - q[None, :, :]
        if self.L > 0:
            d -= self.L * np.rint(d / self.L)
        return d, np.linalg.norm(d, axis=2)

    def _blobs(self, b, q_at, R):
        """Body b's blob positions with its centre at q_at, and their radii."""
        shape = self.layout.shapes[self.layout.species[b]]
        return q_at + shape.r_ref @ R[b].T, np.full(shape.n_blobs, shape.a)

    def _factor(self, rows):
        """Gather the local rows of E on every rank (collective) and LU-factor it."""
        lay, off = self.layout, self.off
        if lay.comm.size > 1:
            counts = [
                int(off[lay.body_starts[r + 1]] - off[lay.body_starts[r]]) for r in range(lay.comm.size)
            ]
            E = allgather_rows(lay.comm, rows, counts)
        else:
            E = rows
        # E is symmetric up to round-off (M_ba = M_ab^T exactly), so E^T, a Fortran-ordered view,
        # is factored in place instead of a copy of E
        self.E = scipy.linalg.lu_factor(E.T, overwrite_a=True, check_finite=False) if self.m else None

    def _far_velocities(self, c):
        return None

    # ----------------------------------------------------------------- apply
    def coefficients(self, s):
        """The coefficients c = E^-1 Z^T s (m,), the same on every rank (collective); s (n_local_blobs, 3)."""
        lay = self.layout
        b0, b1 = lay.body_range
        starts = lay.body_blob_offsets
        local = [
            self.Z[a].T @ s[starts[a] - starts[b0] : starts[a + 1] - starts[b0]].ravel()
            for a in range(b0, b1)
        ]
        local = np.concatenate(local) if local else np.zeros(0)
        ZTs = np.concatenate(lay.comm.allgather(local)) if lay.comm.size > 1 else local
        return scipy.linalg.lu_solve(self.E, ZTs, trans=1)  # E c = Z^T s (E^T was factored)

    def deflate(self, s, c):
        """(s - A_coarse Z c, Z c) on the local blobs, both (n_local_blobs, 3)."""
        lay = self.layout
        b0, b1 = lay.body_range
        starts = lay.body_blob_offsets
        off = self.off
        s2 = np.array(s, dtype=float).reshape(-1, 3)
        zc = np.zeros_like(s2)
        far = self._far_velocities(c)
        for a in range(b0, b1):
            sl = slice(starts[a] - starts[b0], starts[a + 1] - starts[b0])
            ca = c[off[a] : off[a + 1]]
            u = self.H[a] @ ca
            for b, Pab in self.P[a]:
                u += Pab @ c[off[b] : off[b + 1]]
            if far is not None:
                u += far[a - b0]
            s2[sl] -= u.reshape(-1, 3)
            zc[sl] = (self.Z[a] @ ca).reshape(-1, 3)
        return s2, zc


class PairDeflation(CoarseSpace):
    """The pair-mode coarse space of one configuration, replicated on every rank.

    Parameters
    ----------
    layout : pyrmb.bodies.layout.BodyLayout
        Bodies, shapes and the MPI layout.
    eta : float
        Viscosity.
    L : float
        Periodic box side (0: free space); pairs and couplings use the minimum image.
    distance : float
        Centre distance (units of R) below which two bodies are a pair, and within which their
        couplings enter E.
    sigma : float
        Keep the pair modes with singular value above sigma, in (0, 1).
    """

    def __init__(self, layout, eta, L, distance=PAIR_DISTANCE, sigma=PAIR_SIGMA):
        if not distance > 0:
            raise ValueError(f"pair distance must be positive, got {distance}")
        if not 0.0 < sigma < 1.0:
            raise ValueError(f"pair sigma must lie in (0, 1), got {sigma}")
        self.layout, self.eta, self.L = layout, float(eta), float(L)
        self.distance, self.sigma = float(distance), float(sigma)
        self.bases = [whitened_basis(s) for s in layout.shapes]
        self.stats = {}

    # ----------------------------------------------------------------- build

    def _cross(self, a, b, q, R, d):
        """M_ab (3 n_a, 3 n_b): free-space couplings of a's blobs to b's, b at its image next to a."""
        ra, aa = self._blobs(a, q[a], R)
        rb, ab = self._blobs(b, q[a] - d[a, b], R)
        return rpy_block(ra, aa, rb, ab, self.eta)

    def build(self, q_all, R_all):
        """Coarse space of the configuration (collective).

        Parameters
        ----------
        q_all : ndarray, shape (M, 3)
            Centres of all bodies.
        R_all : ndarray, shape (M, 3, 3)
            Their rotation matrices.
        """
        lay = self.layout
        b0, b1 = lay.body_range
        d, dist = self._geometry(q_all)
        M = lay.n_bodies
        near = [np.flatnonzero((dist[a] < self.distance) & (np.arange(M) != a)) for a in range(M)]
        T = {}  # whitened bases of the local bodies and their neighbours, made when first needed

        def basis(b):
            if b not in T:
                T[b] = _rotate(R_all[b], self.bases[lay.species[b]][0])
            return T[b]

        # every pair touching a local body, in the canonical orientation a < b (the same numbers
        # on every rank count), gives its singular vectors to both bodies
        found = {b: [] for b in range(b0, b1)}
        n_pairs = 0
        for a in range(M):
            for b in near[a]:
                if b <= a or not (b0 <= a < b1 or b0 <= b < b1):
                    continue
                S = basis(a).T @ self._cross(a, b, q_all, R_all, d) @ basis(b)
                # the right singular vectors with sigma > SIGMA, from S^T S (4-6x cheaper than an SVD)
                w, V = scipy.linalg.eigh(S.T @ S, subset_by_value=(self.sigma**2, np.inf))
                n_pairs += b0 <= a < b1
                if b0 <= a < b1:
                    found[a].append(S @ V / np.sqrt(w))
                if b0 <= b < b1:
                    found[b].append(V)
        X_local = {}
        for b, parts in found.items():
            n = self.bases[lay.species[b]][0].shape[1]
            A = np.hstack(parts) if parts else np.zeros((n, 0))
            if A.shape[1]:
                Ub, sv, _ = np.linalg.svd(A, full_matrices=False)
                A = Ub[:, sv > RANK_TOL * sv[0]]
            X_local[b] = A
        X = {}
        for part in lay.comm.allgather(X_local):
            X.update(part)
        k = np.array([X[b].shape[1] for b in range(M)])
        off = np.concatenate([[0], np.cumsum(k)])
        m = int(off[-1])
        # local rows of E, and the blob velocities M_near Z of the coarse columns on local bodies
        self.Z, self.H, self.P = {}, {}, {}
        rows = np.zeros((int(off[b1] - off[b0]), m))
        for a in range(b0, b1):
            Za = basis(a) @ X[a]
            self.Z[a] = Za
            self.H[a] = _rotate(R_all[a], self.bases[lay.species[a]][1]) @ X[a]  # M_p Z_a
            r = rows[off[a] - off[b0] : off[a + 1] - off[b0]]
            r[:, off[a] : off[a + 1]] = Za.T @ self.H[a]
            self.P[a] = []
            for b in near[a]:
                if k[b] == 0:
                    continue
                Pab = self._cross(a, b, q_all, R_all, d) @ (basis(b) @ X[b])
                self.P[a].append((b, Pab))
                r[:, off[b] : off[b + 1]] = Za.T @ Pab
        self.off, self.m = off, m
        self._factor(rows)
        self.stats = {"pairs": int(lay.comm.allreduce(n_pairs)), "coarse columns": m}


def moved_since(built, q, R, layout, L):
    """Largest motion of a body relative to the mean since the configuration ``built`` = (q, R).

    |dq_b - <dq>| + rho_b angle_b, with dq at the minimum image, angle_b the rotation angle of
    R_b^built^T R_b and rho_b the largest blob offset of b's shape: a bound on how far any blob
    has moved relative to the suspension's mean motion (units of R).
    """
    q0, R0 = built
    dq = q - q0
    if L > 0:
        dq -= L * np.rint(dq / L)
    dq -= dq.mean(axis=0)
    cos = 0.5 * (np.einsum("bij,bij->b", R0, R) - 1.0)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    rho = np.array([np.linalg.norm(s.r_ref, axis=1).max() for s in layout.shapes])[layout.species]
    return float(np.max(np.linalg.norm(dq, axis=1) + rho * angle))
