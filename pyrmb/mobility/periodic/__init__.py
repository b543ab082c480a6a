"""Periodic RPY mobility by positively split (spectral) Ewald summation, over MPI.

``PeriodicRPY`` is the backend; ``choose_parameters`` the parameter recipe; ``bench.main`` the
benchmark (``python -m pyrmb bench mobility``).
"""

from pyrmb.mobility.periodic.backend import PeriodicRPY
from pyrmb.mobility.periodic.parameters import EwaldParameters, check_box, choose_parameters

__all__ = ["PeriodicRPY", "EwaldParameters", "choose_parameters", "check_box"]
