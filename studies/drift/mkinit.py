"""Initial state for the drift study.

Initial state for the drift study: 125 sphere42 in the box of phi = 0.1 (R = 1), packed by the
Monte Carlo of pyrmb.bodies.packing as hard spheres of contact radius R_EFF (1.1348 = Rg + a, the
blob extent of the steric model).

    python studies/drift/mkinit.py R_EFF SEED OUT.txt
"""

import sys

import numpy as np

from pyrmb.bodies.configuration import Configuration, write_text_configuration
from pyrmb.bodies.packing import HardShape, equilibrium_configuration
from pyrmb.bodies.shapes import parse_species

M, PHI = 125, 0.1

if __name__ == "__main__":
    r_eff, seed, out = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    shapes, counts = parse_species(f"sphere42:{M}", 0.0, 1.0)
    L = (M * 4 * np.pi / 3 / PHI) ** (1 / 3)
    p = equilibrium_configuration([HardShape.sphere(r_eff)], counts, L, seed, sweeps=200)
    print(p.summary(), f"L = {L!r}")
    write_text_configuration(out, Configuration(shapes, p.species, p.q, p.theta))
