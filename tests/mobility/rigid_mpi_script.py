"""Run by tests/mobility/test_rigid_pairs.py under mpirun: M f of bodies with the pairs inside bodies fixed.

usage: python rigid_mpi_script.py OUT.npy   (rank 0 saves u of all blobs, three configurations)
"""

import sys

import numpy as np
from mpi4py import MPI

from pyrmb.bodies.layout import BodyLayout
from pyrmb.mobility.periodic import PeriodicRPY
from pyrmb.mobility.periodic.rigid_pairs import RigidBodies
from pyrmb.bodies.quaternion import random_unit, rotation_matrix
from pyrmb.bodies.shapes import load_shape

#: Box side (R) and Ewald split of the test: r_c + skin = 3.3 <= L/3, real-space halos on 2 and 4 ranks.
L_BOX, XI = 14.0, 1.5


def bodies_in_a_box(layout, seed=5):
    """Local centres, quaternions and blob forces of the layout's bodies on a jittered lattice."""
    rng = np.random.default_rng(seed)
    M = layout.n_bodies
    grid = np.array([(i, j, k) for i in range(2) for j in range(2) for k in range(2)], dtype=float)
    q = (grid[np.arange(M) % 8] + 0.5) * (L_BOX / 2) + rng.uniform(-0.8, 0.8, (M, 3))
    theta = random_unit(rng, M)
    f = rng.standard_normal((layout.n_blobs, 3))
    b0, b1 = layout.blob_range
    return layout.local(q), layout.local(theta), f[b0:b1], L_BOX


def main(out, comm=MPI.COMM_WORLD, bodies=True):
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    layout = BodyLayout(comm, shapes, np.array([0, 1, 0, 1, 1, 0, 1, 0]))
    q, theta, f, L = bodies_in_a_box(layout)
    radii = sorted({float(s.a) for s in shapes})
    rb = RigidBodies.from_layout(layout) if bodies else None
    b = PeriodicRPY(comm, L, radii, tol=1e-6, xi=XI, n_blobs=layout.n_blobs, bodies=rb)
    res = []
    for shift, turn in ((0.0, 0.0), (0.01, 0.002), (0.6, 0.3)):  # refresh, then rebuild
        th = theta + turn * np.roll(theta, 1, axis=1)
        th /= np.linalg.norm(th, axis=1)[:, None]
        b.update(layout.blob_positions(q + shift, rotation_matrix(th)), layout.blob_radius)
        res.append(b.apply(f))
    if bodies and comm.size > 1:
        assert b.rigid is not None and b.halo is not None, "fixed body pairs and halos expected"
    u = comm.gather(np.hstack(res), root=0)
    b.destroy()
    if comm.rank == 0:
        u = np.vstack(u)
        np.save(out, u)
        return u
    return None


if __name__ == "__main__":
    main(sys.argv[1])
