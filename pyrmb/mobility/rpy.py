"""Free-space Rotne-Prager-Yamakawa mobility of blobs, with unequal radii and overlaps.

M_ij = A(r) I + B(r) rr^T/r^2 for blobs of radii a_i, a_j at distance r (Rotne & Prager 1969;
overlaps: Wajnryb et al. 2013; unequal radii: Zuk, Wajnryb, Mizerski & Szymczak, JFM 741 R5, 2014):

  r > a_i + a_j:            A = (1 + (a_i^2 + a_j^2)/(3 r^2)) / (8 pi eta r)
                            B = (1 - (a_i^2 + a_j^2)/r^2) / (8 pi eta r)
  |a_i - a_j| < r <= a_i+a_j: A = [16 r^3 (a_i+a_j) - ((a_i-a_j)^2 + 3 r^2)^2] / (32 r^3) / (6 pi eta a_i a_j)
                            B = 3 ((a_i-a_j)^2 - r^2)^2 / (32 r^3) / (6 pi eta a_i a_j)
  r <= |a_i - a_j|:         A = 1 / (6 pi eta max(a_i, a_j)),  B = 0   (self term: r = 0, a_i = a_j)

For equal radii these reduce to mu0 [(1 - 9r/32a) I + (3r/32a) rr] inside 2a, mu0 = 1/(6 pi eta a).
"""

import numpy as np
from numba import njit, prange

__all__ = ["rpy_coefficients", "rpy_matrix", "rpy_block", "rpy_apply"]


@njit(cache=True, inline="always")
def rpy_coefficients(r, ai, aj, eta):
    """(A, B) of the RPY tensor A I + B r^ r^ at distance r (scalars)."""
    asum = ai + aj
    if r > asum:
        s2 = (ai * ai + aj * aj) / (r * r)
        c = 1.0 / (8.0 * np.pi * eta * r)
        return c * (1.0 + s2 / 3.0), c * (1.0 - s2)
    adif = abs(ai - aj)
    if r > adif:
        c = 1.0 / (6.0 * np.pi * eta * ai * aj * 32.0 * r * r * r)
        d2 = adif * adif
        t = d2 + 3.0 * r * r
        u = d2 - r * r
        return c * (16.0 * r * r * r * asum - t * t), c * 3.0 * u * u
    return 1.0 / (6.0 * np.pi * eta * max(ai, aj)), 0.0


@njit(cache=True)
def _rpy_block(rt, at, rs, as_, eta):
    nt, ns = rt.shape[0], rs.shape[0]
    M = np.zeros((3 * nt, 3 * ns))
    e = np.zeros(3)
    for i in range(nt):
        for j in range(ns):
            d0 = rt[i, 0] - rs[j, 0]
            d1 = rt[i, 1] - rs[j, 1]
            d2 = rt[i, 2] - rs[j, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            A, B = rpy_coefficients(dist, at[i], as_[j], eta)
            e[:] = 0.0
            if dist > 0.0:
                e[0] = d0 / dist
                e[1] = d1 / dist
                e[2] = d2 / dist
            for a in range(3):
                for b in range(3):
                    M[3 * i + a, 3 * j + b] = B * e[a] * e[b]
                M[3 * i + a, 3 * j + a] += A
    return M


def _radii(radius, n):
    return np.broadcast_to(np.asarray(radius, dtype=float), (n,)).copy()


def rpy_matrix(r, radius, eta=1.0):
    """Dense free-space RPY mobility, r (n,3), radius (n,) or scalar -> (3n, 3n)."""
    r = np.ascontiguousarray(r, dtype=float)
    a = _radii(radius, r.shape[0])
    return _rpy_block(r, a, r, a, float(eta))


def rpy_block(rt, at, rs, as_, eta=1.0):
    """Dense free-space RPY couplings of targets rt (nt,3) to sources rs (ns,3) -> (3nt, 3ns).

    at, as_: the radii (arrays or scalars).  rpy_matrix(r, a) is rpy_block(r, a, r, a).
    """
    rt = np.ascontiguousarray(rt, dtype=float)
    rs = np.ascontiguousarray(rs, dtype=float)
    return _rpy_block(rt, _radii(at, rt.shape[0]), rs, _radii(as_, rs.shape[0]), float(eta))


@njit(cache=True, parallel=True, fastmath=True)
def rpy_apply(rt, at, rs, as_, f, eta):
    """u_i = sum_j M(rt_i, rs_j) f_j: targets rt (nt,3) radii at, sources rs (ns,3) radii as_.

    O(nt ns) direct sum; returns u (nt, 3).  Targets may coincide with sources (self term).
    """
    nt = rt.shape[0]
    ns = rs.shape[0]
    u = np.zeros((nt, 3))
    for i in prange(nt):
        x, y, z, ai = rt[i, 0], rt[i, 1], rt[i, 2], at[i]
        ux = 0.0
        uy = 0.0
        uz = 0.0
        for j in range(ns):
            dx = x - rs[j, 0]
            dy = y - rs[j, 1]
            dz = z - rs[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            r = np.sqrt(r2)
            A, B = rpy_coefficients(r, ai, as_[j], eta)
            fx, fy, fz = f[j, 0], f[j, 1], f[j, 2]
            if r2 > 0.0:
                proj = B * (dx * fx + dy * fy + dz * fz) / r2
            else:
                proj = 0.0
            ux += A * fx + proj * dx
            uy += A * fy + proj * dy
            uz += A * fz + proj * dz
        u[i, 0] = ux
        u[i, 1] = uy
        u[i, 2] = uz
    return u
