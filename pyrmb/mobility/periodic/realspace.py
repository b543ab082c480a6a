"""Real-space part of the positively split Ewald (PSE) RPY mobility, for any pair of blob radii.

Choice of kernel
----------------
The wave part of the split is, for blobs of radii a_i and a_j,

    M_wave(k) = phi_ij(k) (I - kk/k^2) / k^2,  phi_ij(k) = sinc(k a_i) sinc(k a_j) Hs(k) / eta,

with the Hasimoto screening Hs(k) = (1 + k^2/(4 xi^2)) exp(-k^2/(4 xi^2)).  Since the RPY tensor
(Zuk, Wajnryb, Mizerski & Szymczak, J. Fluid Mech. 741 R5, 2014, overlaps included) is the
inverse transform of sinc(k a_i) sinc(k a_j) (I - kk/k^2)/(eta k^2) for every r, the real part is

    M_real(r) = RPY_ij(r) - W_ij(r),

where W_ij is the free-space inverse transform of M_wave.  Averaging exp(i k.r) (I - kk) over the
directions of k gives (j0 - j1/x)(I - rr) + (2 j1/x) rr (x = k r), so that

    W_ij(r) = F_W(r) (I - rr) + G_W(r) rr,
    F_W(r) = 1/(2 pi^2) int_0^inf phi_ij(k) (j0(kr) - j1(kr)/(kr)) dk,
    G_W(r) = 1/(2 pi^2) int_0^inf phi_ij(k) 2 j1(kr)/(kr) dk.

W is smooth and even in r (phi decays like a Gaussian), so it is computed once per radius pair by
composite Gauss-Legendre quadrature (to below 1e-15 relative) and tabulated on a uniform grid in r;
pair kernels use cubic Lagrange interpolation of the table (error ~ 1e-13 mu0) plus the closed-form
RPY.  This route is used for equal radii as well (no closed form of Fiore et al. 2017 is coded);
tests check the self value mu0 - F_W(0) against the closed form of docs/numerics.md#real-space and
the whole sum against an independent Beenakker-split Ewald sum.

The pair lists that use these kernels are in ``pyrmb.mobility.periodic.pairlist``.
"""

import functools
import math

import numpy as np
from numba import njit

__all__ = ["rpy_FG", "screened_FG", "RealSpaceTable", "real_kernel_FG", "cutoff_radius"]

_NTAB = 16384
RC_FACTOR = 0.02  # |F|, |G| < RC_FACTOR tol mu0 beyond r_c
#: Cut-off radii remembered by cutoff_radius (a choose_parameters call scans up to ~15 xi).
CUTOFF_CACHE_SIZE = 256


@njit(cache=True)
def rpy_FG(r, ai, aj, eta):
    """Free-space RPY coefficients (F on I - rr, G on rr) for radii ai, aj (Zuk et al. 2014)."""
    if r > ai + aj:
        c = 1.0 / (8.0 * math.pi * eta * r)
        s = (ai * ai + aj * aj) / (r * r)
        return c * (1.0 + s / 3.0), c * (2.0 - 2.0 * s / 3.0)
    if r > abs(ai - aj):
        c = 1.0 / (6.0 * math.pi * eta * ai * aj)
        d2 = (ai - aj) ** 2
        r3 = 32.0 * r * r * r
        A = (16.0 * r * r * r * (ai + aj) - (d2 + 3.0 * r * r) ** 2) / r3
        B = 3.0 * (d2 - r * r) ** 2 / r3
        return c * A, c * (A + B)
    m = 1.0 / (6.0 * math.pi * eta * max(ai, aj))
    return m, m


def _spherical_parts(x):
    """j0(x) - j1(x)/x and 2 j1(x)/x, with series near x = 0 (no cancellation)."""
    x = np.asarray(x, dtype=float)
    fa = np.empty_like(x)
    ga = np.empty_like(x)
    small = x < 0.2
    xs = x[small]
    x2 = xs * xs
    j0 = 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0)))
    j1x = (1.0 - x2 / 10.0 * (1.0 - x2 / 28.0 * (1.0 - x2 / 54.0 * (1.0 - x2 / 88.0)))) / 3.0
    fa[small] = j0 - j1x
    ga[small] = 2.0 * j1x
    xl = x[~small]
    s, c = np.sin(xl), np.cos(xl)
    j0 = s / xl
    j1x = (s / xl - c) / (xl * xl)
    fa[~small] = j0 - j1x
    ga[~small] = 2.0 * j1x
    return fa, ga


def screened_FG(r, ai, aj, xi, eta=1.0):
    """F_W(r), G_W(r): free-space transform of the screened wave kernel (radial quadrature)."""
    r = np.atleast_1d(np.asarray(r, dtype=float))
    kmax = 2.0 * xi * math.sqrt(46.0)  # Hs(kmax) < 1e-18
    freq = float(np.max(np.abs(r))) + ai + aj
    npan = int(math.ceil(kmax * freq / math.pi)) * 2 + 32
    xg, wg = np.polynomial.legendre.leggauss(16)
    edges = np.linspace(0.0, kmax, npan + 1)
    half = 0.5 * (edges[1:] - edges[:-1])
    k = ((edges[:-1] + half)[:, None] + half[:, None] * xg[None, :]).ravel()
    w = (half[:, None] * wg[None, :]).ravel()
    q = k * k / (4.0 * xi * xi)
    phi = np.sinc(k * ai / math.pi) * np.sinc(k * aj / math.pi) * (1.0 + q) * np.exp(-q) / eta
    pw = phi * w / (2.0 * math.pi**2)
    F = np.empty_like(r)
    G = np.empty_like(r)
    chunk = max(1, 4_000_000 // k.size)
    for i0 in range(0, r.size, chunk):
        rr = np.abs(r[i0 : i0 + chunk])
        fa, ga = _spherical_parts(rr[:, None] * k[None, :])
        F[i0 : i0 + chunk] = fa @ pw
        G[i0 : i0 + chunk] = ga @ pw
    return F, G


def real_kernel_FG(r, ai, aj, xi, eta=1.0):
    """The real-space PSE coefficients F, G at distances r (reference quality, numpy)."""
    FW, GW = screened_FG(r, ai, aj, xi, eta)
    FR = np.empty_like(FW)
    GR = np.empty_like(GW)
    for n, rn in enumerate(np.atleast_1d(r)):
        FR[n], GR[n] = rpy_FG(float(rn), ai, aj, eta)
    return FR - FW, GR - GW


def cutoff_radius(xi, radii, tol, eta=1.0):
    """Smallest r beyond which |F|, |G| of the real kernel stay below RC_FACTOR tol mu0 (all pairs).

    mu0 is that of the largest blob (the smallest self-mobility), so the test is conservative.
    Remembered per (xi, radii, tol, eta) (a scan of ~0.3 s; pyrmb.memory's estimate before the
    set-up and the backend then choose the same parameters at the cost of one).
    """
    return _cutoff_radius(float(xi), tuple(float(a) for a in radii), float(tol), float(eta))


@functools.lru_cache(maxsize=CUTOFF_CACHE_SIZE)
def _cutoff_radius(xi, radii, tol, eta):
    amax = max(radii)
    thr = RC_FACTOR * tol / (6.0 * math.pi * eta * amax)
    rmax = 2.0 * amax + 12.0 / xi
    r = np.linspace(0.0, rmax, 600)
    rc = 0.0
    for ai in radii:
        for aj in radii:
            F, G = real_kernel_FG(r, ai, aj, xi, eta)
            big = np.nonzero(np.maximum(np.abs(F), np.abs(G)) > thr)[0]
            if big.size:
                rc = max(rc, r[min(big[-1] + 1, r.size - 1)])
    return rc


class RealSpaceTable:
    """Tabulated W_ij(r) for every pair of radius species, on [0, r_max] (uniform, cubic)."""

    def __init__(self, radii, xi, r_max, eta=1.0, n=None):
        # cubic interpolation error ~ (3/128) (2 xi dr)^4 W: 600 nodes per 1/xi give ~3e-12
        if n is None:
            n = int(min(max(math.ceil(600 * xi * r_max), 1024), _NTAB))
        self.radii = np.asarray(radii, dtype=float)
        ns = self.radii.size
        self.dr = r_max / (n - 1)
        self.inv_dr = 1.0 / self.dr
        r = (np.arange(n + 3) - 1.0) * self.dr  # one node below 0, two beyond r_max
        self.F = np.empty((ns, ns, n + 3))
        self.G = np.empty((ns, ns, n + 3))
        for i in range(ns):
            for j in range(i, ns):
                F, G = screened_FG(r, self.radii[i], self.radii[j], xi, eta)
                self.F[i, j] = self.F[j, i] = F
                self.G[i, j] = self.G[j, i] = G
        self.self_value = np.array(
            [1.0 / (6.0 * math.pi * eta * a) - self.F[s, s, 1] for s, a in enumerate(self.radii)]
        )
        self._fuse(eta)

    def _fuse(self, eta):
        """Tables of the whole pair coefficients, for the pairs that do not overlap.

        PF[i, j, k] = F_RPY(r_k) - F_W(r_k) and PD[i, j, k] = (G - F)(r_k) / r_k^2 of the real
        kernel at the nodes r_k = (k - 1) dr_fused, dr_fused = dr / FUSED_REFINE, for
        r_k >= a_i + a_j (0 below): beyond the overlap the RPY tensor is smooth, so a pair costs
        one cubic interpolation instead of the closed form plus one of W
        (docs/numerics.md#real-space-pair-lists).  The finer nodes keep the interpolation error
        of the 1/r^3 part of (G - F)/r^2 near contact below that of W (W at the fine nodes is
        the interpolation of its own table).  k_fused[i, j]: the smallest index k whose
        interpolation stencil (entries k .. k + 3, the nodes (k - 1) .. (k + 2) dr_fused of a
        distance in [k, k + 1) dr_fused) lies entirely at r >= a_i + a_j.
        """
        ns, n = self.radii.size, self.F.shape[2] - 3
        self.dr_fused = self.dr / FUSED_REFINE
        self.inv_dr_fused = 1.0 / self.dr_fused
        nf = FUSED_REFINE * (n - 1) + 1
        r = (np.arange(nf + 3) - 1.0) * self.dr_fused
        self.PF = np.zeros((ns, ns, nf + 3))
        self.PD = np.zeros((ns, ns, nf + 3))
        self.k_fused = np.empty((ns, ns), dtype=np.int64)
        for i in range(ns):
            for j in range(ns):
                far = np.nonzero(r >= self.radii[i] + self.radii[j])[0]
                _fused_nodes(r, far, i, j, self.radii, self.F, self.G, self.inv_dr, eta, self.PF, self.PD)
                self.k_fused[i, j] = int(far[0])


#: The fused pair tables have FUSED_REFINE nodes per node of the W table.
FUSED_REFINE = 4


@njit(cache=True, inline="always")
def _table_FG(Ftab, Gtab, si, sj, inv_dr, r):
    t = r * inv_dr
    k = int(t)
    x = t - k
    l0 = -x * (x - 1.0) * (x - 2.0) / 6.0
    l1 = (x + 1.0) * (x - 1.0) * (x - 2.0) / 2.0
    l2 = -(x + 1.0) * x * (x - 2.0) / 2.0
    l3 = (x + 1.0) * x * (x - 1.0) / 6.0
    F = l0 * Ftab[si, sj, k] + l1 * Ftab[si, sj, k + 1] + l2 * Ftab[si, sj, k + 2] + l3 * Ftab[si, sj, k + 3]
    G = l0 * Gtab[si, sj, k] + l1 * Gtab[si, sj, k + 1] + l2 * Gtab[si, sj, k + 2] + l3 * Gtab[si, sj, k + 3]
    return F, G


@njit(cache=True, inline="always")
def _pair_coef(r, si, sj, radii, Ftab, Gtab, inv_dr, eta):
    FR, GR = rpy_FG(r, radii[si], radii[sj], eta)
    FW, GW = _table_FG(Ftab, Gtab, si, sj, inv_dr, r)
    return FR - FW, (GR - GW) - (FR - FW)


@njit(cache=True)
def _fused_nodes(r, nodes, si, sj, radii, Ftab, Gtab, inv_dr, eta, PF, PD):
    """PF, PD[si, sj, k] = F and (G - F)/r^2 of ``_pair_coef`` at the nodes r[k], k in nodes."""
    for k in nodes:
        F, D = _pair_coef(r[k], si, sj, radii, Ftab, Gtab, inv_dr, eta)
        PF[si, sj, k] = F
        PD[si, sj, k] = D / (r[k] * r[k])
