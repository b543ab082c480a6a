"""Random non-overlapping clusters of bodies in free space (benchmarks and tests).

Random sequential addition of circumscribed spheres (radius = body circumradius + blob radius)
in a cube of side (sum V / phi)^(1/3): no two bodies can overlap, whatever their orientations.
For equilibrium periodic configurations use pyrmb.bodies.packing instead.
"""

import numpy as np

from pyrmb.errors import UserError
from pyrmb.bodies.quaternion import random_unit

__all__ = ["random_cluster"]

#: Attempts per body before random sequential addition gives up.
MAX_ATTEMPTS = 20000


def random_cluster(shapes, counts, phi, seed):
    """A random non-overlapping cluster of bodies at a local volume fraction.

    Parameters
    ----------
    shapes : sequence of pyrmb.bodies.shapes.Shape
        The species.
    counts : sequence of int
        Bodies of each species.
    phi : float
        Volume fraction of the bodies in the cube they are placed in.
    seed : int
        Seed of the random generator.

    Returns
    -------
    q : ndarray, shape (M, 3)
        Centres, in units of R, with their mean at the origin.
    theta : ndarray, shape (M, 4)
        Uniformly random unit quaternions.
    species : ndarray, shape (M,)
        Species index of each body (shuffled).

    Raises
    ------
    UserError
        If a body cannot be placed within ``MAX_ATTEMPTS`` attempts.
    """
    rng = np.random.default_rng(seed)
    species = np.repeat(np.arange(len(shapes)), counts)
    rng.shuffle(species)
    excl = np.array([np.linalg.norm(s.r_ref, axis=1).max() + s.a for s in shapes])[species]
    side = (sum(s.volume * c for s, c in zip(shapes, counts)) / phi) ** (1.0 / 3.0)
    q = np.zeros((len(species), 3))
    for p in range(len(species)):
        for _ in range(MAX_ATTEMPTS):
            x = rng.random(3) * side
            if p == 0 or np.all(np.linalg.norm(q[:p] - x, axis=1) >= excl[:p] + excl[p]):
                q[p] = x
                break
        else:
            raise UserError(f"random cluster: could not place body {p} at local phi {phi}")
    return q - q.mean(axis=0), random_unit(rng, len(species)), species
