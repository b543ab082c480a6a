"""MPI layout of the distributed Ewald grid: x-slabs, ghost planes, blob migration.

The grid is cut into x-slabs by mpi4py-fft's PFFT (rank q owns planes [x0_q, x1_q)).  Each rank
spreads the blobs whose nearest x-plane it owns into its slab extended by g = (P-1)/2 ghost planes
on each side.  ``GhostExchange.add`` adds every ghost plane into the plane that owns it (on any
rank, itself included: slabs may be thinner than g, and one rank wraps onto itself);
``GhostExchange.fill`` copies owned planes back into the ghost planes before interpolation.
``Migration`` sends blobs from the rank that owns them (the body owner) to the slab owner and
brings the velocities back.  ``Halo`` sends copies of the blobs within r_c of another rank's slab
(``halo_rows``) for the real-space sum, positions once per configuration, forces every product.

The ghost-plane exchange is done here rather than by a PETSc DMDA: a DMDA requires every local
extent to be at least the stencil width, while thin slabs (4 ranks, P = 17, a 30^3 grid) have
fewer planes than the g = 8 ghost planes; this exchange maps each ghost plane to its owner
whatever the slab widths.
"""

import numpy as np
from mpi4py import MPI

__all__ = ["GhostExchange", "Migration", "Halo", "halo_rows"]


def _counts_displs(counts):
    counts = np.asarray(counts, dtype=np.int64)
    displs = np.zeros_like(counts)
    np.cumsum(counts[:-1], out=displs[1:])
    return counts, displs


def exchange_rows(comm, a, scount, rcount):
    """Alltoallv of rows between the ranks.

    Alltoallv of rows: a (sum scount, ...) sent in rank blocks of scount[q] rows; returns the
    rcount.sum() rows received, in rank order.
    """
    a = np.ascontiguousarray(a)
    k = int(np.prod(a.shape[1:])) if a.ndim > 1 else 1
    sc, sd = _counts_displs(scount * k)
    rc, rd = _counts_displs(rcount * k)
    out = np.empty((int(rcount.sum()),) + a.shape[1:], dtype=a.dtype)
    mt = MPI._typedict[a.dtype.char]
    comm.Alltoallv([a, (sc, sd), mt], [out, (rc, rd), mt])
    return out


class GhostExchange:
    """Ghost-plane add/fill for x-slabs with g ghost planes on each side (all ranks know all)."""

    def __init__(self, comm, M, x0, x1, g):
        self.comm, self.g = comm, int(g)
        slabs = comm.allgather((int(x0), int(x1)))
        owner = np.empty(M, dtype=np.int64)
        for q, (a, b) in enumerate(slabs):
            owner[a:b] = q
        size, me = comm.size, comm.rank
        # messages[q][o] = list of (ghost plane index in q's ext array, plane index in o's ext)
        msgs = [[[] for _ in range(size)] for _ in range(size)]
        for q, (a, b) in enumerate(slabs):
            nx = b - a
            for p in list(range(self.g)) + list(range(self.g + nx, nx + 2 * self.g)):
                G = (a - self.g + p) % M
                o = owner[G]
                msgs[q][o].append((p, self.g + G - slabs[o][0]))
        self.local = msgs[me][me]
        self.send = [[p for p, _ in msgs[me][o]] if o != me else [] for o in range(size)]
        self.recv = [[d for _, d in msgs[q][me]] if q != me else [] for q in range(size)]
        self.remote = any(self.send) or any(self.recv)

    def _exchange(self, grid, out_planes, in_planes):
        plane = grid[:, 0].size
        sc, sd = _counts_displs([len(x) * plane for x in out_planes])
        rc, rd = _counts_displs([len(x) * plane for x in in_planes])
        sendbuf = np.empty(int(sc.sum()))
        k = 0
        for planes in out_planes:
            for p in planes:
                sendbuf[k : k + plane] = grid[:, p].ravel()
                k += plane
        recvbuf = np.empty(int(rc.sum()))
        self.comm.Alltoallv([sendbuf, (sc, sd), MPI.DOUBLE], [recvbuf, (rc, rd), MPI.DOUBLE])
        return recvbuf, plane

    def add(self, grid):
        """grid: (n_species, nx + 2g, M, M, 3); ghost planes are added to their owners."""
        for p, d in self.local:
            grid[:, d] += grid[:, p]
        if self.remote:
            buf, plane = self._exchange(grid, self.send, self.recv)
            shape = grid[:, 0].shape
            k = 0
            for planes in self.recv:
                for d in planes:
                    grid[:, d] += buf[k : k + plane].reshape(shape)
                    k += plane

    def fill(self, grid):
        """Copy owned planes into the ghost planes that mirror them."""
        for p, d in self.local:
            grid[:, p] = grid[:, d]
        if self.remote:
            buf, plane = self._exchange(grid, self.recv, self.send)
            shape = grid[:, 0].shape
            k = 0
            for planes in self.send:
                for p in planes:
                    grid[:, p] = buf[k : k + plane].reshape(shape)
                    k += plane


class Migration:
    """Send rows of per-blob arrays to destination ranks and bring results back."""

    def __init__(self, comm, dest):
        self.comm = comm
        dest = np.asarray(dest, dtype=np.int64)
        self.order = np.argsort(dest, kind="stable")
        self.scount = np.bincount(dest, minlength=comm.size).astype(np.int64)
        self.rcount = np.empty(comm.size, dtype=np.int64)
        comm.Alltoall(self.scount, self.rcount)
        self.n_recv = int(self.rcount.sum())

    def forward(self, a):
        """Rows a[order] go to their destinations; returns the received rows (n_recv, k)."""
        return exchange_rows(self.comm, a[self.order], self.scount, self.rcount)

    def backward(self, b):
        """Inverse of ``forward``: rows computed on the destinations return in original order."""
        tmp = exchange_rows(self.comm, b, self.rcount, self.scount)
        out = np.empty_like(tmp)
        out[self.order] = tmp
        return out


class Halo:
    """Copies of selected rows to other ranks (real-space halos); ``send[q]``: rows for rank q."""

    def __init__(self, comm, send):
        self.comm = comm
        self.idx = (
            np.concatenate([np.asarray(s, dtype=np.int64) for s in send])
            if send
            else np.zeros(0, dtype=np.int64)
        )
        self.scount = np.array([len(s) for s in send], dtype=np.int64)
        self.rcount = np.empty(comm.size, dtype=np.int64)
        comm.Alltoall(self.scount, self.rcount)
        self.n_recv = int(self.rcount.sum())

    def forward(self, a):
        return exchange_rows(self.comm, a[self.idx], self.scount, self.rcount)


def halo_rows(x, slabs, h, r_c, L, me):
    """For every rank q != me, the rows of x (wrapped positions) within r_c of q's x-slab.

    A slab of planes [a, b) holds the blobs whose nearest plane is in it, x in
    [(a - 1/2) h, (b - 1/2) h); its halo adds r_c on both sides (periodically).
    Returns None when some halo would cover the whole box (use all blobs instead).
    """
    send = []
    for q, (a, b) in enumerate(slabs):
        if q == me:
            send.append(np.zeros(0, dtype=np.int64))
            continue
        lo = (a - 0.5) * h - r_c
        width = (b - a) * h + 2.0 * r_c
        if width >= L:
            return None
        d = (x[:, 0] - lo) % L
        send.append(np.nonzero(d < width)[0])
    return send
