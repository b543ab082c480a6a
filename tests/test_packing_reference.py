"""The package pyrmb/packing/ reproduces, bit for bit, the single module pyrmb/packing.py.

Splitting pyrmb/packing.py into the package pyrmb/packing/ moved code without changing it, so a
seed must still give exactly the same configuration: the same numpy random stream consumed in the
same order, the same numba kernels.  Two references:

- ``RECORDED``: SHA-256 digests of the cases below, computed by running the unchanged
  single-module code (main at commit 56f5623, numpy 1.24.2, numba 0.56.4, x86-64 Debian 12) with
  ``python tests/test_packing_reference.py`` in that tree before the split.  A digest covers the
  arrays q, theta, species byte for byte and every scalar of the Packing (float.hex), so any
  change of the random stream, the order of moves or the floating-point operations changes it.
To recompute the records from another checkout, run this file as a script with that tree's
pyrmb first on the path (``PYTHONPATH=TREE python tests/test_packing_reference.py``): it prints
every record as JSON.

The cases take every path of equilibrium_configuration: random insertion (dilute spheres), a
lattice at the target density (spheres at phi 0.38), and a lattice melted at phi 0.3 and
compressed (a sphere-cube mixture at phi 0.35, rotations and the separating-axis test included).
"""

import hashlib
import json

import numpy as np
import pytest

from pyrmb.packing import HardShape, box_side, equilibrium_configuration

#: name -> (shapes as (kind, size), counts, phi, seed, sweeps)
CASES = {
    "spheres-insertion": ((("sphere", 1.0),), (40,), 0.2, 7, 20),
    "spheres-lattice": ((("sphere", 1.0),), (30,), 0.38, 11, 20),
    "mixture-compression": ((("sphere", 1.0), ("cube", None)), (16, 16), 0.35, 3, 20),
}

#: Digests of the pre-split pyrmb/packing.py (see the module docstring).
RECORDED = {
    "mixture-compression": "0992e08e36474966def5ae716b5d320364c6a9736562ad533b70ec55ffa32739",
    "spheres-insertion": "5ac390ad06368caf9f184c79b176b697e7d08c709674979fbf7cf9f7d6fb0b61",
    "spheres-lattice": "948595a20ae23f202a66d3a0b4c61286da6e332bb7a59690f93f3f50a55eeb65",
}

SCALARS = ("L", "phi", "acceptance", "rotation_acceptance", "step", "rot_step", "min_gap", "rms_displacement")


def packing_of(name):
    """The Packing of case `name` with the pyrmb.packing on the path."""
    shapes, counts, phi, seed, sweeps = CASES[name]
    hard = [
        HardShape.sphere(size)
        if kind == "sphere"
        else (HardShape.cube() if size is None else HardShape.cube(size))
        for kind, size in shapes
    ]
    L = box_side(hard, counts, phi)
    return equilibrium_configuration(hard, counts, L, seed=seed, sweeps=sweeps)


def record(p):
    """The Packing as JSON-able exact data: arrays as hex of their bytes, floats as float.hex."""
    return {
        "q": np.ascontiguousarray(p.q, dtype="<f8").tobytes().hex(),
        "theta": np.ascontiguousarray(p.theta, dtype="<f8").tobytes().hex(),
        "species": np.ascontiguousarray(p.species, dtype="<i8").tobytes().hex(),
        "start": p.start,
        "sweeps": int(p.sweeps),
        "seed": int(p.seed),
        "compression_sweeps": int(p.compression_sweeps),
        **{k: float(getattr(p, k)).hex() for k in SCALARS},
    }


def digest(rec):
    return hashlib.sha256(json.dumps(rec, sort_keys=True).encode()).hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_same_packing_as_recorded_from_the_single_module(name):
    rec = record(packing_of(name))
    assert rec["start"].split()[0] in ("insertion", "sc", "bcc", "fcc")
    assert digest(rec) == RECORDED[name], (name, rec["start"])


if __name__ == "__main__":
    import pyrmb

    print(
        json.dumps(
            {"pyrmb": pyrmb.__file__, "records": {name: record(packing_of(name)) for name in sorted(CASES)}}
        )
    )
