"""Real-space pair lists of the Ewald RPY mobility: the Verlet candidate list and its products.

The kernels of the pairs (the RPY tensor minus the wave part, tabulated per radius pair) are in
``pyrmb.mobility.periodic.realspace``.

Pairs closer than r_c are found with cell lists (cells of side >= r_c/2 searched two cells
around, minimum image; r_c <= L/3) or, in small boxes, by a direct loop over all pairs and all
periodic images within r_c (so one blob with a/L = 0.4 meets its own images).  Targets and sources
are stored in cell order for cache locality.  The neighbour list
with the two scalar coefficients F and (G - F)/r^2 of each pair is built in ``build()`` and
reused by every ``apply()``.  The cell search finds the candidates within r_c + skin (a Verlet
list, docs/numerics.md#real-space-pair-lists); ``refresh()`` rescans them for moved blobs.  With
cell lists every pair is stored once, in the row of its blob of smaller global index, and the
product adds it to both blobs (docs/numerics.md#each-pair-stored-once); the small-box
all-images lists store each target's pairs.
The compiled kernels of the search, the selection and the product are in
``pyrmb.mobility.periodic.pairlist_kernels``.
"""

import numpy as np

from pyrmb.mobility.periodic.pairlist_kernels import (
    _activate,
    _apply,
    _apply_once,
    _build,
    _canonical_order,
    _directed_count,
    _fill_once,
)

#: Verlet skin of the real-space candidate list, as a fraction of r_c
#: (docs/numerics.md#real-space-pair-lists): the list holds the pairs within (1 + SKIN_OVER_RC) r_c
#: and is rebuilt only when some blob has moved by half the skin since the last build.
SKIN_OVER_RC = 0.15
#: Bytes per candidate slot: source index and shift, and the pair's index, shift, F, (G - F)/r^2.
SLOT_BYTES = 4 + 3 + 4 + 3 + 16

__all__ = ["NeighbourList", "SKIN_OVER_RC", "SLOT_BYTES"]


class NeighbourList:
    """Pairs within r_c between target blobs (the ones this rank owns) and all source blobs.

    A candidate list of the pairs within r_c + skin is built by ``build(xt, gt, st, xs, ss)``:
    targets xt (n_t, 3) with their indices gt into the sources and species st; sources xs
    (n_s, 3) with species ss; positions wrapped into [0, L).  Every target's candidates are
    sorted by source index, so sums do not depend on when the list was built.  ``refresh(xt,
    xs)`` keeps the candidates for new positions of the same blobs (valid while no blob has moved
    by skin/2 or more since the build, which the caller checks): both select the pairs within
    r_c and store their two coefficients F and (G - F)/r^2, so a refresh gives exactly the pairs,
    order and coefficients of a fresh build (docs/numerics.md#real-space-pair-lists).
    ``apply(ft, fs)``: velocities (n_t, 3) of the targets from the source forces fs (n_s, 3),
    self term included.

    Parameters
    ----------
    table : RealSpaceTable, tabulated on [0, >= r_c].
    L : float, box side.  rc : float, cut-off r_c.  eta : float, viscosity.
    skin : float, list radius minus r_c (>= 0); used only with cell lists (r_c + skin <= L/3,
        else 0: the small-box all-images lists are rebuilt at every configuration).
    once : bool, optional
        Store every pair once (rows = sources; default with cell lists, which it needs).  False
        stores each target's pairs, as the all-images lists do (the tests' reference).
    """

    def __init__(self, table, L, rc, eta=1.0, skin=0.0, once=None):
        self.table, self.L, self.rc, self.eta = table, float(L), float(rc), float(eta)
        self.skin = max(float(skin), 0.0)
        self.nc, self.span, self.r_list = self._cells(self.L, self.rc + self.skin)
        if self.nc < 3:
            self.skin = 0.0
            self.nc, self.span, self.r_list = self._cells(self.L, self.rc)
        self.once = self.nc >= 3 and once is not False  # every pair stored once (rows = sources)
        self._n_pairs = 0
        self.n_candidates = 0

    @staticmethod
    def _cells(L, rl):
        """The cell grid of the candidate search.

        (nc, span, rl): cells of side >= rl/2 searched +-2 (fewer candidates than rl cells
        searched +-1), else rl cells, else all pairs and images (nc = 1).
        """
        if rl > 0 and int(2 * L // rl) >= 5:
            return int(2 * L // rl), 2, rl
        if rl > 0 and int(L // rl) >= 3:
            return int(L // rl), 1, rl
        return 1, 1, rl

    def build(self, xt, gt, st, xs, ss, skey=None, tbody=None, sbody=None):
        """Build a fresh candidate list, then the pairs.

        Fresh candidate list for targets xt (n_t, 3) [indices gt into the sources, species
        st] and sources xs (n_s, 3) [species ss], positions in [0, L); then the pairs.

        skey : (n_s,) int array, the order of every target's pairs (the global blob index, so
            that sums agree bitwise across builds and rank counts); None: the source index.
        tbody, sbody : (n_t,) and (n_s,) int arrays, body ids of targets and sources: with cell
            lists the pairs of one body are left out (``rigid_pairs.RigidPairs`` sums them);
            None keeps all pairs.
        """
        nc, L = self.nc, self.L
        ss = np.asarray(ss).astype(np.int64)
        self.torder = None
        self.sorder = None
        gt = np.asarray(gt, dtype=np.int64)
        tb = np.full(xt.shape[0], -1, dtype=np.int64) if tbody is None else np.asarray(tbody, dtype=np.int64)
        sb = np.full(xs.shape[0], -1, dtype=np.int64) if sbody is None else np.asarray(sbody, dtype=np.int64)
        key = np.arange(xs.shape[0], dtype=np.int64) if skey is None else np.asarray(skey, dtype=np.int64)
        if nc >= 3:
            cell = np.minimum((xs / L * nc).astype(np.int64), nc - 1)
            cid = (cell[:, 0] * nc + cell[:, 1]) * nc + cell[:, 2]
            corder = np.argsort(cid, kind="stable").astype(np.int64)
            cstart = np.zeros(nc**3 + 1, dtype=np.int64)
            np.cumsum(np.bincount(cid, minlength=nc**3), out=cstart[1:])
            tcell = np.minimum((xt / L * nc).astype(np.int64), nc - 1)
            self.torder = np.argsort((tcell[:, 0] * nc + tcell[:, 1]) * nc + tcell[:, 2], kind="stable")
            xt, gt, st, tb = xt[self.torder], gt[self.torder], st[self.torder], tb[self.torder]
            # sources stored in cell order as well
            inv = np.empty_like(corder)
            inv[corder] = np.arange(corder.size)
            gt = inv[gt]
            xs, ss, sb, key = np.ascontiguousarray(xs[corder]), ss[corder], sb[corder], key[corder]
            self.sorder = corder
            corder = np.arange(corder.size, dtype=np.int64)
            if self.once:
                self._build_once(gt, xs, ss, sb, cstart, key)
                return
        else:
            corder = np.arange(xs.shape[0], dtype=np.int64)
            cstart = np.array([0, xs.shape[0]], dtype=np.int64)
        self.st, self.ss = np.asarray(st).astype(np.int64), ss
        xt = np.ascontiguousarray(xt)
        nt = xt.shape[0]
        start = np.zeros(nt + 1, dtype=np.int64)
        args = (xt, gt, tb, xs, sb, L, self.r_list, nc, self.span, cstart, corder)
        rule = (False, gt, np.zeros(1, dtype=np.bool_))  # every pair of every target
        _build(*args, start, np.zeros(1, dtype=np.int32), np.zeros((1, 3), dtype=np.int8), False, *rule)
        np.cumsum(start, out=start)
        self.cstart = start
        self.cnbr = np.empty(int(start[-1]), dtype=np.int32)
        self.cshift = np.empty((int(start[-1]), 3), dtype=np.int8)
        _build(*args, start, self.cnbr, self.cshift, True, *rule)
        _canonical_order(start, self.cnbr, self.cshift, key)
        self.n_candidates = int(start[-1])
        self.src = np.empty((xs.shape[0], 6))
        self._select(xt, xs)

    def _build_once(self, gt, xs, ss, sb, cells, key):
        """The candidates stored once (cell lists): rows are the sources, in stored order.

        gt (n_t,): the stored source index of every target, in stored target order; xs, ss, sb, key: the sources' positions, species, body ids and order keys in
        stored (cell) order; cells: the sources' cell offsets.
        """
        ns = xs.shape[0]
        self.own = np.zeros(ns, dtype=np.bool_)
        self.own[gt] = True
        self.tsrc = np.empty(gt.size, dtype=np.int64)
        self.tsrc[self.torder] = gt  # stored source index of every target, caller's target order
        self.row_order = np.argsort(key, kind="stable")
        self.st = self.ss = ss
        start = np.zeros(ns + 1, dtype=np.int64)
        rows = np.arange(ns, dtype=np.int64)
        args = (xs, rows, sb, xs, sb, self.L, self.r_list, self.nc, self.span, cells, rows, start)
        rule = (True, key, self.own)
        _build(*args, np.zeros(1, dtype=np.int32), np.zeros((1, 3), dtype=np.int8), False, *rule)
        np.cumsum(start, out=start)
        self.cstart = start
        self.cnbr = np.empty(int(start[-1]), dtype=np.int32)
        self.cshift = np.empty((int(start[-1]), 3), dtype=np.int8)
        cell_args = (self.L, self.r_list, self.nc, self.span, cells, rows)
        bad = _fill_once(xs, sb, *cell_args, self.row_order, key, self.own, start, self.cnbr, self.cshift)
        if bad:
            raise RuntimeError(f"real-space pair list: {bad} rows filled unlike their counts")
        self.n_candidates = int(start[-1])
        self.src = np.empty((ns, 6))
        self._us = np.empty((ns, 3))
        self._select(xs, xs)

    def refresh(self, xt, xs):
        """Update the pairs of the last build at new blob positions.

        New positions (caller's order, wrapped into [0, L)) of the blobs of the last build;
        the caller guarantees that none has moved by skin/2 or more since that build.
        """
        if self.once:
            xs = np.ascontiguousarray(xs[self.sorder])
            self._select(xs, xs)
            return
        if self.torder is not None:
            xt, xs = xt[self.torder], xs[self.sorder]
        self._select(np.ascontiguousarray(xt), np.ascontiguousarray(xs))

    def _select(self, xt, xs):
        """Select the pairs within r_c among the candidates at xt, xs.

        The pairs within r_c among the candidates and their coefficients, at xt, xs (stored
        order), into the targets' candidate segments.
        """
        tb = self.table
        self.xt = xt
        self.src[:, :3] = xs
        ncand = self.n_candidates
        buf = getattr(self, "_buf", None)
        if buf is None or buf[0].size < ncand:
            buf = self._buf = (
                np.empty(ncand, dtype=np.int32),
                np.empty((ncand, 3), dtype=np.int8),
                np.empty(ncand),
                np.empty(ncand),
            )
        self._pend = np.empty(xt.shape[0], dtype=np.int64)
        _activate(
            xt,
            self.st,
            xs,
            self.ss,
            self.L,
            self.rc,
            self.nc >= 3,
            self.cstart,
            self.cnbr,
            self.cshift,
            tb.radii,
            tb.F,
            tb.G,
            tb.inv_dr,
            self.eta,
            tb.PF,
            tb.PD,
            tb.inv_dr_fused,
            tb.k_fused,
            self._pend,
            *buf,
        )
        self._n_pairs = None  # counted when asked (``n_pairs``), not at every configuration

    @property
    def n_pairs(self):
        """Pairs (t, j) within r_c with t a blob of this rank, as the per-target list counts them."""
        if self._n_pairs is None:
            if self.once:
                self._n_pairs = int(_directed_count(self.cstart, self._pend, self._buf[0], self.own))
            else:
                self._n_pairs = int(np.sum(self._pend - self.cstart[:-1]))
        return self._n_pairs

    def _compact(self):
        """(start, nbr, shift, cF, cD): the pairs of all targets, contiguous, target by target."""
        n = self._pend - self.cstart[:-1]
        start = np.zeros(n.size + 1, dtype=np.int64)
        np.cumsum(n, out=start[1:])
        keep = np.repeat(self.cstart[:-1] - start[:-1], n) + np.arange(int(start[-1]))
        return (start,) + tuple(b[keep] for b in self._buf)

    start = property(
        lambda self: self._compact()[0], doc="Offsets (n_t + 1,) of the targets' pairs in nbr, shift, cF, cD."
    )
    nbr = property(
        lambda self: self._compact()[1],
        doc="Source index (stored order) of every pair within r_c, target by target.",
    )
    shift = property(
        lambda self: self._compact()[2],
        doc="Image shift (n_pairs, 3): r_t - r_j + shift L is the pair vector.",
    )
    cF = property(lambda self: self._compact()[3], doc="F(r) of every pair.")
    cD = property(lambda self: self._compact()[4], doc="(G(r) - F(r))/r^2 of every pair.")

    def apply(self, ft, fs):
        """The real-space velocities of the targets.

        ft: forces (n_t, 3) of the targets (for the self term), fs: forces (n_s, 3) of all
        sources, caller's order; returns the velocities (n_t, 3) of the targets.
        """
        if self.once:
            self.src[:, 3:] = fs[self.sorder]
            us = self._us
            _apply_once(
                self.row_order,
                self.ss,
                self.table.self_value,
                self.src,
                self.L,
                self.cstart,
                self._pend,
                *self._buf,
                us,
            )
            return us[self.tsrc]
        u = np.empty_like(ft)
        if self.torder is not None:
            ft = ft[self.torder]
            fs = fs[self.sorder]
        self.src[:, 3:] = fs
        _apply(
            self.xt,
            self.st,
            self.table.self_value,
            self.src,
            self.L,
            self.cstart,
            self._pend,
            *self._buf,
            ft,
            u,
        )
        if self.torder is not None:
            out = np.empty_like(u)
            out[self.torder] = u
            return out
        return u

    @property
    def nbytes(self):
        """The bytes held by the candidate and pair lists.

        Bytes of the lists: candidates (index, shift) and pairs (index, shift, F, D) stored
        in the candidates' slots.
        """
        return self.n_candidates * SLOT_BYTES
