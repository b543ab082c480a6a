"""A trajectory of real shapes with chosen positions, orientations and velocities.

A trajectory with chosen positions, orientations and velocities of real shapes (sphere42,
cube125), for the pictures' tests (matplotlib snapshots and ParaView).
"""

import numpy as np

from pyrmb.analysis.synthetic import synthetic_attrs
from pyrmb.bodies.quaternion import random_unit
from pyrmb.bodies.shapes import load_shape
from pyrmb.io import TRAJECTORY_NAME, TrajectoryWriter


def shape_records(names):
    out = []
    for n in names:
        s = load_shape(n)
        out.append(dict(name=s.name, a=s.a, volume=s.volume, U0=1.0, U_St=1.2, r_ref=s.r_ref))
    return out


def write_bodies_run(folder, q, theta, u, species, L, names=("sphere42", "cube125"), dt=0.1):
    """``q, theta, u``: (T, M, 3|4|3) frames; ``species`` (M,) indices into ``names``."""
    q, theta, u = (np.asarray(x, dtype=float) for x in (q, theta, u))
    species = np.asarray(species)
    T, M = q.shape[:2]
    used = [names[i] for i in range(int(species.max()) + 1)]
    attrs = synthetic_attrs(
        M, L, shapes_label="+".join(f"{n}:{int(np.sum(species == i))}" for i, n in enumerate(used))
    )
    with TrajectoryWriter(folder / TRAJECTORY_NAME, attrs, shape_records(used), species) as w:
        w.extend(
            np.arange(T),
            dt * np.arange(T),
            q,
            theta,
            u,
            0.01 * u,
            np.full(T, 5, dtype=np.int32),
            np.full(T, 1e-7),
        )
    return folder / TRAJECTORY_NAME


def random_mixture_run(folder, M=27, T=4, L=9.0, seed=3):
    """A run of M bodies of both shapes on a jittered lattice.

    M bodies on a jittered lattice, half spheres half cubes, random orientations, random
    velocities with a settling mean; positions move with the velocities.
    """
    rng = np.random.default_rng(seed)
    n = round(M ** (1 / 3))
    g = (np.arange(n) + 0.5) * L / n
    base = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)[:M]
    base = base + rng.uniform(-0.15, 0.15, base.shape)
    u = rng.normal(0.0, 0.4, (T, M, 3))
    u[..., 2] -= 0.6
    q = np.mod(base[None] + 0.1 * np.cumsum(u, axis=0), L)
    theta = np.stack([random_unit(rng, M) for _ in range(T)])
    species = np.arange(M) % 2
    return write_bodies_run(folder, q, theta, u, species, L)
