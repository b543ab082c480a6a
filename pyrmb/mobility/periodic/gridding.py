"""Gaussian spreading of blob forces onto the Ewald grid and interpolation of grid velocities.

The spreading kernel is the normalised Gaussian g(x) = (2 pi sigma^2)^(-3/2) exp(-|x|^2/(2 sigma^2))
truncated to P^3 nodes centred on the node nearest to the blob; interpolation uses the same weights
times h^3, so interpolation is the adjoint of spreading and the wave operator is symmetric.

Weights (P per direction, the Gaussian is separable) and node indices are computed once per
configuration by ``gaussian_weights`` and reused by every product.  Node indices point into the
target array: wrapped modulo M (replicated full grid) or, along x, into a slab extended by
(P-1)/2 ghost planes on each side (distributed grid; the blob must lie in the slab).

Grids are stored interleaved, shape (n_species, nx, ny, nz, 3).  Spreading runs in parallel over
blocks of x-planes at least 2 (P // 2) planes wide (P - 1 for the Gaussian's odd P; the ES window
of ``es_window`` shares these kernels, with even or odd P), even blocks first and odd blocks
second, so that no two threads ever write the same node.
"""

import math

import numpy as np
from numba import njit, prange

__all__ = ["gaussian_weights", "node_key", "colour_blocks", "spread", "interpolate"]


@njit(cache=True)
def _weights(x, L, M, h, P, sigma, x0, wrap_x, w, idx, centre):
    g = (P - 1) // 2
    norm = (2.0 * math.pi * sigma * sigma) ** (-0.5)
    inv2s2 = 0.5 / (sigma * sigma)
    for n in range(x.shape[0]):
        for d in range(3):
            xd = x[n, d] - L * math.floor(x[n, d] / L)
            i0 = int(math.floor(xd / h + 0.5))
            delta = xd - i0 * h
            i0 = i0 % M
            if d == 0:
                centre[n] = i0
            for p in range(P):
                dd = delta - (p - g) * h
                w[n, d, p] = norm * math.exp(-dd * dd * inv2s2)
                if d == 0 and not wrap_x:
                    idx[n, d, p] = i0 - x0 + p
                else:
                    idx[n, d, p] = (i0 + p - g) % M


def node_key(idx, P):
    """Sort key of the nearest node (x-major) of every blob, from the node indices."""
    g = (P - 1) // 2
    c = idx[:, :, g].astype(np.int64)
    ny = c[:, 1].max(initial=0) + 1
    nz = c[:, 2].max(initial=0) + 1
    return (c[:, 0] * ny + c[:, 1]) * nz + c[:, 2]


def gaussian_weights(x, L, M, P, sigma, x0=0, wrap_x=True):
    """Weights w (n, 3, P), node indices idx (n, 3, P) and the nearest x-node of every blob.

    wrap_x=False: x indices are local to a slab starting at global plane x0, extended by
    (P-1)/2 ghost planes (the blob's nearest node must be owned by the slab).
    """
    n = x.shape[0]
    w = np.empty((n, 3, P))
    idx = np.empty((n, 3, P), dtype=np.int32)
    centre = np.empty(n, dtype=np.int64)
    _weights(
        np.ascontiguousarray(x, dtype=float),
        float(L),
        int(M),
        L / M,
        int(P),
        float(sigma),
        int(x0),
        bool(wrap_x),
        w,
        idx,
        centre,
    )
    return w, idx, centre


def colour_blocks(centre, nx, P, key=None):
    """Order the blobs by blocks of x-planes (>= 2 (P // 2) planes, an even number of blocks).

    centre: nearest x-plane of each blob, local to the nx planes of the slab (or grid).
    key: optional finer sort key (nearest node, x-major), for cache reuse between blobs.
    Returns (order, block_start); with a single block spreading runs serially.
    """
    B = max(2 * (P // 2), 1)  # a blob writes the planes within P // 2 of its nearest one
    nb = nx // B
    if nb % 2:
        nb -= 1
    if nb < 2:
        nb = 1
    bid = np.minimum(centre // B, nb - 1) if nb > 1 else np.zeros_like(centre)
    if key is not None:
        pre = np.argsort(key, kind="stable")
        order = pre[np.argsort(bid[pre], kind="stable")].astype(np.int64)
    else:
        order = np.argsort(bid, kind="stable").astype(np.int64)
    block_start = np.zeros(nb + 1, dtype=np.int64)
    np.cumsum(np.bincount(bid, minlength=nb), out=block_start[1:])
    return order, block_start


@njit(cache=True)
def _spread_one(n, w, idx, sp, f, grid):
    P = w.shape[2]
    s = sp[n]
    f0, f1, f2 = f[n, 0], f[n, 1], f[n, 2]
    for p in range(P):
        ix = idx[n, 0, p]
        wx = w[n, 0, p]
        for q in range(P):
            iy = idx[n, 1, q]
            wxy = wx * w[n, 1, q]
            for r in range(P):
                iz = idx[n, 2, r]
                ww = wxy * w[n, 2, r]
                grid[s, ix, iy, iz, 0] += ww * f0
                grid[s, ix, iy, iz, 1] += ww * f1
                grid[s, ix, iy, iz, 2] += ww * f2


@njit(parallel=True, cache=True)
def _spread(order, block_start, w, idx, sp, f, grid):
    nb = block_start.size - 1
    if nb == 1:
        for e in range(block_start[0], block_start[1]):
            _spread_one(order[e], w, idx, sp, f, grid)
        return
    for colour in range(2):
        nbc = (nb - colour + 1) // 2
        for bb in prange(nbc):
            b = 2 * bb + colour
            for e in range(block_start[b], block_start[b + 1]):
                _spread_one(order[e], w, idx, sp, f, grid)


def spread(order, block_start, w, idx, species, f, grid):
    """Spread the forces: grid += sum over blobs of f * Gaussian (grid zeroed by the caller)."""
    _spread(order, block_start, w, idx, species, np.ascontiguousarray(f), grid)


@njit(parallel=True, cache=True)
def _interp(order, w, idx, sp, grid, scale, u):
    P = w.shape[2]
    for e in prange(order.size):
        n = order[e]
        s = sp[n]
        u0 = 0.0
        u1 = 0.0
        u2 = 0.0
        for p in range(P):
            ix = idx[n, 0, p]
            wx = w[n, 0, p]
            for q in range(P):
                row = grid[s, ix, idx[n, 1, q]]
                s0 = 0.0  # row sums: independent dependency chains
                s1 = 0.0
                s2 = 0.0
                for r in range(P):
                    iz = idx[n, 2, r]
                    wz = w[n, 2, r]
                    s0 += wz * row[iz, 0]
                    s1 += wz * row[iz, 1]
                    s2 += wz * row[iz, 2]
                wxy = wx * w[n, 1, q]
                u0 += wxy * s0
                u1 += wxy * s1
                u2 += wxy * s2
        u[n, 0] = scale * u0
        u[n, 1] = scale * u1
        u[n, 2] = scale * u2


def interpolate(order, w, idx, species, grid, h):
    """u_n = h^3 sum over nodes of Gaussian weight * grid velocity (blobs visited in order)."""
    u = np.empty((w.shape[0], 3))
    _interp(order, w, idx, species, grid, h**3, u)
    return u
