"""User errors of the periodic backend name the option to change."""

import numpy as np
import pytest
from mpi4py import MPI

from pyrmb.errors import UserError
from pyrmb.mobility.periodic import PeriodicRPY, check_box, choose_parameters


@pytest.mark.parametrize("tol", [0.0, -1e-3, 0.2, 1.0])
def test_tolerance_out_of_range(tol):
    with pytest.raises(UserError, match="-rmb_ewald_tol"):
        PeriodicRPY(MPI.COMM_WORLD, 10.0, [0.25], tol=tol)


def test_cutoff_beyond_half_box():
    with pytest.raises(UserError, match="-rmb_ewald_xi"):
        choose_parameters(4.0, [0.25], 1e-6, 100, xi=0.5)


def test_grid_too_large():
    with pytest.raises(UserError, match="-rmb_ewald_tol"):
        choose_parameters(2000.0, [0.25], 1e-9, 10**9, memory_limit=1e9)


def test_box_smaller_than_body():
    with pytest.raises(UserError, match="-rmb_L"):
        check_box(1.5, 2.0)
    with pytest.raises(UserError, match="-rmb_L"):
        PeriodicRPY(MPI.COMM_WORLD, 0.4, [0.25], tol=1e-6, n_blobs=1)


def test_unknown_radius():
    b = PeriodicRPY(MPI.COMM_WORLD, 5.0, [0.25], tol=1e-3, n_blobs=2)
    with pytest.raises(ValueError, match="radius"):
        b.update(np.zeros((2, 3)), np.array([0.25, 0.3]))
