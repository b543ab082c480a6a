"""Ownership of bodies and blobs by MPI ranks.

Bodies are owned in contiguous blocks, balanced by blob count; a body's blobs live on its owner.
Global order: bodies 0..M-1; blobs in body order, each body's blobs in its r_ref order.
"""

import numpy as np

from pyrmb.errors import UserError

__all__ = ["BodyLayout"]


class BodyLayout:
    """Which bodies and blobs this rank owns.

    Parameters
    ----------
    comm : mpi4py.MPI.Comm
        The communicator whose ranks share the bodies (at most one rank per body).
    shapes : list of pyrmb.bodies.shapes.Shape
        The species.
    species : array_like of int, shape (M,)
        Species index of each body.

    Attributes
    ----------
    body_range, blob_range : tuple of int
        Global index ranges (start, stop) of this rank's bodies and blobs.
    body_counts, blob_counts : ndarray, shape (P,)
        Bodies and blobs of every rank.
    blob_body : ndarray, shape (n_local_blobs,)
        Local body index of each local blob.
    blob_ref : ndarray, shape (n_local_blobs, 3)
        Body-frame offsets of the local blobs, in units of R.
    blob_radius : ndarray, shape (n_local_blobs,)
        Blob radii, in units of R.
    groups : list of tuple
        Per species with local bodies: (shape, local body indices (B,), local blob indices (B, n)).

    Raises
    ------
    UserError
        For zero bodies, or more ranks than bodies.
    """

    def __init__(self, comm, shapes, species):
        species = np.asarray(species, dtype=np.int64)
        M = len(species)
        if M == 0:
            raise UserError("the configuration has zero bodies")
        if comm.size > M:
            raise UserError(
                f"{comm.size} MPI ranks for {M} bodies: every rank must own at "
                f"least one body (run with -n {M} or fewer)"
            )
        self.comm = comm
        self.shapes = shapes
        self.species = species
        self.n_bodies = M
        nb = np.array([shapes[s].n_blobs for s in species])
        self.body_blob_offsets = np.concatenate([[0], np.cumsum(nb)])
        self.n_blobs = int(self.body_blob_offsets[-1])
        # split points: first body whose blob offset reaches r * N / P, at least one body each
        cuts = [0]
        for r in range(1, comm.size):
            target = r * self.n_blobs / comm.size
            b = int(np.searchsorted(self.body_blob_offsets, target))
            b = min(max(b, cuts[-1] + 1), M - (comm.size - r))
            cuts.append(b)
        cuts.append(M)
        self.body_starts = np.array(cuts)
        self.body_counts = np.diff(self.body_starts)
        self.blob_starts = self.body_blob_offsets[self.body_starts]
        self.blob_counts = np.diff(self.blob_starts)
        r = comm.rank
        self.body_range = (int(cuts[r]), int(cuts[r + 1]))
        self.blob_range = (int(self.blob_starts[r]), int(self.blob_starts[r + 1]))
        self.n_local_bodies = self.body_range[1] - self.body_range[0]
        self.n_local_blobs = self.blob_range[1] - self.blob_range[0]
        local_species = species[self.body_range[0] : self.body_range[1]]
        self.local_species = local_species
        self.blob_body = np.repeat(
            np.arange(self.n_local_bodies), nb[self.body_range[0] : self.body_range[1]]
        )
        self.blob_ref = np.concatenate([shapes[s].r_ref for s in local_species])
        self.blob_radius = np.concatenate([np.full(shapes[s].n_blobs, shapes[s].a) for s in local_species])
        # per shape: local body indices and the slice of local blobs as a (B, n, 3) view order
        self.groups = []
        for s, shape in enumerate(shapes):
            bodies = np.nonzero(local_species == s)[0]
            if len(bodies) == 0:
                continue
            first = self.body_blob_offsets[self.body_range[0] + bodies] - self.blob_range[0]
            blob_index = first[:, None] + np.arange(shape.n_blobs)[None, :]  # (B, n)
            self.groups.append((shape, bodies, blob_index))

    def local(self, a):
        """Rows of a global per-body array that this rank owns.

        Parameters
        ----------
        a : ndarray, shape (M, ...)

        Returns
        -------
        ndarray, shape (m_local, ...)
            A view.
        """
        return a[self.body_range[0] : self.body_range[1]]

    def blob_offsets(self, R):
        """Lab-frame offsets d_i = R_p r_i^ref = r_i - q_p of the local blobs.

        Parameters
        ----------
        R : ndarray, shape (m_local, 3, 3)
            Rotation matrices of the local bodies.

        Returns
        -------
        ndarray, shape (n_local_blobs, 3)
        """
        return np.einsum("nij,nj->ni", R[self.blob_body], self.blob_ref)

    def blob_positions(self, q, R):
        """Lab-frame positions r_i = q_p + R_p r_i^ref of the local blobs.

        Parameters
        ----------
        q : ndarray, shape (m_local, 3)
            Centres of the local bodies.
        R : ndarray, shape (m_local, 3, 3)
            Rotation matrices of the local bodies.

        Returns
        -------
        ndarray, shape (n_local_blobs, 3)
        """
        return q[self.blob_body] + self.blob_offsets(R)

    def allgather_bodies(self, a):
        """The global per-body array on every rank (collective).

        Parameters
        ----------
        a : array_like, shape (m_local, ...)
            This rank's rows.

        Returns
        -------
        ndarray of float, shape (M, ...)
        """
        return self._allgather(a, self.body_counts)

    def allgather_blobs(self, a):
        """The global per-blob array on every rank (collective).

        Parameters
        ----------
        a : array_like, shape (n_local_blobs, ...)
            This rank's rows.

        Returns
        -------
        ndarray of float, shape (N, ...)
        """
        return self._allgather(a, self.blob_counts)

    def gather_bodies(self, a, root=0):
        """The global per-body array on rank ``root`` only, None elsewhere (collective).

        What the writers need: only the writing rank holds the M rows.

        Parameters
        ----------
        a : array_like, shape (m_local, ...)
            This rank's rows.
        root : int
            The rank that receives them.

        Returns
        -------
        ndarray of float, shape (M, ...), or None on the other ranks
        """
        return allgather_rows(self.comm, np.asarray(a, dtype=float), self.body_counts, root=root)

    def gather_blobs(self, a, root=0):
        """The global per-blob array on rank ``root`` only, None elsewhere (collective).

        Parameters
        ----------
        a : array_like, shape (n_local_blobs, ...)
            This rank's rows.
        root : int
            The rank that receives them.

        Returns
        -------
        ndarray of float, shape (N, ...), or None on the other ranks
        """
        return allgather_rows(self.comm, np.asarray(a, dtype=float), self.blob_counts, root=root)

    def _allgather(self, a, counts):
        """Allgatherv of this rank's float rows (counts per rank, in rows)."""
        return allgather_rows(self.comm, np.asarray(a, dtype=float), counts)


def allgather_rows(comm, a, counts, root=None):
    """Allgatherv (or Gatherv to one rank) of contiguous row blocks, in rank order.

    The one wrapper of pyrmb around MPI's v-collectives of rows.

    Parameters
    ----------
    comm : mpi4py communicator
    a : ndarray, shape (counts[rank], ...)
        This rank's rows, of any dtype MPI knows.
    counts : sequence of int
        Rows of every rank.
    root : int, optional
        Gather to this rank only (MPI Gatherv); None: to every rank (Allgatherv).

    Returns
    -------
    ndarray, shape (sum(counts), ...), or None
        All rows, rank 0's first, on every rank (collective), or on ``root`` only (None on the
        other ranks).
    """
    from mpi4py import MPI

    a = np.ascontiguousarray(a)
    rows = np.asarray(counts, dtype=np.int64)
    counts = rows * int(np.prod(a.shape[1:]))
    displs = np.zeros_like(counts)
    np.cumsum(counts[:-1], out=displs[1:])
    mt = MPI._typedict[a.dtype.char]
    if root is not None and comm.rank != root:
        comm.Gatherv([a, mt], None, root=root)
        return None
    out = np.empty((int(rows.sum()),) + a.shape[1:], dtype=a.dtype)
    if root is None:
        comm.Allgatherv([a, mt], [out, (counts, displs), mt])
    else:
        comm.Gatherv([a, mt], [out, (counts, displs), mt], root=root)
    return out
