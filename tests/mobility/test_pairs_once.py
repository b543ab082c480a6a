"""Each real-space pair stored once (docs/numerics.md#each-pair-stored-once).

With cell lists the neighbour list stores every pair once, in the row of its blob of smaller
order key, and its product adds the pair to both blobs.  Against the per-target list (every pair
twice, ``once=False``): the same pairs, and products equal bitwise, for a rank's blobs among
halo sources, with body ids left out, after a fresh build and after a refresh.
"""

import numpy as np
import pytest

from pyrmb.mobility.periodic.pairlist import NeighbourList
from pyrmb.mobility.periodic.realspace import RealSpaceTable

L, RC, XI = 6.0, 1.1, 2.0


def case(radii, seed=5, n=900):
    """Sources (n, 3) in [0, L), species, forces, a rank's targets among them and order keys."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, L, (n, 3))
    x[:15, 2] = L - 1e-3  # next to a face
    s = rng.integers(0, len(radii), n)
    f = rng.standard_normal((n, 3))
    gt = np.sort(rng.choice(n, n // 2, replace=False))  # this rank's blobs; the rest a halo
    key = rng.permutation(n)  # global blob indices, not the source order
    body = rng.integers(0, 60, n)
    return x, s, f, gt, key, body, rng


@pytest.mark.parametrize("radii", [[0.1746], [0.2, 0.3]])
@pytest.mark.parametrize("with_bodies", [False, True])
def test_pairs_stored_once_give_the_per_target_products_bitwise(radii, with_bodies):
    x, s, f, gt, key, body, rng = case(radii)
    tb = RealSpaceTable(radii, XI, RC * 1.001)
    ids = {"tbody": body[gt], "sbody": body} if with_bodies else {}
    once = NeighbourList(tb, L, RC, skin=0.2)
    full = NeighbourList(tb, L, RC, skin=0.2, once=False)
    assert once.once and not full.once and once.nc >= 3
    for nl in (once, full):
        nl.build(x[gt], gt, s[gt], x, s, key, **ids)
    assert once.n_pairs == full.n_pairs > 0
    # the pairs of two of the rank's blobs once instead of twice: 3/4 of the slots with half a halo
    assert once.n_candidates < 0.8 * full.n_candidates
    u = once.apply(f[gt], f)
    assert np.array_equal(u, full.apply(f[gt], f))
    y = x + 0.09 * rng.uniform(-1.0, 1.0, x.shape)  # within half the skin
    y -= L * np.floor(y / L)
    for nl in (once, full):
        nl.refresh(y[gt], y)
    assert once.n_pairs == full.n_pairs
    assert np.array_equal(once.apply(f[gt], f), full.apply(f[gt], f))


def test_rows_hold_each_pair_once_in_the_smaller_key():
    radii = [0.2, 0.3]
    x, s, f, gt, key, body, rng = case(radii, seed=8)
    tb = RealSpaceTable(radii, XI, RC * 1.001)
    nl = NeighbourList(tb, L, RC, skin=0.2)
    nl.build(x[gt], gt, s[gt], x, s, key)
    rows = nl.sorder[np.repeat(np.arange(nl.start.size - 1), np.diff(nl.start))]
    cols = nl.sorder[nl.nbr.astype(int)]
    assert np.all(key[rows] < key[cols])
    own = np.zeros(len(x), bool)
    own[gt] = True
    assert np.all(own[rows] | own[cols])  # no pair between two halo blobs
    pairs = set(zip(rows.tolist(), cols.tolist()))
    assert len(pairs) == rows.size
    # every pair within r_c with a blob of this rank is there
    d = x[:, None, :] - x[None, :, :]
    d -= L * np.rint(d / L)
    r2 = np.einsum("tjd,tjd->tj", d, d)
    a, b = np.nonzero((r2 < RC * RC) & (key[:, None] < key[None, :]) & (own[:, None] | own[None, :]))
    assert pairs == set(zip(a.tolist(), b.tolist()))
