"""-rmb_ewald_tune (``xi_tuning.tune_xi``) keeps the xi of the cheapest step, not of the cheapest product.

A stand-in backend whose updates and products take known times (sleeps that grow and shrink
with xi the way the real-space and wave-space parts do) makes the choice deterministic: the
product alone is cheapest at the smallest xi, the step (an update and PRODUCTS_PER_UPDATE
products) at another one.
"""

import time
from types import SimpleNamespace

import numpy as np
from mpi4py import MPI

from pyrmb.mobility.periodic.parameters import choose_parameters
from pyrmb.mobility.periodic.xi_tuning import PRODUCTS_PER_UPDATE, UPDATES_PER_BUILD, tune_xi

L, RADII, TOL = 6.0, [0.25], 1e-3
FACTORS = (0.7, 1.0, 1.45)
#: Seconds per product and per refresh at each factor of the default xi (a build costs 5 refreshes).
PRODUCT = {0.7: 0.010, 1.0: 0.012, 1.45: 0.025}
REFRESH = {0.7: 0.060, 1.0: 0.020, 1.45: 0.010}


class TimedStandIn:
    """Backend with the interface tune_xi uses; update and apply sleep for the times above."""

    destroyed = []

    def __init__(self, comm, L, radii, eta, tol, xi=None, n_blobs=None):
        base = choose_parameters(L, radii, tol, n_blobs, eta).xi
        self.factor = min(FACTORS, key=lambda f: abs(f * base - xi))
        self.params = SimpleNamespace(xi=xi, M=16, r_c=1.0)
        self.fresh = True

    def forget_lists(self):
        self.fresh = True

    def update(self, r, radius):
        time.sleep(REFRESH[self.factor] * (5 if self.fresh else 1))
        self.fresh = False

    def apply(self, f):
        time.sleep(PRODUCT[self.factor])
        return f

    def destroy(self):
        TimedStandIn.destroyed.append(self.factor)


def test_the_kept_xi_is_that_of_the_cheapest_step():
    TimedStandIn.destroyed.clear()
    x = np.random.default_rng(1).uniform(0, L, (20, 3))
    kept, table = tune_xi(
        TimedStandIn, MPI.COMM_SELF, L, RADII, x, np.full(20, 0.25), 1.0, TOL, factors=FACTORS, repeats=2
    )
    step = {f: REFRESH[f] * (1 + 5 / UPDATES_PER_BUILD) + PRODUCTS_PER_UPDATE * PRODUCT[f] for f in FACTORS}
    assert min(step, key=step.get) == 1.0 and min(PRODUCT, key=PRODUCT.get) == 0.7
    assert kept.factor == 1.0
    assert sorted(TimedStandIn.destroyed) == [0.7, 1.45]
    for xi, M, rc, t_product, t_update, t_step in table:
        assert t_step == t_update + PRODUCTS_PER_UPDATE * t_product
