"""Assembling a simulated system from the config: box, backend, mobility problem, loads.

The one place where option values become physics objects (DESIGN section 1).
"""
import numpy as np

from .errors import UserError
from .free_space import FreeSpaceRPY
from .layout import BodyLayout
from .saddle import MobilityProblem

__all__ = ["box_side", "make_backend", "make_problem", "external_loads", "BACKENDS",
           "isolated_velocity"]


def box_side(config, shapes, counts, recorded=0.0):
    """L from -rmb_L, else from -rmb_phi: L = (sum_s N_s V_s / phi)^(1/3), else the L recorded
    in an .h5 configuration; 0 for free space."""
    if config.mobility == "free":
        return 0.0
    if config.L > 0:
        return config.L
    if config.phi > 0:
        volume = sum(s.volume * c for s, c in zip(shapes, counts))
        return (volume / config.phi) ** (1.0 / 3.0)
    if recorded > 0:
        return recorded
    raise UserError("-rmb_mobility periodic needs the box: give -rmb_L or -rmb_phi")


def _free(layout, config, L):
    return FreeSpaceRPY(layout, eta=config.eta)


def _periodic(layout, config, L):
    try:
        from .periodic.backend import PeriodicRPY
    except ImportError as exc:
        raise UserError(f"-rmb_mobility periodic is not available in this build ({exc})")
    radii = sorted({float(s.a) for s in layout.shapes})
    backend = PeriodicRPY(layout.comm, L, radii, eta=config.eta, tol=config.ewald_tol,
                          xi=config.ewald_xi or None)
    return backend


#: -rmb_mobility NAME -> factory(layout, config, L)
BACKENDS = {"free": _free, "periodic": _periodic}


def make_backend(layout, config, L):
    return BACKENDS[config.mobility](layout, config, L)


def make_problem(comm, config, shapes, species, L, prefix="mob_"):
    layout = BodyLayout(comm, shapes, species)
    return MobilityProblem(layout, make_backend(layout, config, L), prefix=prefix)


def external_loads(config, n, extra=None):
    """Force and torque per body from -rmb_force/-rmb_torque plus per-body extra loads: (n, 6)."""
    F = np.zeros((n, 6))
    F[:, :3] = config.force
    F[:, 3:] = config.torque
    if extra is not None:
        F += extra
    return F


def isolated_velocity(config, shape, L, force=(0.0, 0.0, -1.0)):
    """(U, info) of one body of `shape` alone, under `force`, with the config's backend and box.

    Solved on MPI.COMM_SELF by every rank (one body cannot be split over ranks).
    """
    from mpi4py import MPI
    problem = make_problem(MPI.COMM_SELF, config, [shape], np.array([0]), L, prefix="mob_")
    q = np.full((1, 3), 0.5 * L)
    problem.update(q, np.array([[1.0, 0, 0, 0]]))
    F = np.zeros((1, 6))
    F[0, :3] = force
    U = problem.solve(F)[0]
    info = dict(problem.last)
    problem.destroy()
    return U, info
