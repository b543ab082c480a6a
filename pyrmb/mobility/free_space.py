"""Free-space RPY blob mobility by direct O(N^2) summation (validation, small systems).

Every apply() allgathers the blob forces; each rank computes the velocities of its own blobs
from all sources with the numba kernel pyrmb.mobility.rpy.rpy_apply.
"""

import numpy as np

from pyrmb.mobility.rpy import rpy_apply

__all__ = ["FreeSpaceRPY"]


class FreeSpaceRPY:
    """Backend interface (docs/conventions.md): update(r, radius), apply(f) on local blobs."""

    name = "free"

    def __init__(self, layout, eta=1.0):
        self.layout = layout
        self.eta = float(eta)
        self.r_all = self.a_all = None

    def update(self, r, radius):
        self.r_local = np.ascontiguousarray(r, dtype=float)
        self.a_local = np.ascontiguousarray(radius, dtype=float)
        self.r_all = self.layout.allgather_blobs(self.r_local)
        self.a_all = self.layout.allgather_blobs(self.a_local)

    def apply(self, f):
        f_all = self.layout.allgather_blobs(np.asarray(f, dtype=float).reshape(-1, 3))
        return rpy_apply(self.r_local, self.a_local, self.r_all, self.a_all, f_all, self.eta)

    def describe(self):
        return {"backend": "free", "n_blobs": self.layout.n_blobs}
