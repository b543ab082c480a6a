"""A seed gives the same packing bit for bit, in every process: the package pyrmb/bodies/packing/.

Splitting pyrmb/bodies/packing.py into the package pyrmb/bodies/packing/ moved code without changing it; at
the split this file compared SHA-256 digests of the cases below with digests recorded from the
single module (main at 56f5623). Those digests turned out to belong to one CPU: numba compiles
its kernels for the host processor (for example whether a*b + c becomes one fused multiply-add),
so another processor gives other last bits, and the recorded digests failed on a new machine
(AMD EPYC, 2026-12-17) for the unchanged pre-split code as well. What stays true on every
machine, and what a run's restart and the campaign's reproducibility rely on, is that the same
seed and options give exactly the same configuration: the same numpy random stream consumed in
the same order, the same kernels. The test compares, byte for byte, the packing made in the test
process with the one a fresh Python process makes (``python tests/bodies/test_packing_reference.py``
prints every record as JSON).

The cases take every path of equilibrium_configuration: random insertion (dilute spheres), a
lattice at the target density (spheres at phi 0.38), and a lattice melted at phi 0.3 and
compressed (a sphere-cube mixture at phi 0.35, rotations and the separating-axis test included).
"""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, when run as a script
from conftest import child_env  # noqa: E402
from pyrmb.bodies.packing import HardShape, box_side, equilibrium_configuration  # noqa: E402

#: name -> (shapes as (kind, size), counts, phi, seed, sweeps)
CASES = {
    "spheres-insertion": ((("sphere", 1.0),), (40,), 0.2, 7, 20),
    "spheres-lattice": ((("sphere", 1.0),), (30,), 0.38, 11, 20),
    "mixture-compression": ((("sphere", 1.0), ("cube", None)), (16, 16), 0.35, 3, 20),
}

SCALARS = ("L", "phi", "acceptance", "rotation_acceptance", "step", "rot_step", "min_gap", "rms_displacement")


def packing_of(name):
    """The Packing of case `name` with the pyrmb.bodies.packing on the path."""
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


@pytest.fixture(scope="module")
def fresh_process_records():
    """Every case's record, made by a fresh Python process running this file."""
    out = subprocess.run(
        [sys.executable, __file__], capture_output=True, text=True, check=True, timeout=600, env=child_env()
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["records"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_same_seed_gives_the_same_packing_in_a_fresh_process(name, fresh_process_records):
    rec = record(packing_of(name))
    assert rec["start"].split()[0] in ("insertion", "sc", "bcc", "fcc")
    assert rec == fresh_process_records[name], (name, rec["start"])
    assert digest(rec) == digest(fresh_process_records[name])


if __name__ == "__main__":
    import pyrmb

    print(
        json.dumps(
            {"pyrmb": pyrmb.__file__, "records": {name: record(packing_of(name)) for name in sorted(CASES)}}
        )
    )
