"""Steric blob-blob repulsion between blobs of different bodies (docs/numerics.md#steric-repulsion).

The pair potential of the paper, for blobs i and j of *different* bodies at distance r,

    psi(r) = psi0 exp(-(r - d0)/b)      for r >  d0,
    psi(r) = psi0 (1 + (d0 - r)/b)      for r <= d0,

with d0 = 2a and b = a/10 for equal blob radii a (psi0 = 0.011, table 1 of the paper).  The force
on i is f_i = -dpsi/dr (r_i - r_j)/r, so its magnitude is psi0/b exp(-(r - d0)/b) outside contact
and the constant psi0/b inside.

Unequal blob radii (a bidisperse sphere42 + cube125 suspension) use the natural generalisation
d0 = a_i + a_j and b = (b_i + b_j)/2 with b_i = b_over_a * a_i; for a_i = a_j it is the paper's
potential.  Pairs are dropped where the force magnitude is below ``FORCE_CUTOFF * psi0/b``, i.e. for
r > d0 + b ln(1/FORCE_CUTOFF) (about d0 + 27.6 b); the potential there is 1e-12 psi0.  Pairs within
one body are skipped (their forces cancel in the body force and torque).  Coincident blobs of
different bodies (r = 0) get no force: the direction is undefined.

Periodic boxes (L > 0) use the minimum image; L = None is unbounded space.  Neighbours come from a
cell list built on every call (O(N)); the pair kernels are numba.
"""

import math

import numba
import numpy as np

__all__ = [
    "steric_forces",
    "steric_energy",
    "body_forces_torques",
    "cutoff_distance",
    "PSI0",
    "B_OVER_A",
    "FORCE_CUTOFF",
]

PSI0 = 0.011
B_OVER_A = 0.1
FORCE_CUTOFF = 1e-12
_LOG_CUT = math.log(1.0 / FORCE_CUTOFF)


def cutoff_distance(radius, b_over_a=B_OVER_A):
    """Largest pair distance with a force above the truncation, for blob radii `radius`."""
    a = float(np.max(radius))
    return 2 * a + b_over_a * a * _LOG_CUT


# ---------------------------------------------------------------------------- cell list


@numba.njit(cache=True)
def _cell_list(r, origin, cell, ncell, periodic, L):
    """Counting sort of blobs into cells.

    Counting sort of blobs into cells: returns (order, start) with the blobs of cell c at
    order[start[c]:start[c+1]], cells numbered (ix * ny + iy) * nz + iz.
    """
    n = r.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cid = np.empty(n, dtype=np.int64)
    count = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        idx = 0
        for d in range(3):
            x = r[i, d] - origin[d]
            if periodic:
                x -= L * math.floor(x / L)
            k = int(x / cell[d])
            if k >= ncell[d]:
                k = ncell[d] - 1
            if k < 0:
                k = 0
            idx = idx * ncell[d] + k
        cid[i] = idx
        count[idx + 1] += 1
    for c in range(nc):
        count[c + 1] += count[c]
    start = count.copy()
    fill = count[:nc].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return order, start


@numba.njit(cache=True)
def _neighbour_offsets(n, periodic):
    """Distinct neighbour cell shifts along one axis of n cells, as (count, shifts[3])."""
    out = np.zeros(3, dtype=np.int64)
    m = 0
    for s in (-1, 0, 1):
        if periodic:
            if n == 1 and s != 0:
                continue
            if n == 2 and s == 1:
                continue
        out[m] = s
        m += 1
    return m, out


@numba.njit(cache=True)
def _pair_kernel(r, body, radius, L, periodic, origin, cell, ncell, psi0, b_over_a, want_energy, own, f):
    """Steric forces (and energy) over the cell pairs.

    Loop over each unordered cell pair once (neighbour c2 >= c1); adds forces into f and
    returns the total energy (if want_energy).  Pairs with neither blob in ``own`` are skipped
    and only the own blobs' forces are added: each own blob gets its pairs in the same order as
    with every blob own, so its force is bitwise the same.
    """
    order, start = _cell_list(r, origin, cell, ncell, periodic, L)
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    mx, ox = _neighbour_offsets(nx, periodic)
    my, oy = _neighbour_offsets(ny, periodic)
    mz, oz = _neighbour_offsets(nz, periodic)
    a_max = 0.0
    for i in range(r.shape[0]):
        a_max = max(a_max, radius[i])
    energy = 0.0
    for ix in range(nx):
        for iy in range(ny):
            for iz in range(nz):
                c1 = (ix * ny + iy) * nz + iz
                for sx in range(mx):
                    jx = ix + ox[sx]
                    if periodic:
                        jx %= nx
                    elif jx < 0 or jx >= nx:
                        continue
                    for sy in range(my):
                        jy = iy + oy[sy]
                        if periodic:
                            jy %= ny
                        elif jy < 0 or jy >= ny:
                            continue
                        for sz in range(mz):
                            jz = iz + oz[sz]
                            if periodic:
                                jz %= nz
                            elif jz < 0 or jz >= nz:
                                continue
                            c2 = (jx * ny + jy) * nz + jz
                            if c2 < c1:
                                continue
                            for p in range(start[c1], start[c1 + 1]):
                                i = order[p]
                                q0 = start[c2]
                                if c2 == c1:
                                    q0 = p + 1
                                for qq in range(q0, start[c2 + 1]):
                                    j = order[qq]
                                    if body[i] == body[j] or not (own[i] or own[j]):
                                        continue
                                    dx = r[i, 0] - r[j, 0]
                                    dy = r[i, 1] - r[j, 1]
                                    dz = r[i, 2] - r[j, 2]
                                    if periodic:
                                        dx -= L * np.rint(dx / L)
                                        dy -= L * np.rint(dy / L)
                                        dz -= L * np.rint(dz / L)
                                    d0 = radius[i] + radius[j]
                                    b = 0.5 * b_over_a * d0
                                    rc = d0 + b * _LOG_CUT
                                    r2 = dx * dx + dy * dy + dz * dz
                                    if r2 >= rc * rc or r2 == 0.0:
                                        continue
                                    rr = math.sqrt(r2)
                                    if rr > d0:
                                        e = math.exp(-(rr - d0) / b)
                                        fm = psi0 / b * e
                                        if want_energy:
                                            energy += psi0 * e
                                    else:
                                        fm = psi0 / b
                                        if want_energy:
                                            energy += psi0 * (1.0 + (d0 - rr) / b)
                                    s = fm / rr
                                    if own[i]:
                                        f[i, 0] += s * dx
                                        f[i, 1] += s * dy
                                        f[i, 2] += s * dz
                                    if own[j]:
                                        f[j, 0] -= s * dx
                                        f[j, 1] -= s * dy
                                        f[j, 2] -= s * dz
    return energy


def _grid(r, radius, L, b_over_a):
    """Cell-list geometry (periodic, origin, cell, ncell) with cells no smaller than the cutoff."""
    n = r.shape[0]
    rc = cutoff_distance(radius, b_over_a) if n else 1.0
    if L is not None:
        L = float(L)
        if not L > 0:
            raise ValueError(f"box side L must be positive or None, got {L}")
        if rc >= 0.5 * L:
            raise ValueError(f"steric cutoff {rc:.4g} must be below L/2 = {0.5 * L:.4g}")
        ncell = np.full(3, max(1, int(L / rc)), dtype=np.int64)
        return True, L, np.zeros(3), np.full(3, L / ncell[0]), ncell
    lo = r.min(axis=0) if n else np.zeros(3)
    ext = (r.max(axis=0) - lo) if n else np.zeros(3)
    ncell = np.maximum(1, (ext / rc).astype(np.int64))
    cap = 8 * n + 8  # a sparse cloud must not allocate a huge grid
    while np.prod(ncell) > cap:
        ncell = np.maximum(1, ncell // 2)
    cell = np.where(ncell > 1, ext / ncell, np.maximum(ext, rc)) + 1e-12
    cell = np.maximum(cell, rc)
    return False, 0.0, lo, cell, ncell


def _prepare(r, body, radius):
    r = np.ascontiguousarray(r, dtype=np.float64)
    body = np.ascontiguousarray(body, dtype=np.int64)
    radius = np.ascontiguousarray(np.broadcast_to(radius, body.shape), dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 3 or body.shape != (r.shape[0],):
        raise ValueError("r must be (N, 3) and body (N,)")
    return r, body, radius


def steric_forces(r, body, radius, L, psi0=PSI0, b_over_a=B_OVER_A, own=None):
    """Steric forces on the blobs, shape (N, 3).

    r (N, 3) blob positions (any image; the kernel wraps), body (N,) integer body ids (pairs with
    equal ids are skipped), radius (N,) blob radii (or a scalar), L the periodic box side or None
    for unbounded space.  The forces of each pair are equal and opposite.  own (N,) bool: only
    these blobs' forces are computed (the rows of the others are zero), bitwise as with all;
    None: all blobs.
    """
    r, body, radius = _prepare(r, body, radius)
    f = np.zeros_like(r)
    own = np.ones(r.shape[0], dtype=np.bool_) if own is None else np.ascontiguousarray(own, dtype=np.bool_)
    if r.shape[0] > 1:
        periodic, Lf, origin, cell, ncell = _grid(r, radius, L, b_over_a)
        _pair_kernel(
            r, body, radius, Lf, periodic, origin, cell, ncell, float(psi0), float(b_over_a), False, own, f
        )
    return f


def steric_energy(r, body, radius, L, psi0=PSI0, b_over_a=B_OVER_A):
    """Total steric energy sum over pairs of psi (same pairs and truncation as steric_forces)."""
    r, body, radius = _prepare(r, body, radius)
    if r.shape[0] < 2:
        return 0.0
    f = np.zeros_like(r)
    own = np.ones(r.shape[0], dtype=np.bool_)
    periodic, Lf, origin, cell, ncell = _grid(r, radius, L, b_over_a)
    return float(
        _pair_kernel(
            r, body, radius, Lf, periodic, origin, cell, ncell, float(psi0), float(b_over_a), True, own, f
        )
    )


def body_forces_torques(f_blob, r_blob, body, q, n_bodies, L):
    """Sum blob forces into body forces and torques.

    Sum blob forces into body forces F (n_bodies, 3) and torques T (n_bodies, 3) about the body
    centres q (n_bodies, 3); the lever arms r_i - q_p use the minimum image when L is not None.
    """
    f_blob = np.asarray(f_blob, dtype=float)
    body = np.asarray(body, dtype=np.int64)
    arm = np.asarray(r_blob, dtype=float) - np.asarray(q, dtype=float)[body]
    if L is not None:
        arm -= L * np.rint(arm / L)
    tau = np.cross(arm, f_blob)
    F = np.stack([np.bincount(body, f_blob[:, d], minlength=n_bodies) for d in range(3)], axis=1)
    T = np.stack([np.bincount(body, tau[:, d], minlength=n_bodies) for d in range(3)], axis=1)
    return F, T
