"""The Ewald tolerance is honoured for rigid bodies: |M F - (M F)_ref| < tol |(M F)_ref|.

For a few sphere42 and cube125 bodies (bench.suspension: a jittered lattice, random rotations)
at phi 0.1 and 0.4, on one rank, the relative L2 error of the periodic product M F with
``-rmb_ewald_tol`` tol is below tol at 1e-3 ... 1e-8, for both windows, for random blob forces
and for gravity (one force per body along -z, spread evenly over its blobs: the minimum-norm
blob forces of a body force, the body's blobs being centred on it).  The reference is the
Gaussian product at REF_TOL (default suite) or the independent classical Ewald sum of
tests/mobility/ewald_reference.py, against which that product is checked too (slow sweep); the slow
test of the relaxed states (125 bodies at phi 0.4) sees the real-space budget.  The recipe
aims at the tolerance with a measured margin (docs/numerics.md#parameters-from-one-tolerance),
so a recipe that loosens a budget beyond it, or drops one, fails here.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).parent))
from ewald_reference import ewald_rpy  # noqa: E402

from pyrmb.bodies.shapes import load_shape  # noqa: E402
from pyrmb.mobility.periodic import PeriodicRPY  # noqa: E402
from pyrmb.mobility.periodic.bench import suspension  # noqa: E402
from pyrmb.mobility.periodic.parameters import WINDOWS  # noqa: E402

COMM = MPI.COMM_WORLD
TOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
#: The tight reference (its error against the classical Ewald sum: about 0.1 REF_TOL).
REF_TOL = 1e-11


def bodies(shape, n_bodies, phi, seed=3):
    """Blob positions, blob radius, box side and the two force fields of a small suspension.

    Returns
    -------
    x : ndarray (n, 3) ; a : float ; L : float ; forces : dict of ndarray (n, 3)
        "random": standard normal blob forces; "gravity": -z/n_b on each of a body's n_b blobs.
    """
    x, L = suspension(shape, n_bodies, phi, seed)
    a = load_shape(shape).a
    n = x.shape[0]
    per_body = n // n_bodies
    forces = {
        "random": np.random.default_rng(seed).standard_normal((n, 3)),
        "gravity": np.tile([0.0, 0.0, -1.0 / per_body], (n, 1)),
    }
    return x, a, L, forces


def products(x, a, L, forces, tol, window):
    """M F of every force field with the recipe's parameters for tol and window."""
    b = PeriodicRPY(COMM, L, [a], tol=tol, window=window, n_blobs=x.shape[0])
    b.update(x, np.full(x.shape[0], a))
    out = {k: b.apply(f) for k, f in forces.items()}
    b.destroy()
    return out


def rel(u, v):
    return np.linalg.norm(u - v) / np.linalg.norm(v)


def errors_over_tolerances(case, reference, windows=WINDOWS, tols=TOLS):
    """{(window, tol, force): relative error / tol} for every tolerance and window."""
    x, a, L, forces = case
    out = {}
    for window in windows:
        for tol in tols:
            u = products(x, a, L, forces, tol, window)
            for k in forces:
                out[window, tol, k] = rel(u[k], reference[k]) / tol
    return out


def worst(ratio):
    """The case of the largest error over tolerance, and that ratio."""
    key = max(ratio, key=ratio.get)
    return key, ratio[key]


def test_error_below_tolerance_few_spheres_dense():
    """Four sphere42 at phi 0.4 (168 blobs), 1e-3, 1e-5 and 1e-8, against the product at REF_TOL.

    The densest case, where gravity errs most (the real-space truncation adds up coherently).
    """
    x, a, L, forces = case = bodies("sphere42", 4, 0.4)
    tols = (1e-3, 1e-5, 1e-8)
    ratio = errors_over_tolerances(case, products(x, a, L, forces, REF_TOL, "gaussian"), tols=tols)
    key, r = worst(ratio)
    assert r < 1.0, (key, r)
    # the error follows the tolerance: parameters that ignored it would not
    assert all(ratio[w, 1e-8, k] * 1e-8 < 1e-3 * ratio[w, 1e-3, k] * 1e-3 for w in WINDOWS for k in forces)


#: Slow sweep: both shapes at both volume fractions, four sphere42 or two cube125 (168, 250 blobs).
SWEEP = [(s, n, phi) for s, n in (("sphere42", 4), ("cube125", 2)) for phi in (0.1, 0.4)]


@pytest.mark.slow
@pytest.mark.parametrize("shape, n_bodies, phi", SWEEP)
def test_error_below_tolerance_against_direct_ewald(shape, n_bodies, phi):
    """Every tolerance 1e-3 ... 1e-8, both windows, against the classical Ewald sum.

    The tight reference of the default test agrees with that sum to 10 REF_TOL here.
    """
    x, a, L, forces = case = bodies(shape, n_bodies, phi)
    reference = {k: ewald_rpy(x, f, np.full(x.shape[0], a), L) for k, f in forces.items()}
    tight = products(x, a, L, forces, REF_TOL, "gaussian")
    assert all(rel(tight[k], reference[k]) < 10 * REF_TOL for k in forces)
    key, r = worst(errors_over_tolerances(case, reference))
    assert r < 1.0, (key, r)


def relaxed_state(name):
    """Blob positions, blob radius, box side and force fields of studies/bench/states/NAME.txt."""
    from pyrmb.bodies.configuration import read_configuration
    from pyrmb.bodies.packing import box_side
    from pyrmb.bodies.quaternion import rotation_matrix

    c = read_configuration(str(Path(__file__).parents[1] / "studies" / "bench" / "states" / f"{name}.txt"))
    (shape,) = c.shapes
    ref = np.asarray(shape.r_ref, dtype=float)
    x = (c.q[:, None, :] + np.einsum("bij,nj->bni", rotation_matrix(c.theta), ref)).reshape(-1, 3)
    forces = {
        "random": np.random.default_rng(1).standard_normal(x.shape),
        "gravity": np.tile([0.0, 0.0, -1.0 / ref.shape[0]], (x.shape[0], 1)),
    }
    return x, float(shape.a), box_side(c.shapes, [c.n_bodies], float(name[-3:])), forces


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sphere0.4", "cube0.4"])
def test_error_below_tolerance_relaxed_states(name):
    """125 bodies of a relaxed state at phi 0.4, tolerances 1e-3, 1e-4 and 1e-6.

    Many bodies: here the real-space truncation of gravity adds up over the whole box (the few
    bodies above do not see a real-space budget 10x too loose; these states do, 0.93 eps at 1e-4).
    """
    x, a, L, forces = case = relaxed_state(name)
    reference = products(x, a, L, forces, REF_TOL, "gaussian")
    key, r = worst(errors_over_tolerances(case, reference, tols=(1e-3, 1e-4, 1e-6)))
    assert r < 1.0, (key, r)
