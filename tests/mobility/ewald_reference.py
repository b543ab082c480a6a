"""Slow, independent periodic RPY mobility product: classical Ewald sum (tests only).

Beenakker's split (C. W. J. Beenakker, J. Chem. Phys. 85, 1581 (1986)) of the Rotne-Prager tensor,
generalised to unequal radii by a^2 -> (a_i^2 + a_j^2)/2 (the far-field RPY tensor is
(1 + (a_i^2 + a_j^2)/6 nabla^2) applied to the Oseen tensor), with direct sums over real-space
images and over k-vectors (numpy, no FFT, no gridding), the self term, and the overlap
correction RPY_Zuk(r) - RP_far(r) for overlapping pairs (nearest image).  The k = 0 mode is
dropped.  Accuracy ~1e-13 with the default xi L = 5.  Costs O(N^2 n_images + N n_k).
"""

import math

import numpy as np
from scipy.special import erfc


def _rp_far(r, ai, aj, eta):
    """Far-field RP coefficients F (I - rr), G (rr) for r > 0."""
    c = 1.0 / (8.0 * math.pi * eta * r)
    s = (ai**2 + aj**2) / r**2
    return c * (1.0 + s / 3.0), c * (2.0 - 2.0 * s / 3.0)


def _rpy_zuk(r, ai, aj, eta):
    """Zuk et al. (2014) RPY coefficients for all r >= 0 (scalars)."""
    if r > ai + aj:
        return _rp_far(r, ai, aj, eta)
    if r > abs(ai - aj):
        c = 1.0 / (6.0 * math.pi * eta * ai * aj)
        i_coef = (16 * r**3 * (ai + aj) - ((ai - aj) ** 2 + 3 * r**2) ** 2) / (32 * r**3)
        rr_coef = 3 * ((ai - aj) ** 2 - r**2) ** 2 / (32 * r**3)
        return c * i_coef, c * (i_coef + rr_coef)
    m = 1.0 / (6.0 * math.pi * eta * max(ai, aj))
    return m, m


def ewald_rpy(x, f, a, L, eta=1.0, xi=None, r_images=None, k_cut=None):
    """The product u = M f for blobs at x (N, 3) with radii a (N,) in a periodic box of side L."""
    x = np.asarray(x, float)
    f = np.asarray(f, float)
    a = np.broadcast_to(np.asarray(a, float), (x.shape[0],)).copy()
    N = x.shape[0]
    xi = 5.0 / L if xi is None else xi
    rcut = 6.2 / xi if r_images is None else r_images
    kcut = 2.0 * xi * 6.4 if k_cut is None else k_cut
    u = np.zeros((N, 3))
    a2 = 0.5 * (a[:, None] ** 2 + a[None, :] ** 2)
    sp = math.sqrt(math.pi)
    # real space: sum over images
    nimg = int(math.ceil(rcut / L)) + 1
    d0 = x[:, None, :] - x[None, :, :]
    d0 -= L * np.round(d0 / L)
    for n in np.ndindex(2 * nimg + 1, 2 * nimg + 1, 2 * nimg + 1):
        shift = (np.array(n) - nimg) * L
        d = d0 + shift
        r = np.sqrt(np.sum(d * d, axis=-1))
        mask = (r < rcut) & (r > 0)
        if not mask.any():
            continue
        rm = np.where(mask, r, 1.0)
        e = np.exp(-(xi**2) * rm**2) / sp
        ec = erfc(xi * rm)
        cI = ec * (0.75 / rm + 0.5 * a2 / rm**3) + e * (
            4 * xi**7 * a2 * rm**4
            + 3 * xi**3 * rm**2
            - 20 * xi**5 * a2 * rm**2
            - 4.5 * xi
            + 14 * xi**3 * a2
            + xi * a2 / rm**2
        )
        cR = ec * (0.75 / rm - 1.5 * a2 / rm**3) + e * (
            -4 * xi**7 * a2 * rm**4
            - 3 * xi**3 * rm**2
            + 16 * xi**5 * a2 * rm**2
            + 1.5 * xi
            - 2 * xi**3 * a2
            - 3 * xi * a2 / rm**2
        )
        cI = np.where(mask, cI, 0.0) / (6 * math.pi * eta)
        cR = np.where(mask, cR, 0.0) / (6 * math.pi * eta)
        rhat = d / rm[..., None]
        rf = np.einsum("ijk,jk->ij", rhat, f)
        u += cI @ f + np.einsum("ij,ij,ijk->ik", cR, rf, rhat)
    # self term
    u += ((1 - 6 * xi * a / sp + 40 * xi**3 * a**3 / (3 * sp)) / (6 * math.pi * eta * a))[:, None] * f
    # overlap correction, nearest image
    r0 = np.sqrt(np.sum(d0 * d0, axis=-1))
    for i, j in zip(*np.nonzero((r0 < a[:, None] + a[None, :]) & ~np.eye(N, dtype=bool))):
        r = r0[i, j]
        if r > 0:
            Fz, Gz = _rpy_zuk(r, a[i], a[j], eta)
            Ff, Gf = _rp_far(r, a[i], a[j], eta)
            e = d0[i, j] / r
            u[i] += (Fz - Ff) * f[j] + ((Gz - Gf) - (Fz - Ff)) * e * (e @ f[j])
        else:
            raise ValueError("coincident blobs: the far-field split is singular")
    # wave space: direct sum over k-vectors
    nk = int(math.ceil(kcut * L / (2 * math.pi)))
    rng = np.arange(-nk, nk + 1)
    K = np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3) * (2 * math.pi / L)
    k2 = np.sum(K * K, axis=1)
    keep = (k2 > 0) & (k2 < kcut**2)
    K, k2 = K[keep], k2[keep]
    q = k2 / (4 * xi**2)
    base = (1 + q + 2 * q * q) * np.exp(-q) / (eta * L**3 * k2)
    khat = K / np.sqrt(k2)[:, None]
    phase = np.exp(-1j * (x @ K.T))  # (N, nk)
    for ai in np.unique(a):
        for aj in np.unique(a):
            sj = a == aj
            si = a == ai
            a2ij = 0.5 * (ai**2 + aj**2)
            S = phase[sj].T @ f[sj]  # (nk, 3)
            S = S - khat * np.sum(khat * S, axis=1)[:, None]
            S *= (base * (1 - a2ij * k2 / 3))[:, None]
            u[si] += np.real(np.conj(phase[si]) @ S)
    return u
