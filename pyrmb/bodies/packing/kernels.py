"""Numba kernels of the hard-particle Monte Carlo: pair separations, cell lists, trial moves.

All the compiled code of pyrmb.bodies.packing lives in this one file on purpose: numba's on-disk cache
(``cache=True``) is invalidated only when the file of the cached function changes, and it freezes
module globals (_SPHERE, _CUBE, _EPS) as constants, so a kernel calling a kernel of another file
could silently keep a stale compiled copy of it.

Arrays: q (M, 3) centres, R (M, 3, 3) rotation matrices (columns: body axes), kind (M,) _SPHERE or
_CUBE, half (M,) radius or half-side, circ (M,) circumradius; L the box side (minimum image).
"""

import math

import numba
import numpy as np

_SPHERE, _CUBE = 0, 1
_KINDS = {"sphere": _SPHERE, "cube": _CUBE}
_EPS = 1e-12  # added to |R_ij| in the separating-axis test (parallel edges)


# ------------------------------------------------------------------ geometry


@numba.njit(cache=True)
def _rot_from_quat(t, R):
    """Rotation matrix of the unit quaternion t (4,) into R (3, 3), in place."""
    w, x, y, z = t[0], t[1], t[2], t[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(cache=True)
def _relative_frame(d, R, ia, ib, C, Ca, t):
    """Cube B in the frame of cube A (in place): t = A^T d, C = A^T B, Ca = |C| + _EPS."""
    for k in range(3):
        t[k] = R[ia, 0, k] * d[0] + R[ia, 1, k] * d[1] + R[ia, 2, k] * d[2]
        for m in range(3):
            C[k, m] = R[ia, 0, k] * R[ib, 0, m] + R[ia, 1, k] * R[ib, 1, m] + R[ia, 2, k] * R[ib, 2, m]
            Ca[k, m] = abs(C[k, m]) + _EPS


@numba.njit(cache=True)
def _sat_separation(d, R, ia, ib, ea, eb, C, Ca, t):
    """Separating-axis test of two cubes.

    Parameters
    ----------
    d : ndarray, shape (3,)
        Centre offset c_B - c_A.
    R : ndarray, shape (M, 3, 3)
        Rotation matrices; A = R[ia], B = R[ib], columns the body axes.
    ia, ib : int
    ea, eb : float
        Half-sides.
    C, Ca, t : ndarray, shapes (3, 3), (3, 3), (3,)
        Work arrays.

    Returns
    -------
    float
        The largest separation of the projections over the 15 axes, normalised by the axis
        length: > 0 means disjoint (and is a lower bound of the distance), <= 0 overlapping.
    """
    _relative_frame(d, R, ia, ib, C, Ca, t)
    best = -1e300
    for k in range(3):  # faces of A
        s = abs(t[k]) - (ea + eb * (Ca[k, 0] + Ca[k, 1] + Ca[k, 2]))
        best = max(best, s)
    for m in range(3):  # faces of B
        tb = t[0] * C[0, m] + t[1] * C[1, m] + t[2] * C[2, m]
        s = abs(tb) - (ea * (Ca[0, m] + Ca[1, m] + Ca[2, m]) + eb)
        best = max(best, s)
    for i in range(3):  # edge x edge
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            ra = ea * (Ca[i2, j] + Ca[i1, j])
            rb = eb * (Ca[i, j2] + Ca[i, j1])
            s = abs(t[i2] * C[i1, j] - t[i1] * C[i2, j]) - (ra + rb)
            norm2 = 1.0 - C[i, j] * C[i, j]
            if norm2 > 1e-12:  # parallel edges: covered by the face axes
                best = max(best, s / math.sqrt(norm2))
    return best


@numba.njit(cache=True)
def _sphere_cube_gap(d, R, ib, r, e):
    """Distance from a sphere to a cube minus the sphere's radius.

    Parameters
    ----------
    d : ndarray, shape (3,)
        Sphere centre minus cube centre.
    R : ndarray, shape (M, 3, 3)
    ib : int
        The cube's index (axes R[ib]).
    r, e : float
        Sphere radius, cube half-side.

    Returns
    -------
    float
        Negative for an overlap; for a centre inside the cube, -r - depth.
    """
    dist2 = 0.0
    inside = 1e300
    for m in range(3):
        x = R[ib, 0, m] * d[0] + R[ib, 1, m] * d[1] + R[ib, 2, m] * d[2]
        ax = abs(x)
        if ax > e:
            dist2 += (ax - e) ** 2
        inside = min(inside, e - ax)
    if dist2 > 0:
        return math.sqrt(dist2) - r
    return -r - inside


@numba.njit(cache=True)
def _work():
    """Work arrays of _pair_gap: d (3), t (3), C (3, 3), Ca (3, 3)."""
    return np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))


@numba.njit(cache=True)
def _pair_gap(i, j, q, R, kind, half, circ, L, exact, d, t, C, Ca):
    """Separation of particles i and j (minimum image): > 0 disjoint, <= 0 overlapping.

    Pairs farther apart than the sum of circumradii return the centre-distance bound unless
    `exact`.  d, t, C, Ca are work arrays (from :func:`_work`); the other arrays as in the module
    docstring.
    """
    dx = q[j, 0] - q[i, 0]
    dy = q[j, 1] - q[i, 1]
    dz = q[j, 2] - q[i, 2]
    dx -= L * math.floor(dx / L + 0.5)
    dy -= L * math.floor(dy / L + 0.5)
    dz -= L * math.floor(dz / L + 0.5)
    r2 = dx * dx + dy * dy + dz * dz
    reach = circ[i] + circ[j]
    if r2 >= reach * reach and not exact:
        return 1.0
    rr = math.sqrt(r2)
    ki = kind[i]
    kj = kind[j]
    if ki == _SPHERE and kj == _SPHERE:
        return rr - half[i] - half[j]
    d[0] = dx
    d[1] = dy
    d[2] = dz
    if ki == _CUBE and kj == _CUBE:
        return _sat_separation(d, R, i, j, half[i], half[j], C, Ca, t)
    if ki == _SPHERE:  # d = c_cube - c_sphere
        for k in range(3):
            d[k] = -d[k]
        return _sphere_cube_gap(d, R, j, half[i], half[j])
    return _sphere_cube_gap(d, R, i, half[j], half[i])


@numba.njit(cache=True)
def _overlap_pairs_brute(q, R, kind, half, circ, L):
    """All overlapping pairs by an all-pairs loop (the final exact check).

    Returns
    -------
    pairs : list of tuple
        (i, j, gap) of each overlapping pair, i < j.
    min_gap : float
        Smallest gap over all pairs.
    """
    n = q.shape[0]
    out = []
    gmin = 1e300
    d, t, C, Ca = _work()
    for i in range(n):
        for j in range(i + 1, n):
            g = _pair_gap(i, j, q, R, kind, half, circ, L, True, d, t, C, Ca)
            if g <= 0.0:
                out.append((i, j, g))
            gmin = min(gmin, g)
    return out, gmin


@numba.njit(cache=True)
def _sphere_cube_critical(d, R, ib, r, e):
    """Largest s with the sphere at s d (relative to the cube centre) overlapping the cube."""
    lo = 0.0
    nd = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    hi = (math.sqrt(3.0) * e + r) / nd
    p = np.empty(3)
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        for k in range(3):
            p[k] = mid * d[k]
        if _sphere_cube_gap(p, R, ib, r, e) <= 0.0:
            lo = mid
        else:
            hi = mid
    return hi


@numba.njit(cache=True)
def _cube_cube_critical(d, R, ia, ib, ea, eb, C, Ca, t):
    """Largest s with cubes at centre offset s d overlapping, orientations fixed.

    Along each of the 15 axes n the projections separate iff s |d.n| > r_n, so s is
    min_n r_n / |d.n|.
    """
    _relative_frame(d, R, ia, ib, C, Ca, t)
    best = 1e300
    for k in range(3):
        p = abs(t[k])
        if p > 0:
            best = min(best, (ea + eb * (Ca[k, 0] + Ca[k, 1] + Ca[k, 2])) / p)
    for m in range(3):
        p = abs(t[0] * C[0, m] + t[1] * C[1, m] + t[2] * C[2, m])
        if p > 0:
            best = min(best, (ea * (Ca[0, m] + Ca[1, m] + Ca[2, m]) + eb) / p)
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            if 1.0 - C[i, j] * C[i, j] <= 1e-12:
                continue
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            p = abs(t[i2] * C[i1, j] - t[i1] * C[i2, j])
            if p > 0:
                r = ea * (Ca[i2, j] + Ca[i1, j]) + eb * (Ca[i, j2] + Ca[i, j1])
                best = min(best, r / p)
    return best


@numba.njit(cache=True)
def _critical_scale(q, R, kind, half, circ, L, s_min):
    """Largest factor s >= s_min at which rescaling all centres (and L) by s makes a pair overlap.

    All pairs, orientations fixed; s_min if no pair overlaps down to s_min.
    """
    n = q.shape[0]
    d = np.empty(3)
    t = np.empty(3)
    C = np.empty((3, 3))
    Ca = np.empty((3, 3))
    worst = s_min
    for i in range(n):
        for j in range(i + 1, n):
            r2 = 0.0
            for k in range(3):
                x = q[j, k] - q[i, k]
                x -= L * np.rint(x / L)
                d[k] = x
                r2 += x * x
            rr = math.sqrt(r2)
            if rr * s_min >= circ[i] + circ[j]:
                continue
            if kind[i] == _SPHERE and kind[j] == _SPHERE:
                sc = (half[i] + half[j]) / rr
            elif kind[i] == _CUBE and kind[j] == _CUBE:
                sc = _cube_cube_critical(d, R, i, j, half[i], half[j], C, Ca, t)
            elif kind[i] == _SPHERE:
                for k in range(3):
                    d[k] = -d[k]
                sc = _sphere_cube_critical(d, R, j, half[i], half[j])
            else:
                sc = _sphere_cube_critical(d, R, i, half[j], half[i])
            worst = max(worst, sc)
    return worst


# ------------------------------------------------------------------ cell list and MC kernels


@numba.njit(cache=True)
def _cell_index(x, L, nc):
    """Flat index of the cell of position x (3,), wrapped into the box."""
    idx = 0
    for k in range(3):
        y = x[k] - L * math.floor(x[k] / L)
        c = int(y / L * nc)
        if c >= nc:
            c = nc - 1
        idx = idx * nc + c
    return idx


@numba.njit(cache=True)
def _build_cells(q, L, nc, cap):
    """Fixed-capacity cell lists.

    Returns
    -------
    members : ndarray of int64, shape (nc**3, cap)
    count : ndarray of int64, shape (nc**3,)
        Particles per cell; count[0] = -1 if a cell overflows.
    cell_of : ndarray of int64, shape (M,)
    """
    n = q.shape[0]
    members = np.empty((nc * nc * nc, cap), dtype=np.int64)
    count = np.zeros(nc * nc * nc, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = _cell_index(q[i], L, nc)
        if count[c] >= cap:
            count[0] = -1
            return members, count, cell_of
        members[c, count[c]] = i
        count[c] += 1
        cell_of[i] = c
    return members, count, cell_of


@numba.njit(cache=True)
def _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
    """Does particle i (at its current q, R) overlap any other particle?  d..Ca: _work()."""
    lo = -1 if nc >= 3 else 0
    hi = 1 if nc >= 2 else 0
    c0 = 0
    c1 = 0
    c2 = 0
    for k in range(3):
        y = q[i, k] - L * math.floor(q[i, k] / L)
        c = min(int(y / L * nc), nc - 1)
        if k == 0:
            c0 = c
        elif k == 1:
            c1 = c
        else:
            c2 = c
    for a in range(lo, hi + 1):
        for b in range(lo, hi + 1):
            for g in range(lo, hi + 1):
                c = (((c0 + a) % nc) * nc + (c1 + b) % nc) * nc + (c2 + g) % nc
                for p in range(count[c]):
                    j = members[c, p]
                    if j != i and _pair_gap(i, j, q, R, kind, half, circ, L, False, d, t, C, Ca) <= 0.0:
                        return True
    return False


@numba.njit(cache=True)
def _any_overlap_cells(q, R, kind, half, circ, L, nc, cap):
    """Whether any pair overlaps, with cell lists (True also if a cell overflows)."""
    members, count, cell_of = _build_cells(q, L, nc, cap)
    if count[0] < 0:
        return True
    d, t, C, Ca = _work()
    for i in range(q.shape[0]):
        if _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            return True
    return False


@numba.njit(cache=True)
def _mc_moves(
    q, theta, R, disp, kind, half, circ, L, nc, members, count, cell_of, pick, u, step, rot_step, tally
):
    """Metropolis trial moves of hard particles, in place.

    Parameters
    ----------
    pick : ndarray of int64, shape (T,)
        Particle of each trial move.
    u : ndarray, shape (T, 5)
        Uniform random numbers of each move.
    tally : ndarray of int64, shape (4,)
        Translations tried, accepted, rotations tried, accepted (updated in place).
    disp : ndarray, shape (M, 3)
        Accumulates the unwrapped displacement of each centre.
    """
    old_q = np.empty(3)
    old_t = np.empty(4)
    old_R = np.empty((3, 3))
    nt = np.empty(4)
    d, t, C, Ca = _work()
    for s in range(pick.shape[0]):
        i = pick[s]
        rotate = kind[i] == _CUBE and u[s, 0] < 0.5
        old_q[:] = q[i]
        old_t[:] = theta[i]
        old_R[:, :] = R[i]
        if rotate:
            cz = 2.0 * u[s, 1] - 1.0
            sz = math.sqrt(max(0.0, 1.0 - cz * cz))
            ph = 2.0 * math.pi * u[s, 2]
            ang = rot_step * (2.0 * u[s, 3] - 1.0)
            c = math.cos(0.5 * ang)
            sn = math.sin(0.5 * ang)
            pw, px, py, pz = c, sn * sz * math.cos(ph), sn * sz * math.sin(ph), sn * cz
            tw, tx, ty, tz = old_t[0], old_t[1], old_t[2], old_t[3]
            nt[0] = pw * tw - px * tx - py * ty - pz * tz
            nt[1] = pw * tx + px * tw + py * tz - pz * ty
            nt[2] = pw * ty - px * tz + py * tw + pz * tx
            nt[3] = pw * tz + px * ty - py * tx + pz * tw
            nrm = math.sqrt(nt[0] ** 2 + nt[1] ** 2 + nt[2] ** 2 + nt[3] ** 2)
            for k in range(4):
                theta[i, k] = nt[k] / nrm
            _rot_from_quat(theta[i], R[i])
            tally[2] += 1
        else:
            for k in range(3):
                x = old_q[k] + step * (2.0 * u[s, 1 + k] - 1.0)
                q[i, k] = x - L * math.floor(x / L)
            tally[0] += 1
        if _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            q[i] = old_q
            theta[i] = old_t
            R[i] = old_R
            continue
        if rotate:
            tally[3] += 1
            continue
        tally[1] += 1
        for k in range(3):
            dx = q[i, k] - old_q[k]
            disp[i, k] += dx - L * np.rint(dx / L)
        c_new = _cell_index(q[i], L, nc)
        c_old = cell_of[i]
        if c_new != c_old:
            for p in range(count[c_old]):
                if members[c_old, p] == i:
                    members[c_old, p] = members[c_old, count[c_old] - 1]
                    break
            count[c_old] -= 1
            members[c_new, count[c_new]] = i
            count[c_new] += 1
            cell_of[i] = c_new


# ------------------------------------------------------------------ random insertion


@numba.njit(cache=True)
def _first_free(i, cand, q, R, kind, half, circ, L, nc, members, count):
    """First candidate centre at which particle i overlaps none of the particles in the cell lists.

    Parameters
    ----------
    cand : ndarray, shape (K, 3)
        Candidate centres.

    Returns
    -------
    int
        Index k of that candidate (q[i] is left at it), or -1 (q[i] overwritten).
    """
    d, t, C, Ca = _work()
    for k in range(cand.shape[0]):
        q[i] = cand[k]
        if not _collides(i, q, R, kind, half, circ, L, nc, members, count, d, t, C, Ca):
            return k
    return -1
