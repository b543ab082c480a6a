"""Pair statistics of body positions in a periodic box: g(r), g(z, r), coordination numbers.

The definitions are in docs/numerics.md#pair-distributions.  Plain numpy on position arrays; the
caller picks the frames (:mod:`pyrmb.analysis.ensemble` takes evenly spaced steady frames).
"""

from __future__ import annotations

import math

import numpy as np

from pyrmb.errors import UserError

__all__ = ["pair_distribution", "coordination_number", "rdf_peak"]


def _shell_volumes(r_edges) -> np.ndarray:
    """Exact volumes 4 pi (r2^3 - r1^3)/3 of the spherical shells between consecutive edges."""
    r_edges = np.asarray(r_edges, dtype=np.float64)
    return 4.0 * np.pi / 3.0 * (r_edges[1:] ** 3 - r_edges[:-1] ** 3)


def pair_distribution(q, L, dr=0.05, rmax=None, gzr_bins=(40, 80), pair_groups=None, chunk_pairs=2_000_000):
    """Radial g(r) and cylindrical g(z, r) of positions in a periodic box.

    Minimum-image displacements of all pairs i < j; g(r) = 2 n_pairs(r) / (F N(N-1)/V * V_shell)
    with the exact shell volume 4 pi (r2^3 - r1^3)/3, so an ideal gas gives 1 at every r
    (the N(N-1) instead of N^2 removes the finite-N bias).  g(z, r): z = z_j - z_i along gravity,
    r the horizontal distance, both orders of each pair counted, normalised by
    F N(N-1)/V * pi (r2^2 - r1^2) dz.

    Parameters
    ----------
    q : array_like, shape (F, M, 3)
        Body centres of F frames, in units of R.
    L : float
        Side of the periodic box, in units of R (> 0).
    dr : float
        Width of the g(r) bins, in units of R.
    rmax : float, optional
        Largest distance, at most (and by default) L/2.
    gzr_bins : (int, int)
        Numbers of bins of g(z, r) in r (over [0, rmax)) and in z (over [-rmax, rmax)).
    pair_groups : list of array_like of bool, each shape (M,), optional
        g(r) is computed for the pairs within each group; None: one group of all bodies.
    chunk_pairs : int
        Pair displacements held in memory at once (frames are processed in chunks).

    Returns
    -------
    dict
        ``r_edges`` (Nr + 1,), ``g`` and ``counts`` (G, Nr) per group, ``gzr_r_edges``
        (Nrc + 1,), ``gzr_z_edges`` (Nzc + 1,), ``gzr`` (Nzc, Nrc) of all bodies, ``n_frames``
        F and ``n_bodies`` (G,), the bodies of each group.

    Raises
    ------
    UserError
        Free space (L <= 0), fewer than two bodies or no frame.
    """
    q = np.asarray(q, dtype=np.float64)
    F, M, _ = q.shape
    if not L > 0:
        raise UserError("g(r) needs a periodic box (L = 0 means free space)")
    if M < 2 or F < 1:
        raise UserError("g(r) needs at least two bodies and one frame")
    half = 0.5 * L
    rmax = half if rmax is None else min(float(rmax), half)
    nr = max(1, int(math.floor(rmax / dr + 1e-9)))
    r_edges = np.arange(nr + 1) * dr
    nrc, nzc = gzr_bins
    gr_edges = np.linspace(0.0, rmax, nrc + 1)
    gz_edges = np.linspace(-rmax, rmax, nzc + 1)
    if pair_groups is None:
        pair_groups = [np.ones(M, dtype=bool)]
    iu, ju = np.triu_indices(M, 1)
    P = iu.size
    pg = np.stack([m[iu] & m[ju] for m in pair_groups])  # (G, P)
    G = pg.shape[0]
    counts = np.zeros((G, nr))
    gzr_counts = np.zeros(nzc * nrc)
    fchunk = max(1, chunk_pairs // P)
    for a in range(0, F, fchunk):
        qa = q[a : a + fchunk]
        d = qa[:, ju] - qa[:, iu]  # (f, P, 3)
        d -= L * np.round(d / L)
        rh2 = d[..., 0] ** 2 + d[..., 1] ** 2
        r = np.sqrt(rh2 + d[..., 2] ** 2)
        k = np.floor(r / dr).astype(np.int64)
        for g in range(G):
            kg = k[:, pg[g]].ravel()
            kg = kg[kg < nr]
            counts[g] += np.bincount(kg, minlength=nr)
        # cylindrical, both orders (z and -z)
        rh = np.sqrt(rh2).ravel()
        dz = d[..., 2].ravel()
        ir = np.floor(rh / (rmax / nrc)).astype(np.int64)
        ok = ir < nrc
        for zz in (dz, -dz):
            iz = np.floor((zz + rmax) / (2 * rmax / nzc)).astype(np.int64)
            sel = ok & (iz >= 0) & (iz < nzc)
            gzr_counts += np.bincount(iz[sel] * nrc + ir[sel], minlength=nzc * nrc)
    V = L**3
    shell = _shell_volumes(r_edges)
    ng = np.array([m.sum() for m in pair_groups], dtype=np.float64)
    dens = F * ng * (ng - 1.0) / V  # F N(N-1)/V per group
    with np.errstate(divide="ignore", invalid="ignore"):
        g = 2.0 * counts / (dens[:, None] * shell[None, :])
    ann = np.pi * (gr_edges[1:] ** 2 - gr_edges[:-1] ** 2)
    dz_w = gz_edges[1] - gz_edges[0]
    gzr = gzr_counts.reshape(nzc, nrc) / (F * M * (M - 1.0) / V * ann[None, :] * dz_w)
    return {
        "r_edges": r_edges,
        "g": g,
        "counts": counts,
        "gzr_r_edges": gr_edges,
        "gzr_z_edges": gz_edges,
        "gzr": gzr,
        "n_frames": F,
        "n_bodies": ng,
    }


def coordination_number(r_edges, g, n_bodies, V, r_lo, r_hi) -> float:
    """Mean number of neighbours at distances r_lo <= r < r_hi.

    Parameters
    ----------
    r_edges : array_like, shape (Nr + 1,)
        Bin edges of g, in units of R.
    g : array_like, shape (Nr,)
        g(r) of one group.
    n_bodies : float
        Bodies N of the group.
    V : float
        Box volume, in units of R^3.
    r_lo, r_hi : float
        The distance range (bins whose midpoint lies in it), in units of R.

    Returns
    -------
    float
        (N-1)/V * sum of g V_shell over those bins.
    """
    shell = _shell_volumes(r_edges)
    r_edges = np.asarray(r_edges)
    mid = 0.5 * (r_edges[1:] + r_edges[:-1])
    sel = (mid >= r_lo) & (mid < r_hi)
    return float((n_bodies - 1.0) / V * np.sum(np.asarray(g)[sel] * shell[sel]))


def rdf_peak(r_edges, g) -> float:
    """Position of the largest value of g(r): the centre of its bin.

    Parameters
    ----------
    r_edges : array_like, shape (Nr + 1,)
        Bin edges of g, in units of R.
    g : array_like, shape (Nr,)
        g(r) of one group.

    Returns
    -------
    float
        r/R of the first bin with the largest finite g (NaN when no bin has a finite g).
    """
    r_edges = np.asarray(r_edges, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    ok = np.isfinite(g)
    if not np.any(ok):
        return float("nan")
    k = int(np.argmax(np.where(ok, g, -np.inf)))
    return float(0.5 * (r_edges[k] + r_edges[k + 1]))
