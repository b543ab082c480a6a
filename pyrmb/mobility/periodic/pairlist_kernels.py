"""Compiled kernels of the real-space pair lists (pyrmb.mobility.periodic.pairlist).

The numba kernels of :class:`pyrmb.mobility.periodic.pairlist.NeighbourList`: the candidate search with
cell lists or over all images (``_build``), the canonical order of each target's candidates
(``_canonical_order``), the selection of the pairs within r_c with their coefficients
(``_activate``) and the real-space product (``_apply``); with cell lists each pair is stored
once (``_build`` with ``once`` counts, ``_fill_once`` fills in key order, ``_apply_once``);
docs/numerics.md#real-space-pair-lists.
They call one another only within this file (and ``realspace._pair_coef``, the tabulated pair
kernel), so numba's on-disk cache of a kernel is invalidated with the file that holds its
callees, except for a change of ``realspace._pair_coef`` alone (as before the split).
"""

import math

import numpy as np
from numba import njit, prange

from pyrmb.mobility.periodic.realspace import _pair_coef, _table_FG


@njit(cache=True, inline="always")
def _cell_gap(x, k, w, slack):
    """Distance along one axis from x to the cell [k w, (k+1) w) (unwrapped k), less slack."""
    lo = k * w - x
    hi = x - (k + 1) * w
    return max(0.0, lo - slack, hi - slack)


@njit(cache=True, inline="always")
def _near_cells(x0, y0, z0, L, nc, span, rc2, near):
    """The cells to search around (x0, y0, z0): ids into near, returns their count.

    The (2 span + 1)^3 cells around the point's cell (distinct: nc >= 2 span + 1), except those
    whose box is rc or more away (rc2 = rc^2; a slack of 1e-9 L against the round-off of the
    cell assignment never prunes a cell wrongly).
    """
    w = L / nc
    slack = 1e-9 * L
    cx = min(int(x0 / L * nc), nc - 1)
    cy = min(int(y0 / L * nc), nc - 1)
    cz = min(int(z0 / L * nc), nc - 1)
    n = 0
    for dx in range(-span, span + 1):
        gx = _cell_gap(x0, cx + dx, w, slack)
        for dy in range(-span, span + 1):
            gy = _cell_gap(y0, cy + dy, w, slack)
            for dz in range(-span, span + 1):
                gz = _cell_gap(z0, cz + dz, w, slack)
                if gx * gx + gy * gy + gz * gz < rc2:
                    near[n] = (((cx + dx) % nc) * nc + (cy + dy) % nc) * nc + (cz + dz) % nc
                    n += 1
    return n


@njit(cache=True, inline="always")
def _put(nbr, shift, at, j, sx, sy, sz):
    """Store candidate j with its image shift (sx, sy, sz) in slot `at`."""
    nbr[at] = j
    shift[at, 0] = sx
    shift[at, 1] = sy
    shift[at, 2] = sz


@njit(parallel=True, cache=True)
def _build(xt, gt, tb, xs, sb, L, rc, nc, span, cstart, corder, start, nbr, shift, fill, once, key, own):
    """Count (fill=False) or fill (fill=True) the candidate list of the targets xt (pairs < rc).

    Cells of side L/nc >= rc/span; the (2 span + 1)^3 cells around a target's cell are searched
    (nc >= 2 span + 1, so they are distinct), except those whose box is rc or more from the
    target (a pair within rc lies in the cell copy at its minimum image, which is kept, so the
    list and its order are those of the full search); nc = 1 means all pairs and images.
    Here rc is the list radius r_c + skin; ``_activate`` keeps the pairs within r_c.
    tb, sb: body ids of the targets and sources; with cell lists a pair of one body (tb[t] ==
    sb[j] >= 0) is left out (``rigid_pairs`` sums it); -1 keeps every pair.
    once (cell lists): the targets are the sources themselves (xt = xs, gt = 0..n_s-1), and row t
    keeps only the sources j with key[j] > key[t] and own[t] or own[j]: every pair with a blob of
    this rank once, in the row of its smaller key (docs/numerics.md#each-pair-stored-once).
    """
    nt = xt.shape[0]
    rc2 = rc * rc
    hL = 0.5 * L  # positions in [0, L): one image shift at most
    nimg = int(math.ceil(rc / L)) + 1
    for t in prange(nt):
        n = 0
        pos = start[t]
        x0, y0, z0 = xt[t, 0], xt[t, 1], xt[t, 2]
        if nc >= 3:
            near = np.empty((2 * span + 1) ** 3, dtype=np.int64)
            for k in range(_near_cells(x0, y0, z0, L, nc, span, rc2, near)):
                c = near[k]
                for e in range(cstart[c], cstart[c + 1]):
                    j = corder[e]
                    if j == gt[t] or (tb[t] >= 0 and tb[t] == sb[j]):
                        continue
                    if once and (key[j] <= key[t] or not (own[t] or own[j])):
                        continue
                    sx, sy, sz, r2 = _min_image(x0, y0, z0, xs[j, 0], xs[j, 1], xs[j, 2], L, hL)
                    if r2 < rc2:
                        if fill:
                            _put(nbr, shift, pos + n, j, sx, sy, sz)
                        n += 1
        else:
            for j in range(xs.shape[0]):
                for sx in range(-nimg, nimg + 1):
                    for sy in range(-nimg, nimg + 1):
                        for sz in range(-nimg, nimg + 1):
                            if j == gt[t] and sx == 0 and sy == 0 and sz == 0:
                                continue
                            rx = x0 - xs[j, 0] + sx * L
                            ry = y0 - xs[j, 1] + sy * L
                            rz = z0 - xs[j, 2] + sz * L
                            r2 = rx * rx + ry * ry + rz * rz
                            if r2 < rc2:
                                if fill:
                                    _put(nbr, shift, pos + n, j, sx, sy, sz)
                                n += 1
        if not fill:
            start[t + 1] = n


@njit(cache=True)
def _fill_once(xs, sb, L, rc, nc, span, cstart, corder, key_order, key, own, start, nbr, shift):
    """Fill the rows of the pairs stored once, every row already in increasing key of its partners.

    The counts come from ``_build`` with ``once`` (start: row offsets).  Here the partners j are
    visited in increasing key (``key_order``), each with a cell search around j, and j is
    appended to the row of every t with key[t] < key[j], own[t] or own[j], another body, within
    rc: so each row comes out sorted by key with no sort (the order ``_canonical_order`` gives).
    The minimum image and distance are those of ``_build`` (r_t - r_j, exact under the swap).
    Returns the number of rows whose fill does not match their count (0 unless a bug).
    Sequential: the rows of different partners interleave.
    """
    rc2 = rc * rc
    hL = 0.5 * L
    pos = start[:-1].copy()
    near = np.empty((2 * span + 1) ** 3, dtype=np.int64)
    for o in range(key_order.size):
        j = key_order[o]
        x0, y0, z0 = xs[j, 0], xs[j, 1], xs[j, 2]
        for k in range(_near_cells(x0, y0, z0, L, nc, span, rc2, near)):
            c = near[k]
            for e in range(cstart[c], cstart[c + 1]):
                t = corder[e]
                if t == j or key[t] >= key[j] or not (own[t] or own[j]):
                    continue
                if sb[t] >= 0 and sb[t] == sb[j]:
                    continue
                sx, sy, sz, r2 = _min_image(xs[t, 0], xs[t, 1], xs[t, 2], x0, y0, z0, L, hL)
                if r2 < rc2:
                    if pos[t] < start[t + 1]:  # a row never writes past its count (then: bad)
                        _put(nbr, shift, pos[t], j, sx, sy, sz)
                    pos[t] += 1
    bad = 0
    for t in range(pos.size):
        if pos[t] != start[t + 1]:
            bad += 1
    return bad


@njit(cache=True, inline="always")
def _min_image(x0, y0, z0, x1, y1, z1, L, hL):
    """The minimum image of x0 - x1 in the box of side L.

    Image shift (sx, sy, sz) and squared distance of x0 - x1 at its minimum image (positions
    in [0, L)).
    """
    rx = x0 - x1
    ry = y0 - y1
    rz = z0 - z1
    sx = 0
    sy = 0
    sz = 0
    if rx > hL:
        sx = -1
    elif rx < -hL:
        sx = 1
    if ry > hL:
        sy = -1
    elif ry < -hL:
        sy = 1
    if rz > hL:
        sz = -1
    elif rz < -hL:
        sz = 1
    rx += sx * L
    ry += sy * L
    rz += sz * L
    return sx, sy, sz, rx * rx + ry * ry + rz * rz


@njit(parallel=True, cache=True)
def _canonical_order(start, nbr, shift, skey):
    """Sort every target's candidates by source index, then by image shift.

    Sort every target's candidates by the caller's source index skey[nbr] (then by shift):
    the summation order of a target no longer depends on the cell order of the build.
    """
    for t in prange(start.size - 1):
        a, b = start[t], start[t + 1]
        if b - a < 2:
            continue
        key = np.empty(b - a, dtype=np.int64)
        for e in range(a, b):
            key[e - a] = (skey[nbr[e]] * 3 + shift[e, 0] + 1) * 9 + (shift[e, 1] + 1) * 3 + shift[e, 2] + 1
        o = np.argsort(key, kind="mergesort")
        nb = nbr[a:b].copy()
        sh = shift[a:b].copy()
        for e in range(b - a):
            nbr[a + e] = nb[o[e]]
            shift[a + e, 0] = sh[o[e], 0]
            shift[a + e, 1] = sh[o[e], 1]
            shift[a + e, 2] = sh[o[e], 2]


@njit(cache=True, inline="always")
def pair_coefficients(r2, si, sj, radii, Ftab, Gtab, inv_dr, eta, PF, PD, inv_drf, k_fused):
    """The two coefficients F and (G - F)/r^2 of the real-space kernel of a pair at r^2 = r2 > 0.

    A pair whose interpolation stencil lies beyond the overlap (table index >= k_fused[si, sj])
    interpolates the fused tables PF, PD of ``realspace.RealSpaceTable`` (node spacing
    1/inv_drf; one cubic interpolation); a closer one takes the closed-form RPY minus the tabulated W
    (``realspace._pair_coef``).  Both are the same kernel to the tables' interpolation error.
    """
    r = math.sqrt(r2)
    if int(r * inv_drf) >= k_fused[si, sj]:
        return _table_FG(PF, PD, si, sj, inv_drf, r)  # the same cubic interpolation as W's
    F, D = _pair_coef(r, si, sj, radii, Ftab, Gtab, inv_dr, eta)
    return F, D / r2


@njit(parallel=True, cache=True)
def _activate(
    xt,
    st,
    xs,
    ss,
    L,
    rc,
    reshift,
    cstart,
    cnbr,
    cshift,
    radii,
    Ftab,
    Gtab,
    inv_dr,
    eta,
    PF,
    PD,
    inv_drf,
    k_fused,
    pend,
    nbr,
    shift,
    cF,
    cD,
):
    """Select the pairs within r_c among the candidates and their coefficients.

    The pairs within r_c among the candidates of every target t, written in candidate order
    into its segment [cstart[t], pend[t]) of nbr, shift, cF (F) and cD ((G - F)/r^2).

    reshift: recompute each candidate's image shift at the current (wrapped) positions, by the
    same minimum-image rule and arithmetic as ``_build`` (lists with r_c + skin < L/2), so that a
    reused list gives exactly the pairs, vectors and coefficients of a fresh build.
    """
    rc2 = rc * rc
    hL = 0.5 * L
    for t in prange(xt.shape[0]):
        pos = cstart[t]
        x0, y0, z0 = xt[t, 0], xt[t, 1], xt[t, 2]
        for e in range(cstart[t], cstart[t + 1]):
            j = cnbr[e]
            if reshift:
                sx, sy, sz, r2 = _min_image(x0, y0, z0, xs[j, 0], xs[j, 1], xs[j, 2], L, hL)
            else:
                sx, sy, sz = cshift[e, 0], cshift[e, 1], cshift[e, 2]
                rx = x0 - xs[j, 0] + sx * L
                ry = y0 - xs[j, 1] + sy * L
                rz = z0 - xs[j, 2] + sz * L
                r2 = rx * rx + ry * ry + rz * rz
            if r2 < rc2:
                nbr[pos] = j
                shift[pos, 0] = sx
                shift[pos, 1] = sy
                shift[pos, 2] = sz
                if r2 > 0.0:
                    F, D = pair_coefficients(
                        r2, st[t], ss[j], radii, Ftab, Gtab, inv_dr, eta, PF, PD, inv_drf, k_fused
                    )
                else:  # a blob on top of another (an overlap): the self value's F, no direction
                    F, D = _pair_coef(0.0, st[t], ss[j], radii, Ftab, Gtab, inv_dr, eta)
                    D = 0.0
                cF[pos] = F
                cD[pos] = D
                pos += 1
        pend[t] = pos


@njit(parallel=True, cache=True)
def _apply(xt, st, selfv, src, L, start, pend, nbr, shift, cF, cD, ft, u):
    """Real-space velocities of the targets from their pair segments.

    Target t's pairs are entries [start[t], pend[t]); src (n_s, 6): source positions and
    forces side by side (one cache line per source).
    """
    for t in prange(xt.shape[0]):  # targets in cell order: neighbours stay in cache
        s = selfv[st[t]]
        ux = s * ft[t, 0]
        uy = s * ft[t, 1]
        uz = s * ft[t, 2]
        for e in range(start[t], pend[t]):
            j = nbr[e]
            rx = xt[t, 0] - src[j, 0] + shift[e, 0] * L
            ry = xt[t, 1] - src[j, 1] + shift[e, 1] * L
            rz = xt[t, 2] - src[j, 2] + shift[e, 2] * L
            fx, fy, fz = src[j, 3], src[j, 4], src[j, 5]
            F = cF[e]
            proj = cD[e] * (rx * fx + ry * fy + rz * fz)  # cD = (G - F)/r^2
            ux += F * fx + proj * rx
            uy += F * fy + proj * ry
            uz += F * fz + proj * rz
        u[t, 0] = ux
        u[t, 1] = uy
        u[t, 2] = uz


@njit(cache=True)
def _apply_once(order, ss, selfv, src, L, start, pend, nbr, shift, cF, cD, us):
    """Real-space velocities us (n_s, 3) of the sources from the pairs stored once.

    us[a] starts at the self term; the rows are then visited in increasing key (``order``), and
    each stored pair (a, j) adds M_aj f_j to a and M_ja f_a to j, with the vector r_ja = -r_aj
    (exact in floating point).  So every blob of this rank sums its self term and then its
    sources in increasing key, the order of the full list (``_apply``), bitwise.  The entries
    of blobs of other ranks are left incomplete.  Sequential: the rows scatter to their partners.
    """
    for a in range(src.shape[0]):
        s = selfv[ss[a]]
        us[a, 0] = s * src[a, 3]
        us[a, 1] = s * src[a, 4]
        us[a, 2] = s * src[a, 5]
    for o in range(order.size):
        a = order[o]
        x0, y0, z0 = src[a, 0], src[a, 1], src[a, 2]
        ga, gb, gc = src[a, 3], src[a, 4], src[a, 5]
        ux, uy, uz = us[a, 0], us[a, 1], us[a, 2]
        for e in range(start[a], pend[a]):
            j = nbr[e]
            rx = x0 - src[j, 0] + shift[e, 0] * L
            ry = y0 - src[j, 1] + shift[e, 1] * L
            rz = z0 - src[j, 2] + shift[e, 2] * L
            fx, fy, fz = src[j, 3], src[j, 4], src[j, 5]
            F = cF[e]
            D = cD[e]
            proj = D * (rx * fx + ry * fy + rz * fz)
            ux += F * fx + proj * rx
            uy += F * fy + proj * ry
            uz += F * fz + proj * rz
            qx, qy, qz = -rx, -ry, -rz  # r_ja
            back = D * (qx * ga + qy * gb + qz * gc)
            us[j, 0] += F * ga + back * qx
            us[j, 1] += F * gb + back * qy
            us[j, 2] += F * gc + back * qz
        us[a, 0] = ux
        us[a, 1] = uy
        us[a, 2] = uz


@njit(cache=True)
def _directed_count(cstart, pend, nbr, own):
    """Pairs (t, j) with t a blob of this rank among the stored pairs: own[a] + own[j] each."""
    n = 0
    for a in range(cstart.size - 1):
        for e in range(cstart[a], pend[a]):
            n += int(own[a]) + int(own[nbr[e]])
    return n
