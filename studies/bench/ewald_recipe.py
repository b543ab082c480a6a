"""The Ewald recipe before and after it was aimed at the tolerance, side by side: CPU ms per product and error of M F.

    NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python studies/bench/ewald_recipe.py \
        --state studies/bench/states/cube0.4.txt --phi 0.4 --tol 1e-4 --rounds 3

For the bodies of a relaxed state (studies/bench/states/) in the box of volume fraction phi, on
one rank with the pairs inside a body as ``-rmb_mobility periodic`` has them, for each window
(gaussian, es) and each recipe ("before": the budgets of parameters.RECIPE and
es_window.ES_RECIPE before that, in BEFORE; "after": the current ones) it prints the
parameters, the CPU ms per product (median of the rounds; the rounds interleave the four
backends, so machine load hits them alike) and the relative error of M F for random blob forces
and for gravity (-z on every body, spread evenly over its blobs) against the Gaussian product
at tol 1e-11 (docs/performance.md#ewald-recipe-aimed-at-the-tolerance).
"""

import argparse
import contextlib
import time

import numpy as np
from mpi4py import MPI

from pyrmb.bodies.configuration import read_configuration
from pyrmb.bodies.packing import box_side
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.mobility.periodic import PeriodicRPY, choose_parameters
from pyrmb.mobility.periodic import es_window, parameters
from pyrmb.mobility.periodic.rigid_pairs import RigidBodies
from pyrmb.mobility.periodic.xi_tuning import PRODUCTS_PER_UPDATE, UPDATES_PER_BUILD

#: The budgets of the recipe before it was aimed at the tolerance (fractions of the tolerance).
BEFORE = (
    {"sigma_factor": 1.1, "m_tol": 1.0, "alias_tol": 0.1, "k_tol": 0.1, "rc_tol": 1.0},
    {"alias_tol": 0.1},
)
REF_TOL = 1e-11


@contextlib.contextmanager
def budgets(recipe):
    """Temporarily the budgets `recipe` (None: the current ones)."""
    saved = dict(parameters.RECIPE), dict(es_window.ES_RECIPE)
    if recipe is not None:
        parameters.RECIPE.update(recipe[0])
        es_window.ES_RECIPE.update(recipe[1])
    es_window.es_candidates.cache_clear()
    try:
        yield
    finally:
        parameters.RECIPE.clear()
        parameters.RECIPE.update(saved[0])
        es_window.ES_RECIPE.clear()
        es_window.ES_RECIPE.update(saved[1])
        es_window.es_candidates.cache_clear()


def suspension(path, phi):
    """Unwrapped blob positions (N, 3), blob radius, box side, RigidBodies and the two force fields."""
    c = read_configuration(path)
    (shape,) = c.shapes
    ref = np.asarray(shape.r_ref, dtype=float)
    R = rotation_matrix(c.theta)
    x = (c.q[:, None, :] + np.einsum("bij,nj->bni", R, ref)).reshape(-1, 3)
    nb, ns = c.n_bodies, ref.shape[0]
    bodies = RigidBodies(
        ((ref, float(shape.a)),), ((0, np.arange(nb * ns).reshape(nb, ns)),), np.repeat(np.arange(nb), ns)
    )
    forces = {
        "random": np.random.default_rng(1).standard_normal(x.shape),
        "gravity": np.tile([0.0, 0.0, -1.0 / ns], (x.shape[0], 1)),
    }
    return x, float(shape.a), box_side(c.shapes, [nb], phi), bodies, forces


def backend(x, a, L, bodies, tol, window, recipe):
    with budgets(recipe):
        p = choose_parameters(L, [a], tol, x.shape[0], window=window)
    b = PeriodicRPY(MPI.COMM_WORLD, L, [a], tol=tol, params=p, window=window, bodies=bodies)
    b.update(x, np.full(x.shape[0], a))
    return b


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--state", required=True)
    ap.add_argument("--phi", type=float, required=True)
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--windows", default="gaussian,es")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--products", type=int, default=5)
    args = ap.parse_args()
    x, a, L, bodies, forces = suspension(args.state, args.phi)
    ref = backend(x, a, L, bodies, REF_TOL, "gaussian", None)
    u_ref = {k: ref.apply(f) for k, f in forces.items()}
    ref.destroy()
    runs = {}
    for window in args.windows.split(","):
        for label, recipe in (("before", BEFORE), ("after", None)):
            b = backend(x, a, L, bodies, args.tol, window, recipe)
            err = {
                k: np.linalg.norm(b.apply(f) - u_ref[k]) / np.linalg.norm(u_ref[k]) for k, f in forces.items()
            }
            runs[window, label] = (b, err, [], [], [])
    f = forces["random"]
    radius = np.full(x.shape[0], a)
    for _ in range(args.rounds):
        for b, _, ms, refresh, build in runs.values():
            t0 = time.process_time()
            for _ in range(args.products):
                b.apply(f)
            ms.append(1e3 * (time.process_time() - t0) / args.products)
            t0 = time.process_time()
            b.update(x, radius)  # keeps the real-space list: a refresh
            refresh.append(1e3 * (time.process_time() - t0))
            b.forget_lists()
            t0 = time.process_time()
            b.update(x, radius)
            build.append(1e3 * (time.process_time() - t0))
    print(
        f"# {args.state}, phi {args.phi}, N = {x.shape[0]} blobs, L = {L:.4g}, tol {args.tol:g}, 1 rank, CPU ms"
    )
    print(
        f"{'window':>8} {'recipe':>6} {'xi':>6} {'M':>4} {'P':>3} {'r_c':>6} {'ms/product':>10} "
        f"{'rounds':>30} {'refresh':>7} {'build':>7} {'step':>7} {'err random':>10} {'err gravity':>11}"
    )
    step = {}
    for (window, label), (b, err, ms, refresh, build) in runs.items():
        p = b.params
        # the tuner's step model: t_refresh + t_build / UPDATES_PER_BUILD + PRODUCTS_PER_UPDATE t_product
        t = np.median(refresh) + np.median(build) / UPDATES_PER_BUILD + PRODUCTS_PER_UPDATE * np.median(ms)
        step[window, label] = (np.median(ms), t)
        print(
            f"{window:>8} {label:>6} {p.xi:6.3f} {p.M:4d} {p.P:3d} {p.r_c:6.3f} {np.median(ms):10.1f} "
            f"{' '.join(f'{m:.1f}' for m in ms):>30} {np.median(refresh):7.1f} {np.median(build):7.1f} "
            f"{t:7.1f} {err['random']:10.2e} {err['gravity']:11.2e}"
        )
    for window in args.windows.split(","):
        (pb, sb), (pa, sa) = step[window, "before"], step[window, "after"]
        print(f"# {window}: after / before = {pa / pb:.3f} per product, {sa / sb:.3f} per modelled step")


if __name__ == "__main__":
    main()
