"""Rigid-body kinematics K (blob velocities from body velocities) in CSR form.

K_p U_p = u_p + omega_p x d_i with d_i = r_i - q_p = R(theta_p) r_i^ref; K^T sums blob forces into
force and torque.  The saddle matrix stores -K and -K^T (docs/numerics.md#the-saddle-system), built
here as CSR arrays with a pattern fixed by the layout, values refreshed for every configuration.
"""

import numpy as np

__all__ = ["KinematicsCSR", "cross_matrix"]


def cross_matrix(d):
    """Cross-product matrices [d]_x, with [d]_x v = d x v.

    Parameters
    ----------
    d : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    X = np.zeros(d.shape[:-1] + (3, 3))
    X[..., 0, 1], X[..., 0, 2] = -d[..., 2], d[..., 1]
    X[..., 1, 0], X[..., 1, 2] = d[..., 2], -d[..., 0]
    X[..., 2, 0], X[..., 2, 1] = -d[..., 1], d[..., 0]
    return X


class KinematicsCSR:
    """CSR patterns of -K and -K^T for the rows this rank owns.

    -K has 3 n_local rows and 6 M columns, -K^T has 6 m_local rows and 3 N columns (n, N: local
    and global blobs; m, M: local and global bodies).  The patterns are fixed by the layout.

    Parameters
    ----------
    layout : pyrmb.bodies.layout.BodyLayout
    """

    def __init__(self, layout):
        self.layout = layout
        n, m = layout.n_local_blobs, layout.n_local_bodies
        b0, i0 = layout.body_range[0], layout.blob_range[0]
        # -K: every blob row has the 6 columns of its body
        self.K_indptr = np.arange(0, 18 * n + 1, 6, dtype=PETSC_INT())
        body_cols = 6 * (b0 + layout.blob_body)[:, None] + np.arange(6)[None, :]  # (n, 6)
        self.K_indices = np.repeat(body_cols, 3, axis=0).ravel().astype(PETSC_INT())
        # -K^T: every body row has the 3 n_p columns of its blobs
        nb = np.bincount(layout.blob_body, minlength=m)
        row_len = np.repeat(3 * nb, 6)
        self.KT_indptr = np.concatenate([[0], np.cumsum(row_len)]).astype(PETSC_INT())
        first = np.concatenate([[0], np.cumsum(nb)])[:-1]
        # position of entry (body p, row c, blob k of p, comp j) in the value array
        self.blob_first = first
        self.nb = nb
        cols = []
        for p in range(m):  # pattern only (built once per layout)
            c = (3 * (i0 + first[p] + np.arange(nb[p]))[:, None] + np.arange(3)).ravel()
            cols.append(np.tile(c, 6))
        self.KT_indices = (np.concatenate(cols) if cols else np.zeros(0)).astype(PETSC_INT())
        # scatter map: value index of (local blob i, comp j, body row c)
        blob_in_body = np.arange(n) - first[layout.blob_body]
        row_start = self.KT_indptr[:-1].reshape(m, 6) if m else np.zeros((0, 6), int)
        self.KT_pos = (
            row_start[layout.blob_body][:, None, :]  # (n, 1, 6)
            + 3 * blob_in_body[:, None, None]
            + np.arange(3)[None, :, None]
        )  # (n,3,6)

    def values(self, d):
        """CSR values of -K and -K^T for one configuration.

        Parameters
        ----------
        d : ndarray, shape (n_local, 3)
            Blob offsets d = r_i - q_p from the owning body's centre, in units of R.

        Returns
        -------
        negK : ndarray, shape (18 n_local,)
            Values of -K in the order of ``K_indices``.
        KT : ndarray, shape (18 n_local,)
            Values of -K^T in the order of ``KT_indices``.
        """
        n = len(d)
        negK = np.zeros((n, 3, 6))
        negK[:, :, :3] = -np.eye(3)
        negK[:, :, 3:] = cross_matrix(d)  # -(-[d]_x) = [d]_x
        KT = np.empty(len(self.KT_indices))
        KT[self.KT_pos.ravel()] = negK.ravel()  # (-K^T)[c, (i,j)] = (-K)[(i,j), c]
        return negK.ravel(), KT


def PETSC_INT():
    """PETSc's integer type (petsc4py imported here, after the entry point initialised it).

    Returns
    -------
    numpy.dtype
    """
    from petsc4py import PETSc

    return PETSc.IntType
