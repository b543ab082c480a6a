"""Hard-particle geometry: the shapes, the box side of a volume fraction, the exact overlap check.

A hard sphere has size = radius, a hard cube size = side (any orientation); overlaps are tested
with the minimum image in a periodic cube of side L (the kernels are in pyrmb.bodies.packing.kernels).
"""

import math
from dataclasses import dataclass

import numpy as np

from pyrmb.bodies import quaternion
from pyrmb.bodies.shapes import CUBE_SIDE
from pyrmb.bodies.packing.kernels import _KINDS, _overlap_pairs_brute

__all__ = [
    "HardShape",
    "box_side",
    "overlaps",
    "overlap_depths",
    "particle_arrays",
    "cell_grid",
    "CUBE_SIDE",
    "UNBOUNDED_L",
]


@dataclass(frozen=True)
class HardShape:
    """A hard particle of the Monte Carlo.

    Parameters
    ----------
    kind : {'sphere', 'cube'}
    size : float
        Radius (sphere) or side (cube), in units of R; positive and finite.

    Raises
    ------
    ValueError
        For another kind or a size that is not positive and finite.
    """

    kind: str
    size: float

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"HardShape kind {self.kind!r}: expected one of {sorted(_KINDS)}")
        if not (self.size > 0 and math.isfinite(self.size)):
            raise ValueError(f"HardShape size must be positive, got {self.size}")

    @classmethod
    def sphere(cls, radius=1.0):
        """A hard sphere of the given radius."""
        return cls("sphere", float(radius))

    @classmethod
    def cube(cls, side=CUBE_SIDE):
        """A hard cube of the given side (default: the volume of the unit sphere)."""
        return cls("cube", float(side))

    @property
    def volume(self):
        """Volume, in units of R^3."""
        return 4.0 * math.pi / 3.0 * self.size**3 if self.kind == "sphere" else self.size**3

    @property
    def circumradius(self):
        """Radius of the circumscribed sphere."""
        return self.size if self.kind == "sphere" else 0.5 * math.sqrt(3.0) * self.size

    @property
    def inradius(self):
        """Radius of the inscribed sphere."""
        return self.size if self.kind == "sphere" else 0.5 * self.size

    @property
    def half(self):
        """Radius for spheres, half-side for cubes (the kernels' size parameter)."""
        return self.size if self.kind == "sphere" else 0.5 * self.size


def box_side(shapes, counts, phi):
    """Side of the cube in which the particles fill the volume fraction phi.

    Parameters
    ----------
    shapes : sequence of HardShape or pyrmb.bodies.shapes.Shape
        Anything with a ``volume``.
    counts : sequence of int
        Particles of each shape.
    phi : float
        Volume fraction.

    Returns
    -------
    float
        L with sum(counts * V) / L^3 = phi.
    """
    vol = sum(c * s.volume for s, c in zip(shapes, counts))
    return (vol / phi) ** (1.0 / 3.0)


def particle_arrays(shapes, species):
    """Per-particle arrays of the kernels.

    Parameters
    ----------
    shapes : sequence of HardShape
    species : array_like of int, shape (M,)
        Indices into `shapes`.

    Returns
    -------
    kind : ndarray of int64, shape (M,)
    half : ndarray, shape (M,)
        Radius or half-side.
    circ : ndarray, shape (M,)
        Circumradius.
    """
    kind = np.array([_KINDS[shapes[s].kind] for s in species], dtype=np.int64)
    half = np.array([shapes[s].half for s in species], dtype=float)
    circ = np.array([shapes[s].circumradius for s in species], dtype=float)
    return kind, half, circ


def cell_grid(L, circ, half, n):
    """Cells per side of the cell list and a safe cell capacity.

    Parameters
    ----------
    L : float
        Box side.
    circ, half : ndarray, shape (M,)
        Circumradii and radii/half-sides (see :func:`particle_arrays`).
    n : int
        Number of particles.

    Returns
    -------
    nc : int
        Cells per side; the cell side is at least the largest sum of two circumradii.
    cap : int
        Particles a cell can hold without overlaps (at most n).
    """
    reach = 2.0 * float(np.max(circ))
    nc = max(1, min(int(L / reach), int(round((4 * n + 27) ** (1.0 / 3.0)))))  # dilute: few cells
    c = L / nc
    rin = float(np.min(half))  # inscribed-sphere radius (half-side for cubes)
    cap = int((c + 2 * rin) ** 3 / (4.0 / 3.0 * math.pi * rin**3)) + 4
    return nc, min(n, cap)


def overlaps(q, theta, species, shapes, L):
    """Exact all-pairs overlap check with the minimum image.

    Touching (zero gap) counts as overlap.

    Parameters
    ----------
    q, theta, species, shapes, L
        As for :func:`overlap_depths`.

    Returns
    -------
    list of tuple of int
        The overlapping pairs (i, j), i < j.
    """
    return [(i, j) for i, j, _ in overlap_depths(q, theta, species, shapes, L)]


#: Box side standing for unbounded space in the overlap check (L = 0): the minimum-image shift
#: L * floor(d / L + 1/2) is then 0 for every finite offset d.
UNBOUNDED_L = 1e300


def overlap_depths(q, theta, species, shapes, L):
    """Overlapping pairs and their depths.

    Parameters
    ----------
    q : array_like, shape (M, 3)
        Centres.
    theta : array_like, shape (M, 4)
        Unit quaternions.
    species : array_like of int, shape (M,)
        Indices into `shapes`.
    shapes : sequence of HardShape
    L : float
        Side of the periodic box (minimum image); 0 for unbounded space.

    Returns
    -------
    list of tuple
        (i, j, depth), i < j, depth = -gap >= 0 (the separating-axis bound for cube pairs).
    """
    species = np.asarray(species, dtype=np.int64)
    kind, half, circ = particle_arrays(shapes, species)
    R = np.ascontiguousarray(quaternion.rotation_matrix(np.asarray(theta, dtype=float)))
    pairs, _ = _overlap_pairs_brute(
        np.ascontiguousarray(q, dtype=float), R, kind, half, circ, float(L) if L > 0 else UNBOUNDED_L
    )
    return [(int(i), int(j), -float(g)) for i, j, g in pairs]
