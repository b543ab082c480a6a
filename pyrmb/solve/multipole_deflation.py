"""Multipole deflation: polynomial force-free modes of every body, coupled near and far.

docs/numerics.md#multipole-deflation.  Every body b contributes the force-free blob forces
Z_b = (I kron R_b) Z_ref, with Z_ref (per shape, once) an orthonormal basis of the body-block
responses Q_ref u to the incident velocity fields u of degree 1 to ``degree`` in the blob offset
(Q_ref the blob part of the lone body's saddle inverse, so K^T Z = 0).  The coarse matrix
approximates E = Z^T M Z in two parts:

    E = Z^T M_near Z + (Pi Z)^T (C_per - C_near) (Pi Z).

M_near: the free-space blob couplings of each body with itself and with the bodies whose centres
are closer than ``near`` (minimum image).  Pi_b: the proxy forces at q_b + R_b h o_p (six or
fourteen points) of least norm with the same force moments up to degree ``far``; C_per is the
periodic RPY mobility of all proxies (``periodic.body_mobility.BodyEwald``; free-space RPY when
L = 0) and C_near its free-space part between the pairs inside M_near.  So far pairs couple
through their low moments with the full periodic sum (the stresslet sum is only conditionally
convergent, so truncating it is not enough), and every body and near pair gains the low-moment
part of its periodic images.  ``apply`` is A-DEF2 deflation as in ``pair_deflation``:

    c = E^-1 Z^T s,  s' = s - [M_near Z c + Pi^T (C_per - C_near) Pi Z c],  body blocks on s',
    lambda += Z c.
"""

import itertools

import numpy as np
import scipy.linalg

from pyrmb.solve.pair_deflation import CoarseSpace, _rotate
from pyrmb.mobility.periodic.body_mobility import BodyEwald, free_rows
from pyrmb.mobility.rpy import rpy_block, rpy_matrix

#: Default polynomial degree of the incident fields (3: 53 modes per cube125, docs/numerics.md#multipole-deflation).
MODE_DEGREE = 3
#: Default centre distance (units of R) within which bodies couple blob by blob.
NEAR_DISTANCE = 4.0
#: Default degree of the force moments carried by the proxies (0: no far field).
FAR_DEGREE = 2
#: Proxy offset h as a fraction of the largest blob offset of all shapes.
PROXY_OFFSET = 0.5
#: Modes whose singular value is below this fraction of the largest are dropped (fields that
#: are rigid on the blobs: on a sphere |d|^2 is constant).
RANK_TOL = 1e-6


def _strains():
    """The five traceless symmetric 3x3 matrices of a linear strain."""
    out = []
    for a, b in ((0, 1), (0, 2), (1, 2)):
        E = np.zeros((3, 3))
        E[a, b] = E[b, a] = 1.0
        out.append(E)
    return out + [np.diag([1.0, -1.0, 0.0]), np.diag([0.0, 1.0, -1.0])]


def polynomial_fields(d, degree):
    """Incident fields on blob offsets d (n, 3): the strains, then every monomial of degree 2..degree.

    Returns an array (3n, k), one velocity field per column.
    """
    if degree not in (1, 2, 3):
        raise ValueError(f"mode degree must be 1, 2 or 3, got {degree}")
    fields = [(d @ E.T).ravel() for E in _strains()]
    for order in range(2, degree + 1):
        for powers in itertools.combinations_with_replacement(range(3), order):
            mono = np.prod(d[:, list(powers)], axis=1)
            for c in range(3):
                u = np.zeros_like(d)
                u[:, c] = mono
                fields.append(u.ravel())
    return np.array(fields).T


def mode_basis(shape, degree):
    """Body-frame modes of a shape: (Z_ref (3n, k) orthonormal and force-free, H_ref = M_ref Z_ref)."""
    M = rpy_matrix(shape.r_ref, shape.a, shape.eta)
    K = shape.K_ref
    cho = scipy.linalg.cho_factor(M)
    W = scipy.linalg.cho_solve(cho, K)
    F = polynomial_fields(shape.r_ref, degree)
    MinvF = scipy.linalg.cho_solve(cho, F)
    Q_F = MinvF - W @ np.linalg.solve(K.T @ W, W.T @ F)  # lambda part of the body-block inverse
    U, sv, _ = np.linalg.svd(Q_F, full_matrices=False)
    Z = U[:, sv > RANK_TOL * sv[0]]
    return Z, M @ Z


def proxy_offsets(h, degree):
    """Proxy points (p, 3) around a body: +-h e_k, and for degree 2 also the cube corners h (+-1, +-1, +-1)."""
    o = np.concatenate([np.eye(3), -np.eye(3)])
    if degree >= 2:
        o = np.concatenate([o, np.array(list(itertools.product((-1.0, 1.0), repeat=3)))])
    return h * o


def moment_matrix(x, degree):
    """(3 n_alpha, 3n): the force moments sum_i f_i x_i^alpha, |alpha| <= degree, of forces f (n, 3) at x."""
    powers = [a for a in itertools.product(range(degree + 1), repeat=3) if sum(a) <= degree]
    mono = np.stack([np.prod(x ** np.array(a), axis=1) for a in powers])
    return np.einsum("an,ij->ainj", mono, np.eye(3)).reshape(3 * len(powers), 3 * x.shape[0])


class MultipoleDeflation(CoarseSpace):
    """The multipole coarse space of one configuration, replicated on every rank.

    Parameters
    ----------
    layout : pyrmb.bodies.layout.BodyLayout
        Bodies, shapes and the MPI layout.
    eta, L : float
        Viscosity; periodic box side (0: free space).
    degree : int
        Degree of the incident polynomial fields, 1 to 3.
    near : float
        Centre distance (units of R) within which bodies couple blob by blob (minimum image).
    far : int
        Degree of the proxies' force moments, 0 (no far field), 1 or 2.
    """

    def __init__(self, layout, eta, L, degree=MODE_DEGREE, near=NEAR_DISTANCE, far=FAR_DEGREE):
        if not near > 0:
            raise ValueError(f"near distance must be positive, got {near}")
        if far not in (0, 1, 2):
            raise ValueError(f"far moment degree must be 0, 1 or 2, got {far}")
        self.layout, self.eta, self.L = layout, float(eta), float(L)
        self.near, self.far = float(near), int(far)
        self.bases = [mode_basis(s, degree) for s in layout.shapes]
        self.k = np.array([Z.shape[1] for Z, _ in self.bases])[layout.species]
        self.off = np.concatenate([[0], np.cumsum(self.k)])
        self.m = int(self.off[-1])
        if self.far:
            rho = max(float(np.linalg.norm(s.r_ref, axis=1).max()) for s in layout.shapes)
            self.proxies = proxy_offsets(PROXY_OFFSET * rho, self.far)
            self.proxy_radius = min(float(s.a) for s in layout.shapes)
            pinv = np.linalg.pinv(moment_matrix(self.proxies, self.far))
            self.Pi = [pinv @ moment_matrix(s.r_ref, self.far) for s in layout.shapes]  # (3p, 3n)
            self.PiZ = [Pi @ Z for Pi, (Z, _) in zip(self.Pi, self.bases)]
            if self.L > 0:
                self.ewald = BodyEwald(self.L, [self.proxy_radius], self.eta)
        self.stats = {}

    # ----------------------------------------------------------------- build
    def build(self, q_all, R_all):
        """Coarse matrix of the configuration (collective); q_all (M, 3), R_all (M, 3, 3) of all bodies."""
        lay, off, m = self.layout, self.off, self.m
        b0, b1 = lay.body_range
        d, dist = self._geometry(q_all)
        M = lay.n_bodies
        self.near_of = [np.flatnonzero((dist[a] < self.near) & (np.arange(M) != a)) for a in range(b0, b1)]
        self.Z, self.H, self.P = {}, {}, {}
        turned = {}  # (I kron R_b) Z_ref of the local bodies and their neighbours

        def columns(b):
            if b not in turned:
                turned[b] = _rotate(R_all[b], self.bases[lay.species[b]][0])
            return turned[b]

        rows = np.zeros((int(off[b1] - off[b0]), m))
        n_pairs = 0
        for a in range(b0, b1):
            Zr, Hr = self.bases[lay.species[a]]
            self.Z[a], self.H[a] = columns(a), _rotate(R_all[a], Hr)
            r = rows[off[a] - off[b0] : off[a + 1] - off[b0]]
            r[:, off[a] : off[a + 1]] = Zr.T @ Hr  # rotation invariant
            ra, aa = self._blobs(a, q_all[a], R_all)
            self.P[a] = []
            for b in self.near_of[a - b0]:
                rb, ab = self._blobs(b, q_all[a] - d[a, b], R_all)
                Pab = rpy_block(ra, aa, rb, ab, self.eta) @ columns(b)
                self.P[a].append((b, Pab))
                r[:, off[b] : off[b + 1]] = self.Z[a].T @ Pab
                n_pairs += 1
        if self.far:
            rows += self._far_rows(q_all, R_all, d)
        self._factor(rows)
        self.stats = {"near pairs": int(lay.comm.allreduce(n_pairs)) // 2, "coarse columns": m}

    def _far_rows(self, q_all, R_all, d):
        """Rows of (Pi Z)^T (C_per - C_near) (Pi Z) of the local bodies; keeps what apply needs."""
        lay = self.layout
        b0, b1 = lay.body_range
        M, npx = lay.n_bodies, self.proxies.shape[0]
        x = np.concatenate([q_all[b] + self.proxies @ R_all[b].T for b in range(M)])  # (M p, 3)
        own = np.arange(b0 * npx, b1 * npx)
        if self.L > 0:
            zeros = np.zeros(len(x), dtype=np.int64)
            C = self.ewald.rows(x[own], own, zeros[own], x, zeros)
        else:
            a_p = np.full(len(x), self.proxy_radius)
            C = free_rows(x[own], own, a_p[own], x, a_p, self.eta)
        C = C.reshape(b1 - b0, 3 * npx, M, 3 * npx)
        for a in range(b0, b1):
            for b in np.concatenate([[a], self.near_of[a - b0]]):
                xb = q_all[a] - d[a, b] + self.proxies @ R_all[b].T  # b's proxies next to a
                C[a - b0, :, b] -= rpy_block(
                    x[a * npx : (a + 1) * npx], self.proxy_radius, xb, self.proxy_radius, self.eta
                )
        self.dC = C.reshape((b1 - b0) * 3 * npx, M * 3 * npx)
        self.PiZ_all = [_rotate(R_all[b], self.PiZ[lay.species[b]]) for b in range(M)]  # (3p, k_b)
        self.PiT = {a: _rotate(R_all[a], _rotate(R_all[a], self.Pi[lay.species[a]]).T) for a in range(b0, b1)}
        # V = dC blockdiag(Pi Z): (local proxy rows, m)
        V = np.hstack([C[:, :, b].reshape(-1, 3 * npx) @ self.PiZ_all[b] for b in range(M)])
        V = V.reshape(b1 - b0, 3 * npx, -1)
        return np.vstack([self.PiZ_all[a].T @ V[a - b0] for a in range(b0, b1)])

    def _far_velocities(self, c):
        """Pi_a^T (C_per - C_near) Pi Z c on every local body a (collective-free; c on every rank)."""
        if not self.far:
            return None
        lay, off = self.layout, self.off
        b0, b1 = lay.body_range
        f = np.concatenate([self.PiZ_all[b] @ c[off[b] : off[b + 1]] for b in range(lay.n_bodies)])
        v = (self.dC @ f).reshape(b1 - b0, -1)
        return [self.PiT[a] @ v[a - b0] for a in range(b0, b1)]
