"""Assembling a simulated system from the config: box, backend, mobility problem, loads.

The one place where option values become physics objects (docs/architecture.md#data-flow).
"""
import numpy as np

from .errors import UserError
from .free_space import FreeSpaceRPY
from .layout import BodyLayout
from .saddle import MobilityProblem

__all__ = ["box_side", "make_backend", "make_problem", "external_loads", "BACKENDS",
           "isolated_velocity", "reference_speeds", "body_force"]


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
    from .periodic import PeriodicRPY, check_box
    check_box(L, max(2 * (np.linalg.norm(s.r_ref, axis=1).max() + s.a) for s in layout.shapes))
    radii = sorted({float(s.a) for s in layout.shapes})
    return PeriodicRPY(layout.comm, L, radii, eta=config.eta, tol=config.ewald_tol,
                       xi=config.ewald_xi or None, n_blobs=layout.n_blobs)


#: -rmb_mobility NAME -> factory(layout, config, L)
BACKENDS = {"free": _free, "periodic": _periodic}


def make_backend(layout, config, L):
    return BACKENDS[config.mobility](layout, config, L)


def make_problem(comm, config, shapes, species, L, prefix="mob_", q=None, theta=None):
    """MobilityProblem for the bodies; with the configuration given (q (M,3), theta (M,4), all
    bodies), -rmb_ewald_tune and -rmb_ewald_view act on it (tuning needs blob positions)."""
    layout = BodyLayout(comm, shapes, species)
    backend = make_backend(layout, config, L)
    if config.mobility == "periodic" and q is not None:
        backend = _tune_and_view(layout, config, L, backend, layout.local(q), layout.local(theta))
    return MobilityProblem(layout, backend, prefix=prefix, pc_reuse_tol=config.reuse_pc_tol,
                           owns_backend=True)


def _tune_and_view(layout, config, L, backend, q, theta):
    from .periodic import PeriodicRPY
    from .quaternion import rotation_matrix
    say = print if layout.comm.rank == 0 else (lambda *a, **k: None)
    if config.ewald_tune:
        r = layout.blob_positions(np.asarray(q), rotation_matrix(np.asarray(theta)))
        backend.destroy()
        backend, table = PeriodicRPY.tune(layout.comm, L, backend.params.radii, r, layout.blob_radius,
                                          eta=config.eta, tol=config.ewald_tol)
        say("# -rmb_ewald_tune: xi, grid M, r_c, seconds per product")
        for xi, M, rc, t in table:
            say(f"#   xi {xi:.4f}  M {M:4d}  r_c {rc:.3f}  {1e3 * t:8.2f} ms"
                + ("  <- kept" if xi == backend.params.xi else ""))
    if config.ewald_view:
        say(backend.view())
    return backend


def body_force(config, shape):
    """External force (3,) on one body of `shape`: -rmb_force, times the blob count of the shape
    when -rmb_force_per is 'blob' (docs/reproduction.md#which-reading-of-psi0-b-and-f)."""
    F = np.asarray(config.force, dtype=float)
    return F * len(shape.r_ref) if config.force_per == "blob" else F


def external_loads(config, n, extra=None, shapes=None, species=None):
    """Force and torque per body, (n, 6): -rmb_force (per body, or per blob with -rmb_force_per
    blob, which needs `shapes` and `species` (n,)) and -rmb_torque, plus per-body extra loads."""
    F = np.zeros((n, 6))
    if config.force_per == "blob":
        if shapes is None or species is None:
            raise ValueError("-rmb_force_per blob needs the shapes and species of the bodies")
        F[:, :3] = np.array([body_force(config, s) for s in shapes])[np.asarray(species)]
    else:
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


def reference_speeds(config, shapes, L):
    """[(U0, U_St)] per species for the run's own external force F (body_force: -rmb_force, per
    body or per blob).

    U0 is the speed along F of one body of the species alone in the run's box (its own backend:
    periodic or unbounded), U_St = F.N_tt.F/|F| that of the same body in unbounded fluid (N_tt
    the free-space body mobility, body frame).  Both are linear in F, so t_s = R/U0 (R = 1)
    scales as 1/|F|.  A zero force has no reference speed: UserError.
    """
    F = np.asarray(config.force, dtype=float)
    if float(np.linalg.norm(F)) == 0.0:
        raise UserError(f"-rmb_force {','.join(f'{x:g}' for x in F)}: the reference speed U0 and "
                        "the time unit t_s = R/U0 are defined by the external force, which must "
                        "not be zero")
    refs = []
    for s in shapes:
        F = body_force(config, s)
        e = F / float(np.linalg.norm(F))
        U = isolated_velocity(config, s, L, force=F)[0]
        refs.append((float(U[:3] @ e), float(F @ s.body_mobility[:3, :3] @ e)))
    return refs
