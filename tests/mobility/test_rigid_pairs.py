"""Real-space pairs inside one body (docs/numerics.md#pairs-inside-one-body).

With the bodies given, the periodic backend sums the pairs inside one body with coefficients
fixed per shape and leaves them out of the neighbour list.  The product must equal the one of
the plain backend (every pair in the list) to round-off, on 1, 2 and 4 ranks, after list
refreshes and rebuilds; where a periodic image of a body's own blob could lie within the list
radius, the bodies must not be used.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from pyrmb.bodies.layout import BodyLayout
from pyrmb.mobility.periodic import PeriodicRPY
from pyrmb.mobility.periodic.rigid_pairs import RigidBodies
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.bodies.shapes import Shape, load_shape

sys.path.insert(0, str(Path(__file__).parent))
import rigid_mpi_script  # noqa: E402
from helpers import MPIRUN, mpirun_script  # noqa: E402

SCRIPT = Path(__file__).parent / "rigid_mpi_script.py"

#: Round-off bound of the difference of the two sums, relative to max |u|: the coefficients of
#: a pair from its body-frame and from its lab-frame distance differ by a few ulp.
ROUND_OFF = 1e-13


def products(layout, q, theta, f, L, bodies, xi, moves=((0.0, 0.0),)):
    """The products M f of the local blobs at q + shift, for each (shift, turn) in moves."""
    radii = sorted({float(s.a) for s in layout.shapes})
    b = PeriodicRPY(layout.comm, L, radii, tol=1e-6, xi=xi, n_blobs=layout.n_blobs, bodies=bodies)
    out = []
    for shift, turn in moves:
        th = theta + turn * np.roll(theta, 1, axis=1)
        th /= np.linalg.norm(th, axis=1)[:, None]
        r = layout.blob_positions(q + shift, rotation_matrix(th))
        b.update(r, layout.blob_radius)
        out.append(b.apply(f))
    return b, out


def test_product_equals_the_full_list_after_refresh_and_rebuild():
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    species = np.array([0, 1, 0, 1, 1, 0, 1, 0])
    layout = BodyLayout(MPI.COMM_SELF, shapes, species)
    q, theta, f, L = rigid_mpi_script.bodies_in_a_box(layout)
    # a small move keeps the list (refresh), a large one rebuilds it
    moves = ((0.0, 0.0), (0.01, 0.002), (0.6, 0.3))
    plain, u0 = products(layout, q, theta, f, L, None, 1.5, moves)
    rigid, u1 = products(layout, q, theta, f, L, RigidBodies.from_layout(layout), 1.5, moves)
    assert rigid.rigid is not None and plain.rigid is None
    assert rigid.list_refreshes >= 1 and rigid.list_builds >= 2
    for a, b in zip(u0, u1):
        assert np.abs(b - a).max() <= ROUND_OFF * np.abs(a).max()
    # every pair once: the list's pairs plus the bodies' are the full list's pairs
    assert rigid.nlist.n_pairs + rigid.rigid.n_pairs == plain.nlist.n_pairs
    assert rigid.rigid.n_pairs > 0.3 * plain.nlist.n_pairs  # cubes: about half the pairs


def test_a_body_longer_than_the_box_allows_keeps_its_pairs_in_the_list():
    # a rod of 10 blobs, 9.45 R long, in a box of 12 R: the far end's periodic image lies within
    # r_c of the near end, so leaving a body's pairs out by body id would drop that pair
    r_ref = np.c_[1.05 * (np.arange(10.0) - 4.5), np.zeros(10), np.zeros(10)]
    rod = Shape("rod", r_ref, 0.2435531, volume=1.0, kind="generic", size=5.0)
    layout = BodyLayout(MPI.COMM_SELF, [rod], np.array([0, 0]))
    q = np.array([[1.5, 3.0, 3.0], [1.5, 9.0, 9.0]])
    theta = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    f = np.random.default_rng(3).standard_normal((20, 3))
    plain, (u0,) = products(layout, q, theta, f, 12.0, None, 1.5)
    rigid, (u1,) = products(layout, q, theta, f, 12.0, RigidBodies.from_layout(layout), 1.5)
    assert 12.0 - 9.45 < rigid.params.r_c  # the image pair counts
    assert rigid.nlist.nc >= 3 and rigid.rigid is None
    assert np.array_equal(u0, u1)


def run(n, tmp):
    return mpirun_script(SCRIPT, n, tmp / f"u_{n}.npy")


#: 2 ranks in the default suite, 4 (oversubscribed on the 2-core machines) in the slow one.
RANK_COUNTS = [2, pytest.param(4, marks=pytest.mark.slow)]


@pytest.mark.mpi
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not found")
@pytest.mark.parametrize("n", RANK_COUNTS)
def test_ranks_agree_with_the_full_list_on_one_rank(tmp_path, n):
    ref = rigid_mpi_script.main(tmp_path / "ref.npy", MPI.COMM_SELF, bodies=False)
    u = run(n, tmp_path)
    assert np.abs(u - ref).max() <= ROUND_OFF * np.abs(ref).max(), n


def test_the_tuned_backend_keeps_the_pairs_inside_the_bodies():
    """-rmb_ewald_tune's backends (PeriodicRPY.tune with bodies=) sum the pairs inside a body.

    The kept backend has the fixed body pairs, and its product agrees with a plain backend at
    its own xi to round-off.
    """
    shapes = [load_shape("sphere42"), load_shape("cube125")]
    species = np.array([0, 1, 0, 1, 1, 0, 1, 0])
    layout = BodyLayout(MPI.COMM_SELF, shapes, species)
    q, theta, f, L = rigid_mpi_script.bodies_in_a_box(layout)
    r = layout.blob_positions(q, rotation_matrix(theta))
    radii = sorted({float(s.a) for s in layout.shapes})
    bodies = RigidBodies.from_layout(layout)
    tuned, table = PeriodicRPY.tune(
        layout.comm, L, radii, r, layout.blob_radius, tol=1e-3, factors=(1.3, 1.5), repeats=1, bodies=bodies
    )
    assert len(table) == 2 and tuned.rigid is not None and tuned.bodies is bodies
    plain = PeriodicRPY(layout.comm, L, radii, tol=1e-3, xi=tuned.params.xi, n_blobs=layout.n_blobs)
    for b in (tuned, plain):
        b.update(r, layout.blob_radius)
    u, ref = tuned.apply(f), plain.apply(f)
    assert np.abs(u - ref).max() <= ROUND_OFF * np.abs(ref).max()
