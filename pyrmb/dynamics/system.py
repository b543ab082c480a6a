"""Assembling a simulated system from the config: box, backend, mobility problem, loads.

The one place where option values become physics objects (docs/architecture.md#data-flow):
:class:`System` owns, for one configuration, the shapes, the counts, the box side L and the
volume fraction phi, the case name, the layout, the backend, the loads and the mobility problem;
every command builds its problem through it (``make_problem`` is its one-call form).  Here too
are its parts as functions of the options: the case of a configuration (:func:`volume_fraction`,
:func:`case_name`; the box side from the options is :func:`pyrmb.dynamics.initial.box_side`,
which the initial configuration uses without the solver stack), the blob mobility backends of
-rmb_mobility (:data:`BACKENDS`, :func:`make_backend`, :func:`tune_and_view`), the external
loads (:func:`body_force`, :func:`external_loads`), and the reference speeds U0 and U_St, which
solve for one body alone.
"""

import dataclasses
import logging
import time

import numpy as np

from pyrmb.bodies.configuration import Configuration
from pyrmb.bodies.layout import BodyLayout
from pyrmb.bodies.quaternion import rotation_matrix
from pyrmb.dynamics.initial import box_side, initial_configuration
from pyrmb.errors import UserError
from pyrmb.log import LARGE_BODIES, PROGRESS, SLOW_STAGE_SECONDS
from pyrmb.mobility.free_space import FreeSpaceRPY
from pyrmb.solve.saddle import MobilityProblem

__all__ = [
    "System",
    "volume_fraction",
    "case_name",
    "BACKENDS",
    "make_backend",
    "tune_and_view",
    "body_force",
    "external_loads",
    "make_problem",
    "isolated_velocity",
    "reference_speeds",
]

_log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------ the case
def volume_fraction(shapes, species, L):
    """The volume fraction phi = sum over bodies of V / L^3 (docs/numerics.md#units); 0 when L = 0 (free space).

    Parameters
    ----------
    shapes : list of pyrmb.bodies.shapes.Shape
    species : sequence of int, (M,)
        The shape index of every body.
    L : float
        Box side (units of R).

    Returns
    -------
    float
    """
    if L <= 0:
        return 0.0
    return sum(shapes[s].volume for s in species) / L**3


def case_name(shapes, counts, L, mobility):
    """The case of a run, ``sphere42:27 L=9.5 mobility=periodic``: what a restart must match.

    Parameters
    ----------
    shapes : list of pyrmb.bodies.shapes.Shape
    counts : sequence of int, (S,)
    L : float
        Box side of the configuration.
    mobility : str

    Returns
    -------
    str
    """
    kinds = "+".join(f"{s.name}:{c}" for s, c in zip(shapes, counts))
    return f"{kinds} L={L:.6g} mobility={mobility}"


# ------------------------------------------------------------------------------ the backends of -rmb_mobility
def _free(layout, config, L):
    return FreeSpaceRPY(layout, eta=config.eta)


def _periodic(layout, config, L):
    from pyrmb.mobility.periodic import PeriodicRPY, check_box
    from pyrmb.mobility.periodic.rigid_pairs import RigidBodies

    check_box(L, max(2 * (np.linalg.norm(s.r_ref, axis=1).max() + s.a) for s in layout.shapes))
    radii = sorted({float(s.a) for s in layout.shapes})
    return PeriodicRPY(
        layout.comm,
        L,
        radii,
        eta=config.eta,
        tol=config.ewald_tol,
        xi=config.ewald_xi or None,
        n_blobs=layout.n_blobs,
        window=config.ewald_window,
        bodies=RigidBodies.from_layout(layout),
    )


#: -rmb_mobility NAME -> factory(layout, config, L) of the blob mobility backend: ``free``
#: :class:`pyrmb.mobility.free_space.FreeSpaceRPY`, ``periodic``
#: :class:`pyrmb.mobility.periodic.PeriodicRPY` from -rmb_ewald_tol and -rmb_ewald_xi.
BACKENDS = {"free": _free, "periodic": _periodic}


def make_backend(layout, config, L):
    """The blob mobility backend of -rmb_mobility.

    The blob mobility backend of -rmb_mobility for `layout` in the box of side L (0: free
    space), with no -rmb_ewald_tune/-rmb_ewald_view.
    """
    return BACKENDS[config.mobility](layout, config, L)


def tune_and_view(layout, config, L, backend, q, theta):
    """-rmb_ewald_tune and -rmb_ewald_view on a periodic backend at a state (collective).

    Parameters
    ----------
    layout : pyrmb.bodies.layout.BodyLayout
    config : pyrmb.options.Config
        ``ewald_tune``, ``ewald_view``, ``eta`` and ``ewald_tol`` are used.
    L : float
        Box side (units of R).
    backend : pyrmb.mobility.periodic.PeriodicRPY
        Destroyed when -rmb_ewald_tune replaces it.
    q, theta : ndarray, (m, 3) and (m, 4)
        Centres and unit quaternions of the rank's bodies.

    Returns
    -------
    pyrmb.mobility.periodic.PeriodicRPY
        The backend of the fastest xi with -rmb_ewald_tune (its table is logged), else
        `backend`; with -rmb_ewald_view its parameters are logged.
    """
    from pyrmb.mobility.periodic import PeriodicRPY
    from pyrmb.mobility.periodic.xi_tuning import PRODUCTS_PER_UPDATE, UPDATES_PER_BUILD

    if config.ewald_tune:
        r = layout.blob_positions(np.asarray(q), rotation_matrix(np.asarray(theta)))
        backend.destroy()
        backend, table = PeriodicRPY.tune(
            layout.comm,
            L,
            backend.params.radii,
            r,
            layout.blob_radius,
            eta=config.eta,
            tol=config.ewald_tol,
            window=config.ewald_window,
            bodies=backend.bodies,
        )
        _log.info(
            "# -rmb_ewald_tune: xi, grid M, r_c, ms per product, per update (a refresh and "
            f"1/{UPDATES_PER_BUILD} of a list build), per step (the update and {PRODUCTS_PER_UPDATE} products)"
        )
        for xi, M, rc, t, tu, ts in table:
            _log.info(
                f"#   xi {xi:.4f}  M {M:4d}  r_c {rc:.3f}  {1e3 * t:8.2f} {1e3 * tu:8.2f} {1e3 * ts:8.2f} ms"
                + ("  <- kept" if xi == backend.params.xi else "")
            )
    if config.ewald_view:
        _log.info(backend.view())
    return backend


# ------------------------------------------------------------------------------ the loads of the options
def body_force(config, shape):
    """The external force (3,) on one body of `shape`.

    External force (3,) on one body of `shape`: -rmb_force, times the blob count of the shape
    when -rmb_force_per is 'blob' (docs/reproduction.md#which-reading-of-psi0-b-and-f).
    """
    F = np.asarray(config.force, dtype=float)
    return F * len(shape.r_ref) if config.force_per == "blob" else F


def external_loads(config, n, extra=None, shapes=None, species=None):
    """Force and torque per body, (n, 6), from the options.

    Force and torque per body, (n, 6): -rmb_force (per body, or per blob with -rmb_force_per
    blob, which needs `shapes` and `species` (n,)) and -rmb_torque, plus per-body extra loads.
    """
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


# ------------------------------------------------------------------------------ the system
class System:
    """One simulated system, built once from the config and a configuration.

    It owns what the commands need of it: the shapes and counts, the box side L and the volume
    fraction phi, the case name, the layout of the bodies over the ranks, the blob mobility
    backend, the loads and the mobility problem.  Layout, backend and problem are made at first
    use (so a command orders its output as it likes: the -rmb_ewald_tune table is printed when
    the backend is made); destroy() frees them.

    Parameters
    ----------
    comm : mpi4py communicator
        The ranks the bodies are laid out on.
    config : pyrmb.options.Config
    conf : pyrmb.bodies.configuration.Configuration
        Shapes, species (M,), and the state q (M, 3), theta (M, 4) of all bodies, or None for
        both when the caller updates the problem itself; extra per-body loads (M, 6) or None.
    L : float
        Box side of the configuration (units of R): the periodic box, or for a free-space run
        from the Monte Carlo the box the bodies were made in; 0: none.
    report : str, optional
        Where the configuration came from (initial.initial_configuration).
    ewald_options : bool, optional
        Whether -rmb_ewald_tune and -rmb_ewald_view act on the periodic backend (they need the
        state q, theta); off for the experiments that build their own backends (tune, bench).
    prefix : str, optional
        Options prefix of `problem` (default ``mob_``, the user's -mob_* options).

    Attributes
    ----------
    shapes : list of pyrmb.bodies.shapes.Shape
    species : ndarray of int, (M,)
    counts : ndarray of int, (S,)
        Bodies per species.
    n_bodies : int
    L : float
        Box side of the configuration (see above).
    box : float
        Box side of the mobility: L for -rmb_mobility periodic, 0 for free space.
    phi : float
        Volume fraction sum_s N_s V_s / L^3 (0 when L = 0).
    case : str
        ``shapes L mobility``: what a restart must match (:func:`case_name`).
    """

    def __init__(self, comm, config, conf, L, report="", ewald_options=True, prefix=None):
        self.comm, self.config, self.conf, self.report = comm, config, conf, report
        self.ewald_options, self.prefix = ewald_options, prefix
        self.shapes = list(conf.shapes)
        self.species = np.asarray(conf.species, dtype=int)
        self.counts = np.bincount(self.species, minlength=len(self.shapes))
        self.n_bodies = len(self.species)
        self.L = float(L)
        self.box = self.L if config.mobility == "periodic" else 0.0
        self.phi = volume_fraction(self.shapes, self.species, self.L)
        self.case = case_name(self.shapes, self.counts, self.L, config.mobility)
        self._layout = self._backend = self._problem = None

    @classmethod
    def from_config(cls, comm, config, conf=None, L=None, **kw):
        """The System of the options.

        Parameters
        ----------
        comm : mpi4py communicator
        config : pyrmb.options.Config
        conf : pyrmb.bodies.configuration.Configuration, optional
            Default: the run's initial configuration (initial.initial_configuration: -rmb_config,
            or the Monte Carlo of -rmb_shapes at -rmb_phi or -rmb_L), with its L and report.
        L : float, optional
            Box side; default (with `conf` given) :func:`box_side` of the options and the L
            recorded in `conf`.
        **kw
            ``report``, ``ewald_options``, ``prefix`` of :class:`System`.

        Returns
        -------
        System
        """
        if conf is None:
            conf, L, kw["report"] = initial_configuration(config)
        elif L is None:
            L = box_side(config, conf.shapes, np.bincount(conf.species, minlength=len(conf.shapes)), conf.L)
        return cls(comm, config, conf, L, **kw)

    def with_state(self, q, theta, species=None):
        """The same system (config, L, loads, report) at another state, e.g. a restart's.

        Parameters
        ----------
        q : ndarray, (M, 3)
            Centres of all bodies.
        theta : ndarray, (M, 4)
            Unit quaternions of all bodies.
        species : ndarray of int, (M,), optional
            Default: this system's.

        Returns
        -------
        System
            A new System, nothing built yet.
        """
        conf = dataclasses.replace(
            self.conf,
            q=np.asarray(q),
            theta=np.asarray(theta),
            species=self.species if species is None else np.asarray(species),
        )
        return System(self.comm, self.config, conf, self.L, self.report, self.ewald_options, self.prefix)

    # ------------------------------------------------------------------ the parts
    @property
    def layout(self):
        """pyrmb.bodies.layout.BodyLayout of the bodies over the ranks of comm."""
        if self._layout is None:
            self._layout = BodyLayout(self.comm, self.shapes, self.species)
        return self._layout

    @property
    def backend(self):
        """The blob mobility backend in the box of side `box`, made once.

        The blob mobility backend (BACKENDS[-rmb_mobility]) in the box of side `box`;
        -rmb_ewald_tune and -rmb_ewald_view act on it here (with ewald_options and a state).
        """
        if self._backend is None:
            lay, t0 = self.layout, time.time()
            if self.n_bodies > LARGE_BODIES:
                _log.log(
                    PROGRESS, f"# set-up: {self.config.mobility} mobility backend of {lay.n_blobs} blobs"
                )
            backend = make_backend(lay, self.config, self.box)
            if self.ewald_options and self.config.mobility == "periodic" and self.conf.q is not None:
                backend = tune_and_view(
                    lay, self.config, self.box, backend, lay.local(self.conf.q), lay.local(self.conf.theta)
                )
            self._backend = backend
            p = getattr(backend, "params", None)
            ewald = f" (Ewald grid {p.M}^3, r_c {p.r_c:.4g}, xi {p.xi:.4g})" if p is not None else ""
            self._stage_line(f"mobility backend ready{ewald}", t0)
        return self._backend

    def _stage_line(self, text, t0):
        """A set-up progress line (log.PROGRESS): for a large system, or a stage slower than SLOW_STAGE_SECONDS."""
        if self.n_bodies > LARGE_BODIES or time.time() - t0 > SLOW_STAGE_SECONDS:
            _log.log(PROGRESS, f"# set-up: {text} in {time.time() - t0:.1f} s")

    @property
    def problem(self):
        """The mobility problem (saddle.MobilityProblem) under `prefix` (default -mob_)."""
        if self._problem is None:
            backend, t0 = self.backend, time.time()
            self._problem = MobilityProblem(
                self.layout, backend, prefix=self.prefix, pc_reuse_tol=self.config.reuse_pc_tol
            )
            self._stage_line("mobility problem ready", t0)
            if self.n_bodies > LARGE_BODIES and _log.isEnabledFor(PROGRESS):
                self._problem.ksp.setMonitor(_FirstSolveLines())
        return self._problem

    def new_problem(self, prefix=None, petsc_options=None, preset=None, pc_reuse_tol=None):
        """Another mobility problem on the same layout and backend.

        Another mobility problem on the same layout and backend; the caller destroys it
        (before destroy() frees the backend).

        Parameters
        ----------
        prefix, petsc_options, preset
            As saddle.MobilityProblem: its own options prefix, solver options, a preset.
        pc_reuse_tol : float, optional
            Default -rmb_reuse_pc_tol.

        Returns
        -------
        saddle.MobilityProblem
        """
        tol = self.config.reuse_pc_tol if pc_reuse_tol is None else pc_reuse_tol
        return MobilityProblem(
            self.layout,
            self.backend,
            prefix=prefix,
            pc_reuse_tol=tol,
            petsc_options=petsc_options,
            preset=preset,
        )

    @property
    def loads(self):
        """Force and torque per body, (M, 6), all bodies.

        Force and torque per body, (M, 6), all bodies: external_loads of the options plus
        the configuration's extra loads.
        """
        return external_loads(self.config, self.n_bodies, self.conf.loads, self.shapes, self.species)

    def local(self, values):
        """The rows of this rank's bodies: (M, ...) of all bodies -> (m, ...)."""
        return self.layout.local(values)

    def update(self, problem=None):
        """Update a problem to the system's state (collective).

        Parameters
        ----------
        problem : saddle.MobilityProblem, optional
            Default: `problem`.

        Returns
        -------
        saddle.MobilityProblem
            The problem updated.
        """
        problem = self.problem if problem is None else problem
        problem.update(self.local(self.conf.q), self.local(self.conf.theta))
        return problem

    def solve(self, problem=None, zero_guess=False):
        """Body velocities under `loads` (collective).

        Body velocities under `loads`, at the state the problem was last updated to
        (collective).

        Parameters
        ----------
        problem : saddle.MobilityProblem, optional
            Default: `problem`.
        zero_guess : bool, optional
            Start from zero instead of the last solution.

        Returns
        -------
        ndarray, (M, 6)
            (u, omega) of all bodies, on every rank.

        Raises
        ------
        saddle.SolverError
            The KSP did not converge.
        """
        problem = self.problem if problem is None else problem
        return self.layout.allgather_bodies(problem.solve(self.local(self.loads), zero_guess=zero_guess))

    def reference_speeds(self):
        """U0 and U_St of every species under the run's own force, in the mobility's box.

        Returns
        -------
        list of (float, float)
            :func:`reference_speeds` of the shapes in the box of side `box`.
        """
        return reference_speeds(self.config, self.shapes, self.box)

    def destroy(self):
        """Free the problem and the backend (collective)."""
        if self._problem is not None:
            self._problem.destroy()
        if self._backend is not None and hasattr(self._backend, "destroy"):
            self._backend.destroy()
        self._problem = self._backend = None


class _FirstSolveLines:
    """KSP monitor: the set-up progress lines of a problem's first solve (log.PROGRESS).

    At the first solve's start (the first configuration, with its real-space pair list, is
    then built), a line every SLOW_STAGE_SECONDS of its iterations, and one when the next solve
    starts; then silent.
    """

    def __init__(self):
        self.ready = self.started = self.line_at = time.time()
        self.solves = self.iterations = 0

    def __call__(self, ksp, its, rnorm):
        if self.solves > 1:
            return
        now = time.time()
        if its == 0:
            self.solves += 1
            if self.solves == 2:
                _log.log(
                    PROGRESS,
                    f"# set-up: first solve done: {self.iterations} iterations in {now - self.started:.1f} s",
                )
                return
            self.started = self.line_at = now
            _log.log(
                PROGRESS,
                f"# set-up: first solve started {now - self.ready:.1f} s after the problem was ready "
                "(the first configuration and its real-space pair list built)",
            )
        self.iterations = its
        if now - self.line_at >= SLOW_STAGE_SECONDS:
            self.line_at = now
            _log.log(
                PROGRESS,
                f"# set-up: first solve: iteration {its}, residual {rnorm:.3g} ({now - self.started:.0f} s)",
            )


def make_problem(comm, config, shapes, species, L, prefix="mob_", q=None, theta=None):
    """The one-call form of :class:`System`: its mobility problem, owning its backend.

    Parameters
    ----------
    comm : mpi4py communicator
    config : pyrmb.options.Config
    shapes : list of pyrmb.bodies.shapes.Shape
    species : ndarray of int, (M,)
    L : float
        Box side of the mobility (0: free space).
    prefix : str, optional
        Options prefix of the KSP.
    q, theta : ndarray, (M, 3) and (M, 4), optional
        State of all bodies: with it, -rmb_ewald_tune and -rmb_ewald_view act on the backend.
        The problem is not updated to it (the caller does).

    Returns
    -------
    saddle.MobilityProblem
        problem.destroy() also frees the backend.
    """
    system = System(comm, config, Configuration(shapes, np.asarray(species), q, theta), L, prefix=prefix)
    problem = system.problem
    problem.owns_backend = True
    return problem


def isolated_velocity(config, shape, L, force=(0.0, 0.0, -1.0)):
    """(U, info) of one body of `shape` alone, under `force`, with the config's backend and box.

    Solved on MPI.COMM_SELF by every rank (one body cannot be split over ranks).
    """
    from mpi4py import MPI

    alone = Configuration([shape], np.array([0]), np.full((1, 3), 0.5 * L), np.array([[1.0, 0, 0, 0]]))
    system = System(MPI.COMM_SELF, config, alone, L, ewald_options=False)
    problem = system.update()
    F = np.zeros((1, 6))
    F[0, :3] = force
    U = problem.solve(F)[0]
    info = dict(problem.last)
    system.destroy()
    return U, info


def reference_speeds(config, shapes, L):
    """The reference speeds (U0, U_St) per species.

    [(U0, U_St)] per species for the run's own external force F (body_force: -rmb_force, per
    body or per blob).

    U0 is the speed along F of one body of the species alone in the run's box (its own backend:
    periodic or unbounded), U_St = F.N_tt.F/|F| that of the same body in unbounded fluid (N_tt
    the free-space body mobility, body frame).  Both are linear in F, so t_s = R/U0 (R = 1)
    scales as 1/|F|.  A zero force has no reference speed: UserError.
    """
    F = np.asarray(config.force, dtype=float)
    if float(np.linalg.norm(F)) == 0.0:
        raise UserError(
            f"-rmb_force {','.join(f'{x:g}' for x in F)}: the reference speed U0 and "
            "the time unit t_s = R/U0 are defined by the external force, which must "
            "not be zero"
        )
    refs = []
    for s in shapes:
        F = body_force(config, s)
        e = F / float(np.linalg.norm(F))
        U = isolated_velocity(config, s, L, force=F)[0]
        refs.append((float(U[:3] @ e), float(F @ s.body_mobility[:3, :3] @ e)))
    return refs
