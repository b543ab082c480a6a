"""Real-space pairs inside one rigid body: fixed distances, so coefficients computed once.

The blobs of a rigid body keep their distances, so the two coefficients F(r) and (G - F)/r^2 of
the real-space kernel of a pair inside one body never change; only the pair vector turns with
the body (docs/numerics.md#pairs-inside-one-body).  ``RigidPairs`` tabulates them once per shape
from the body-frame offsets, and adds their part of the real-space product,

    u_i += F f_j + ((G - F)/r^2) (r_ij . f_j) r_ij    for the pairs i != j of one body, |r_ij| < r_c,

as one dense product per shape in the body frame, with each body's rotation recovered from the
current (unwrapped) positions of the rank's own blobs.  The neighbour list leaves these
pairs out (``NeighbourList.build`` with body ids), so every pair is summed once.  That saves the
per-configuration rescan of these pairs: 20 % of the pairs within r_c for 42-blob spheres, about
half for 125-blob cubes.
"""

import dataclasses

import numpy as np
from numba import njit

from pyrmb.mobility.periodic.pairlist_kernels import pair_coefficients

__all__ = ["RigidBodies", "RigidPairs"]


@dataclasses.dataclass(frozen=True)
class RigidBodies:
    """The rigid bodies behind a blob configuration, as the periodic backend needs them.

    Attributes
    ----------
    shapes : tuple of (r_ref (n_s, 3) float array, a float)
        Body-frame blob offsets and blob radius of every shape (units of R).
    groups : tuple of (shape index, blob_index (B, n_s) int array)
        Per shape, the rows of the rank's own blobs of each of its B local bodies.
    blob_body : (N,) int array
        The global body index of every blob, in the global blob order.
    """

    shapes: tuple
    groups: tuple
    blob_body: np.ndarray

    @classmethod
    def from_layout(cls, layout):
        """The bodies of a ``pyrmb.bodies.layout.BodyLayout``."""
        index = {id(s): k for k, s in enumerate(layout.shapes)}
        shapes = tuple((np.asarray(s.r_ref, dtype=float), float(s.a)) for s in layout.shapes)
        groups = tuple((index[id(s)], np.asarray(b, dtype=np.int64)) for s, _, b in layout.groups)
        counts = np.diff(layout.body_blob_offsets)
        blob_body = np.repeat(np.arange(layout.n_bodies, dtype=np.int64), counts)
        return cls(shapes, groups, blob_body)

    @property
    def extent(self):
        """The largest blob distance inside a body (units of R).

        A pair list of radius r_l may leave the pairs of one body out only if extent <= L - r_l:
        then no periodic image of a body's own blob lies within r_l.
        """
        return max(float(np.max(np.linalg.norm(r[:, None] - r[None], axis=2))) for r, _ in self.shapes)


@njit(cache=True)
def _shape_pairs(r_ref, sp, rc, radii, Ftab, Gtab, inv_dr, eta, PF, PD, inv_drf, k_fused):
    """The pairs i < j of one shape within rc and their coefficients F and (G - F)/r^2."""
    n = r_ref.shape[0]
    pi = np.empty(n * (n - 1) // 2, dtype=np.int64)
    pj = np.empty_like(pi)
    cF = np.empty(pi.size)
    cD = np.empty(pi.size)
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            rx = r_ref[i, 0] - r_ref[j, 0]
            ry = r_ref[i, 1] - r_ref[j, 1]
            rz = r_ref[i, 2] - r_ref[j, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if 0.0 < r2 < rc * rc:
                F, D = pair_coefficients(r2, sp, sp, radii, Ftab, Gtab, inv_dr, eta, PF, PD, inv_drf, k_fused)
                pi[k], pj[k], cF[k], cD[k] = i, j, F, D
                k += 1
    return pi[:k], pj[:k], cF[:k], cD[:k]


def _dense_block(n, pi, pj, cF, cD, r_ref):
    """The body-frame real-space block B (3n, 3n) of one shape from its pairs.

    B[3i:3i+3, 3j:3j+3] = F I + ((G - F)/r^2) r r^T with r = r_ref[i] - r_ref[j], for the pairs
    within r_c (i != j; B is symmetric, zero elsewhere and on the diagonal blocks).
    """
    B = np.zeros((n, 3, n, 3))
    r = r_ref[pi] - r_ref[pj]
    blk = cF[:, None, None] * np.eye(3) + cD[:, None, None] * r[:, :, None] * r[:, None, :]
    B[pi, :, pj, :] = blk
    B[pj, :, pi, :] = blk
    return B.reshape(3 * n, 3 * n)


class RigidPairs:
    """The real-space pairs inside the rank's own bodies, with coefficients fixed per shape.

    Parameters
    ----------
    bodies : RigidBodies
    table : pyrmb.mobility.periodic.realspace.RealSpaceTable
        The real-space kernel tables of the backend.
    rc : float
        Cut-off r_c (units of R): the pairs at a body-frame distance below it are kept.
    eta : float
        Viscosity.
    species : callable
        Radius array -> the table's species indices (``PeriodicRPY._species``).
    """

    def __init__(self, bodies, table, rc, eta, species):
        self.bodies = bodies
        self.per_shape = []
        for r_ref, a in bodies.shapes:
            sp = int(species(np.array([a]))[0])
            self.per_shape.append(
                _shape_pairs(
                    np.ascontiguousarray(r_ref),
                    sp,
                    float(rc),
                    table.radii,
                    table.F,
                    table.G,
                    table.inv_dr,
                    float(eta),
                    table.PF,
                    table.PD,
                    table.inv_dr_fused,
                    table.k_fused,
                )
            )
        self.n_pairs = int(sum(2 * self.per_shape[s][0].size * b.shape[0] for s, b in bodies.groups))
        self.blocks, self.frames = [], []
        for (r_ref, _), (pi, pj, cF, cD) in zip(bodies.shapes, self.per_shape):
            self.blocks.append(_dense_block(len(r_ref), pi, pj, cF, cD, r_ref))
            d = r_ref - r_ref.mean(axis=0)
            self.frames.append((d, np.linalg.inv(d.T @ d)))
        self.R = None

    def configure(self, r):
        """The rotation of every local body from its blobs' (unwrapped) positions r (n_local, 3).

        With x the blob positions less their mean and d the body-frame offsets less theirs,
        x = d R^T, so R = x^T d (d^T d)^-1 (exact for a rigid body, to round-off).
        """
        self.R = []
        for s, blob_index in self.bodies.groups:
            d, dtd_inv = self.frames[s]
            x = r[blob_index]
            x = x - x.mean(axis=1, keepdims=True)
            self.R.append(np.einsum("bni,nj->bij", x, d) @ dtd_inv)

    def add(self, f, u):
        """Add to u (n_local, 3) the intra-body products of forces f (n_local, 3).

        Per shape one dense product in the body frame, u_b += R_b B (R_b^T f_b), with the
        rotations of the last ``configure``: the pairs' blocks F I + ((G - F)/r^2) r r^T turn
        with the body (docs/numerics.md#pairs-inside-one-body).
        """
        for (s, blob_index), R in zip(self.bodies.groups, self.R):
            B = blob_index.shape[0]
            fb = (f[blob_index] @ R).reshape(B, -1)  # rows f_n^T R = (R^T f_n)^T
            ub = (fb @ self.blocks[s]).reshape(B, -1, 3)  # B is symmetric
            u[blob_index] += ub @ R.transpose(0, 2, 1)  # rows (R u'_n)^T
