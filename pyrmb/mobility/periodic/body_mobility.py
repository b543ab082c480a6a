"""Dense periodic RPY mobility of a few spheres (one per rigid body), by classical Ewald.

The coarse level of the study ``studies/precond/coarse_body.py`` (``CoarseBodyPC``): each
body is one RPY sphere of its hydrodynamic radius at its centre, and the 3M x 3M translational mobility of these M spheres in
the periodic box (k = 0 dropped, as in ``PeriodicRPY``) is built densely once per configuration.

With the same positively split kernel as ``PeriodicRPY`` (docs/numerics.md#split), for spheres i, j
at minimum-image separation r (|r| < r_c = L/2, so at most one image is inside r_c):

    M_ij = [F_R(r) - F_W(r)] (I - r^ r^) + [G_R(r) - G_W(r)] r^ r^           (real part)
         + L^-3 sum_{k != 0} cos(k.(x_i - x_j)) sinc(k a_i) sinc(k a_j) H(k) / (eta k^2) (I - k^ k^)
    H(k) = (1 + k^2 / (4 xi^2)) exp(-k^2 / (4 xi^2)),

F_R, G_R the RPY coefficients of unequal spheres (Zuk et al. 2014), F_W, G_W the free-space
transform of the wave kernel (``realspace.RealSpaceTable``), and for i = j the real part is the
table's self value 1/(6 pi eta a) - F_W(0).  xi = XI_RC / r_c makes the real part decay to
exp(-XI_RC^2) at r_c, and the k-sum is cut where H < exp(-XI_RC^2): both truncations are below
about 1e-3 relative, enough for a preconditioner.
"""

import math

import numpy as np
from numba import njit

from pyrmb.mobility.periodic.realspace import RealSpaceTable, _pair_coef, rpy_FG

__all__ = ["BodyEwald", "free_rows"]

#: xi r_c: exp(-XI_RC^2) ~ 1e-3 is the relative truncation of both Ewald sums (a preconditioner
#: needs no more; the k-vector count grows as XI_RC^6).
XI_RC = 2.6


@njit(cache=True)
def _real_blocks(xt, it, st, xs, ss, L, rc, radii, Ftab, Gtab, inv_dr, selfv, eta, out):
    """Add the real-space blocks (n_t, 3, n_s, 3) into out: blocks of targets xt (global indices it) and sources."""
    rc2 = rc * rc
    for a in range(xt.shape[0]):
        for j in range(xs.shape[0]):
            if j == it[a]:
                s = selfv[st[a]]
                for d in range(3):
                    out[a, d, j, d] += s
                continue
            rx = xt[a, 0] - xs[j, 0]
            ry = xt[a, 1] - xs[j, 1]
            rz = xt[a, 2] - xs[j, 2]
            rx -= L * math.floor(rx / L + 0.5)
            ry -= L * math.floor(ry / L + 0.5)
            rz -= L * math.floor(rz / L + 0.5)
            r2 = rx * rx + ry * ry + rz * rz
            if r2 >= rc2 or r2 == 0.0:
                continue
            F, D = _pair_coef(math.sqrt(r2), st[a], ss[j], radii, Ftab, Gtab, inv_dr, eta)
            D /= r2
            out[a, 0, j, 0] += F + D * rx * rx
            out[a, 1, j, 1] += F + D * ry * ry
            out[a, 2, j, 2] += F + D * rz * rz
            out[a, 0, j, 1] += D * rx * ry
            out[a, 1, j, 0] += D * rx * ry
            out[a, 0, j, 2] += D * rx * rz
            out[a, 2, j, 0] += D * rx * rz
            out[a, 1, j, 2] += D * ry * rz
            out[a, 2, j, 1] += D * ry * rz


class BodyEwald:
    """Translational periodic RPY mobility of spheres of the given radii in a box of side L.

    radii: the distinct sphere radii that will occur; eta: viscosity.  ``rows(x_t, i_t, s_t, x, s)``
    returns the (3 n_t, 3 N) rows of the targets (positions x_t, global indices i_t, species s_t)
    against all N spheres (positions x, species s).
    """

    def __init__(self, L, radii, eta=1.0):
        self.L, self.eta = float(L), float(eta)
        self.radii = np.asarray(radii, dtype=float)
        self.rc = 0.5 * self.L
        self.xi = XI_RC / self.rc
        self.table = RealSpaceTable(self.radii, self.xi, self.rc * 1.001, self.eta)
        kmax = 2.0 * self.xi * XI_RC  # H(kmax) ~ exp(-XI_RC^2)
        nmax = int(math.ceil(kmax * self.L / (2.0 * math.pi)))
        n = np.arange(-nmax, nmax + 1)
        nv = np.stack(np.meshgrid(n, n, n, indexing="ij"), -1).reshape(-1, 3)
        # half space (k and -k give the same cosine term): first nonzero component positive
        half = (nv[:, 0] > 0) | ((nv[:, 0] == 0) & ((nv[:, 1] > 0) | ((nv[:, 1] == 0) & (nv[:, 2] > 0))))
        k = 2.0 * math.pi / self.L * nv[half]
        k2 = np.einsum("kd,kd->k", k, k)
        keep = k2 <= kmax * kmax
        self.k, k2 = k[keep], k2[keep]
        q = k2 / (4.0 * self.xi**2)
        w = 2.0 * (1.0 + q) * np.exp(-q) / (self.eta * k2) / self.L**3  # 2: the -k half
        khat = self.k / np.sqrt(k2)[:, None]
        self.wP = w[:, None, None] * (np.eye(3)[None] - khat[:, :, None] * khat[:, None, :])
        self.sinc = np.sinc(np.sqrt(k2)[None, :] * self.radii[:, None] / math.pi)  # (ns, K)

    def rows(self, xt, it, st, x, s):
        nt, N = xt.shape[0], x.shape[0]
        tb = self.table
        out = np.zeros((nt, 3, N, 3))
        _real_blocks(
            np.ascontiguousarray(xt, dtype=float),
            np.asarray(it, dtype=np.int64),
            np.asarray(st, dtype=np.int64),
            np.ascontiguousarray(x, dtype=float),
            np.asarray(s, dtype=np.int64),
            self.L,
            self.rc,
            tb.radii,
            tb.F,
            tb.G,
            tb.inv_dr,
            tb.self_value,
            self.eta,
            out,
        )
        # wave part: cos(k.(x_i - x_j)) = c_i c_j + s_i s_j, sinc factors folded in
        pt, ps = xt @ self.k.T, x @ self.k.T
        ct, snt = np.cos(pt) * self.sinc[st], np.sin(pt) * self.sinc[st]
        cs, sns = np.cos(ps) * self.sinc[s], np.sin(ps) * self.sinc[s]
        for d in range(3):
            for e in range(d, 3):
                w = self.wP[:, d, e]
                blk = (ct * w) @ cs.T + (snt * w) @ sns.T
                out[:, d, :, e] += blk
                if e != d:
                    out[:, e, :, d] += blk
        return out.reshape(3 * nt, 3 * N)


@njit(cache=True)
def _free_blocks(xt, it, at, xs, as_, eta, out):
    for a in range(xt.shape[0]):
        for j in range(xs.shape[0]):
            rx = xt[a, 0] - xs[j, 0]
            ry = xt[a, 1] - xs[j, 1]
            rz = xt[a, 2] - xs[j, 2]
            r2 = rx * rx + ry * ry + rz * rz
            if j == it[a] or r2 == 0.0:
                F, G = rpy_FG(0.0, at[a], as_[j], eta)
                r2 = 1.0
            else:
                F, G = rpy_FG(math.sqrt(r2), at[a], as_[j], eta)
            D = (G - F) / r2
            r = (rx, ry, rz)
            for d in range(3):
                out[a, d, j, d] += F
                for e in range(3):
                    out[a, d, j, e] += D * r[d] * r[e]


def free_rows(xt, it, at, x, a, eta=1.0):
    """(3 n_t, 3 N) rows of the free-space RPY mobility of spheres (radii at, a) at xt, x."""
    out = np.zeros((xt.shape[0], 3, x.shape[0], 3))
    _free_blocks(
        np.ascontiguousarray(xt, dtype=float),
        np.asarray(it, dtype=np.int64),
        np.asarray(at, dtype=float),
        np.ascontiguousarray(x, dtype=float),
        np.asarray(a, dtype=float),
        float(eta),
        out,
    )
    return out.reshape(3 * xt.shape[0], 3 * x.shape[0])
