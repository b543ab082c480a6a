"""Real-space neighbour list (cells beyond r_c pruned per target) against brute force.

Also: the fused pair-coefficient tables against the closed-form RPY minus the W table.
"""

import numpy as np
import pytest

from helpers import fused_coefficients
from pyrmb.mobility.periodic.pairlist import NeighbourList
from pyrmb.mobility.periodic.realspace import RealSpaceTable, _pair_coef


def brute_pairs(x, L, rc):
    """{(t, j, shift)} of all pairs at minimum-image distance < rc (t != j), positions in [0, L)."""
    d = x[:, None, :] - x[None, :, :]
    shift = -np.rint(d / L).astype(int)
    r2 = np.einsum("tjd,tjd->tj", d + shift * L, d + shift * L)
    np.fill_diagonal(r2, np.inf)
    t, j = np.nonzero(r2 < rc * rc)
    return {(a, b, tuple(shift[a, b])) for a, b in zip(t, j)}


@pytest.mark.parametrize("L,rc,nc,span", [(6.0, 1.1, 10, 2), (6.0, 2.5, 1, 1)])
def test_neighbour_list_is_the_brute_force_pair_set(L, rc, nc, span):
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, L, (700, 3))
    w = L / nc
    x[:60] = np.round(x[:60] / w) * w % L  # blobs on cell faces, edges and corners
    x[60:70] = np.nextafter(x[:10], 0.0)
    radii = [0.2, 0.3]
    s = rng.integers(0, 2, len(x))
    tb = RealSpaceTable(radii, 2.0, rc * 1.001)
    nl = NeighbourList(tb, L, rc)
    assert (nl.nc, nl.span) == (nc, span)
    nl.build(x, np.arange(len(x)), s, x, s)
    # back to the caller's numbering: targets and sources are stored in cell order
    t = np.repeat(np.arange(len(x)), np.diff(nl.start))
    j = nl.nbr.astype(int)
    if nl.once:  # cell lists: rows are the sources, each pair stored once (smaller index first)
        t, j = nl.sorder[t], nl.sorder[j]
        assert np.all(t < j)
    elif nl.torder is not None:
        t, j = nl.torder[t], nl.sorder[j]
    got = {(a, b, tuple(int(v) for v in sh)) for a, b, sh in zip(t, j, nl.shift)}
    if nl.once:
        got |= {(b, a, tuple(-int(v) for v in sh)) for a, b, sh in zip(t, j, nl.shift)}
        assert len(got) == 2 * len(t)  # no pair twice
    assert got == brute_pairs(x, L, rc)
    assert nl.n_pairs == len(got)
    # and every stored coefficient is the kernel at the pair's distance
    r = np.linalg.norm(x[t] - x[j] + nl.shift * L, axis=1)
    for e in rng.choice(len(r), 50, replace=False):
        r2 = float(np.sum((x[t[e]] - x[j[e]] + nl.shift[e] * L) ** 2))
        F, D = fused_coefficients(tb, r2, s[t[e]], s[j[e]])
        assert nl.cF[e] == F and abs(nl.cD[e] - D) <= 1e-15 * abs(D)


#: The interpolation error of the W table itself (docs/numerics.md#real-space: a few 1e-12).
W_TABLE_ERROR = 5e-12


@pytest.mark.parametrize(
    "radii,xi,rc", [([0.2, 0.3], 2.0, 1.1), ([0.2435], 0.81, 4.24), ([0.1746], 2.23, 1.96)]
)
def test_fused_coefficients_are_the_closed_form_kernel(radii, xi, rc):
    """Fused tables against closed-form RPY minus the W table, from contact to r_c.

    The fused tables (one interpolation of RPY - W) against the closed-form RPY minus the W
    table, from inside the overlap to r_c, for every pair of radius species (the last two: the
    blob radii and xi of the sphere42 and cube125 production runs).
    """
    tb = RealSpaceTable(radii, xi, rc * 1.001)
    mu0 = 1.0 / (6.0 * np.pi * max(radii))
    rng = np.random.default_rng(7)
    for si in range(len(radii)):
        for sj in range(len(radii)):
            reach = radii[si] + radii[sj]
            r = np.concatenate(
                [rng.uniform(0.5 * reach, rc, 3000), reach + tb.dr_fused * np.arange(-3.0, 6.0)]
            )
            for rv in r:
                F, D = fused_coefficients(tb, rv * rv, si, sj)
                Fc, Dc = _pair_coef(rv, si, sj, tb.radii, tb.F, tb.G, tb.inv_dr, 1.0)
                if rv >= reach + 2.0 * tb.dr_fused:  # beyond the overlap by the stencil: fused
                    assert int(rv * tb.inv_dr_fused) >= tb.k_fused[si, sj]
                assert abs(F - Fc) <= W_TABLE_ERROR * mu0
                assert abs(D - Dc / rv**2) * rv**2 <= W_TABLE_ERROR * mu0
