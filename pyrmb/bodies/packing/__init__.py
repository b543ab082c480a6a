"""Equilibrium hard-particle configurations by Metropolis Monte Carlo.

The method is described in docs/numerics.md#monte-carlo-initial-states.

Hard spheres (radius R), hard cubes (side h, any orientation) and mixtures of them in a periodic
cube of side L, minimum image.  A generic body is packed as the hard sphere of a given radius.

    shapes = [HardShape.sphere(), HardShape.cube()]
    L = box_side(shapes, [75, 75], phi=0.3)
    p = equilibrium_configuration(shapes, [75, 75], L, seed=3)
    p.q, p.theta, p.species, p.acceptance, p.min_gap

How a state is reached:
- dilute (phi <= LATTICE_PHI): random sequential insertion (random centre and orientation), then MC;
- dense, or when insertion stalls: a simple cubic, bcc or fcc lattice (the one needing the least
  room) filled to the count, the species shuffled over randomly chosen sites; cubes get random
  orientations where they fit and stay aligned elsewhere.  Above MELT_PHI (0.4 for spheres, 0.3
  with cubes), or if the lattice does not fit, it is built in a larger box, melted by MELT_SWEEPS
  sweeps and compressed: one MC sweep alternates with a uniform rescaling of the centres by 70 %
  of the largest overlap-free step (the exact critical scale of every pair: for two cubes of fixed
  orientation min over the 15 axes of r_n / |d.n|), until the box has side L;
- then `sweeps` MC sweeps at the target density: translations (uniform in a cube of half-side
  `step`) and, for cubes, rotations (left-multiplication by a rotation about a uniform axis by an
  angle uniform in [-rot_step, rot_step]); both proposals are symmetric.  During the first half of
  the sweeps the step sizes are adapted toward TARGET_ACCEPTANCE, then frozen; the reported
  acceptance ratios are those of the frozen second half.
A sweep is M trial moves of randomly chosen particles.  Overlap tests use a cell list (cells no
smaller than the largest pair of circumradii) updated on each accepted move; cube-cube pairs use
the separating-axis test of two oriented boxes (15 axes), sphere-cube pairs the closest point of
the cube.  Every random number comes from numpy's Generator seeded with `seed`, so a seed fixes the
configuration.  The final state passes an exact all-pairs overlap check (`overlaps`), else
RuntimeError.

Modules (each public name is re-exported here; import from pyrmb.bodies.packing):
  geometry     HardShape, box_side, overlaps (exact all-pairs check), per-particle arrays
  kernels      every numba kernel: pair separations, critical scales, cell lists, trial moves
  montecarlo   HardParticleMC: sweeps, step adaptation, compression
  starts       random sequential insertion and lattice starting states
  equilibrium  equilibrium_configuration, Packing and the volume-fraction limits
"""

from pyrmb.bodies.packing.equilibrium import (
    LATTICE_PHI,
    MELT_PHI,
    MELT_SWEEPS,
    MIN_IMAGE_FACTOR,
    PHI_MAX,
    Packing,
    PackingError,
    equilibrium_configuration,
)
from pyrmb.bodies.packing.geometry import (
    CUBE_SIDE,
    UNBOUNDED_L,
    HardShape,
    box_side,
    overlap_depths,
    overlaps,
)
from pyrmb.bodies.packing.montecarlo import TARGET_ACCEPTANCE, HardParticleMC

__all__ = [
    "HardShape",
    "Packing",
    "PackingError",
    "HardParticleMC",
    "equilibrium_configuration",
    "overlaps",
    "overlap_depths",
    "UNBOUNDED_L",
    "box_side",
    "CUBE_SIDE",
    "PHI_MAX",
    "MIN_IMAGE_FACTOR",
    "LATTICE_PHI",
    "MELT_PHI",
    "MELT_SWEEPS",
    "TARGET_ACCEPTANCE",
]
