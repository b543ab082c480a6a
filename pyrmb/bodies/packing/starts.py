"""Starting states of the hard-particle Monte Carlo: random sequential insertion and lattices.

Insertion places the particles one by one (largest circumradius first) at random centres and
orientations.  A lattice start fills a simple cubic, bcc or fcc lattice (the one needing the least
room) to the count with the species shuffled over randomly chosen sites; cubes get random
orientations where they fit and stay aligned elsewhere.
"""

import math

import numpy as np

from pyrmb.bodies import quaternion
from pyrmb.bodies.packing.geometry import cell_grid, particle_arrays
from pyrmb.bodies.packing.kernels import (
    _CUBE,
    _any_overlap_cells,
    _build_cells,
    _cell_index,
    _collides,
    _first_free,
    _work,
)

__all__ = ["lattice_state", "insertion_state"]


def _lattices(n_sites_min):
    """Candidate lattices: (name, unit-cell basis in cell units, cells per side)."""
    out = []
    for name, basis in (
        ("sc", [[0, 0, 0]]),
        ("bcc", [[0, 0, 0], [0.5, 0.5, 0.5]]),
        ("fcc", [[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]),
    ):
        basis = np.array(basis, dtype=float)
        n = int(math.ceil((n_sites_min / len(basis)) ** (1.0 / 3.0) - 1e-9))
        while len(basis) * n**3 < n_sites_min:
            n += 1
        out.append((name, basis, n))
    return out


def lattice_state(shapes, species, L, rng):
    """A lattice filled to the count, species shuffled over randomly chosen sites.

    Of sc, bcc and fcc the lattice that needs the least room is used.  Cubes get random
    orientations where they fit (tried in site order), else stay aligned.

    Parameters
    ----------
    shapes : sequence of HardShape
    species : ndarray of int, shape (M,)
        Indices into `shapes`.
    L : float
        Box side.
    rng : numpy.random.Generator

    Returns
    -------
    q : ndarray, shape (M, 3)
        Centres in the grown box.
    theta : ndarray, shape (M, 4)
    grow : float
        Factor by which L must grow for the lattice to be free of overlaps (1.0 if it fits).
    name : str
        'sc', 'bcc' or 'fcc'.
    """
    M = len(species)
    kind, half, circ = particle_arrays(shapes, species)
    best = None
    for name, basis, n in _lattices(M):
        cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
        sites = (cells[:, None, :] + basis[None, :, :] + 0.25).reshape(-1, 3) / n
        chosen = np.sort(rng.choice(len(sites), size=M, replace=False))
        frac = sites[chosen]  # fractional coordinates
        theta = np.tile(quaternion.IDENTITY, (M, 1))
        grow = _fit_factor(frac, kind, half, circ, L, theta)
        if best is None or grow < best[0]:
            best = (grow, frac, name)
    grow, frac, name = best
    Lg = L * grow
    q = np.ascontiguousarray(frac * Lg)
    theta = np.tile(quaternion.IDENTITY, (M, 1))
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    nc, cap = cell_grid(Lg, circ, half, M)
    members, count, _ = _build_cells(q, Lg, nc, cap)
    trial = quaternion.random_unit(rng, M)
    for i in range(M):
        if kind[i] != _CUBE:
            theta[i] = trial[i]  # spheres: any orientation
            continue
        old = R[i].copy()
        R[i] = quaternion.rotation_matrix(trial[i])
        if _collides(i, q, R, kind, half, circ, Lg, nc, members, count, *_work()):
            R[i] = old
        else:
            theta[i] = trial[i]
    return q, theta, grow, name


def _fit_factor(frac, kind, half, circ, L, theta):
    """Smallest factor g >= 1 (to 0.2%) such that the aligned lattice frac * L g has no overlap."""
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    M = len(frac)

    def ok(g):
        nc, cap = cell_grid(L * g, circ, half, M)
        return not _any_overlap_cells(np.ascontiguousarray(frac * L * g), R, kind, half, circ, L * g, nc, cap)

    if ok(1.0):
        return 1.0
    g = 1.0
    while not ok(g):
        g *= 1.02
    return g * 1.002


def insertion_state(shapes, species, L, rng, attempts=20000):
    """Random sequential insertion, largest circumradius first.

    Parameters
    ----------
    shapes, species, L, rng
        As for :func:`lattice_state`.
    attempts : int
        Trial centres per particle (tried in batches of 256).

    Returns
    -------
    tuple or None
        (q (M, 3), theta (M, 4)), or None if a particle could not be placed.
    """
    M = len(species)
    kind, half, circ = particle_arrays(shapes, species)
    q = np.full((M, 3), np.nan)
    theta = quaternion.random_unit(rng, M)
    R = np.ascontiguousarray(quaternion.rotation_matrix(theta))
    nc, cap = cell_grid(L, circ, half, M)
    members = np.empty((nc**3, cap), dtype=np.int64)
    count = np.zeros(nc**3, dtype=np.int64)
    order = np.argsort(-circ, kind="stable")
    for i in order:
        for _ in range(max(1, attempts // 256)):
            cand = rng.random((256, 3)) * L
            k = _first_free(i, cand, q, R, kind, half, circ, L, nc, members, count)
            if k >= 0:
                q[i] = cand[k]
                c = _cell_index(q[i], L, nc)
                if count[c] >= cap:
                    return None
                members[c, count[c]] = i
                count[c] += 1
                break
        else:
            return None
    return q, theta
