"""The mobility problem of rigid multiblobs.

The mobility problem of rigid multiblobs (paper, eq. linear_system;
docs/numerics.md#the-saddle-system):

    [ M   -K ] [lambda]   [ 0 ]
    [-K^T  0 ] [  U   ] = [-F ]

M: blob mobility (shell Mat around a backend), K: rigid kinematics (AIJ), solved by KSP FGMRES,
preconditioned by default with the body-block PC.  PETSc objects are created once per layout;
update() refreshes their values.

Solver options, as dolfinx's ``LinearProblem`` takes them: every problem reads the PETSc options
under the prefix its owner gives it (default ``mob_``: the user's ``-mob_*`` options, the run's
mobility solver; tune, bench and the studies give their own, ``tune3_``).  The defaults (FGMRES,
restart, tolerances, the body-block PC, the fieldsplit sub-solvers) are set on the PETSc objects
in code and ``setFromOptions`` comes last.  A preset (a ``solvers/*.opts`` name or path) and a dict
``petsc_options`` are options given in code: they are in the options database under the prefix
only while the KSP and its PCs read them, and the user's own options under the prefix win
(:mod:`pyrmb.solve.given_options`; docs/architecture.md#options).  The database after a problem
is built holds what the user gave, nothing more.

Preconditioner reuse (``pc_reuse_tol``, option -rmb_reuse_pc_tol): the body-block factors,
blockdiag(M)^-1 and Sp depend on a body only through its rotation (they are translation
invariant), so the preconditioners use their own rotations ``R_pc``.  A body's R_pc is refreshed
when it has turned by more than pc_reuse_tol radians since its last refresh; 0 (the default)
refreshes at every update, so the preconditioner is then exactly the one of the configuration.
"""

import numpy as np
from petsc4py import PETSc

from pyrmb.solve import preconditioners
from pyrmb.bodies.kinematics import KinematicsCSR
from pyrmb.solve.given_options import given_options
from pyrmb.solve.presets import MOBILITY_PREFIX, preset_options, resolve
from pyrmb.bodies.quaternion import rotation_matrix

__all__ = ["MobilityProblem", "SolverError"]

#: Defaults of the mobility KSP (overridden by -mob_* options).
DEFAULT_RTOL = 1e-6
DEFAULT_RESTART = 60
DEFAULT_MAX_IT = 1000
#: Default rotation (radians) a body may turn before its preconditioner block is refreshed.
DEFAULT_PC_REUSE_TOL = 0.0
#: Options prefix of a problem given no solver options: the user's -mob_* options.
DEFAULT_PREFIX = MOBILITY_PREFIX
#: Sub-solver defaults of -mob_pc_type fieldsplit, set on the objects before their
#: setFromOptions (docs/numerics.md#fieldsplit): the Schur type, and for split 0 (lambda,
#: the block M) ``preonly`` + blockdiag(M)^-1, for split 1 (U, the Schur complement) ``preonly``
#: + ``pbjacobi`` on the explicit Sp: the exact block inverses the Schur preconditioner is meant
#: to use (PETSc's own GMRES + ILU would fail on the shell M).
FIELDSPLIT_SUB_KSP = "preonly"
FIELDSPLIT_1_PC = "pbjacobi"


class SolverError(RuntimeError):
    """The mobility solve did not converge (reason, iterations and residual in the message)."""


class BlobMobilityMat:
    """MATPYTHON context: y = M x on the locally owned blobs through a backend."""

    def __init__(self, problem, backend):
        self.problem = problem
        self.backend = backend
        self.event = PETSc.Log.Event("rmb_mobility_product")
        self.n_products = 0

    def mult(self, mat, x, y):
        self.event.begin()
        y.getArray()[:] = self.backend.apply(x.getArray(readonly=True).reshape(-1, 3)).ravel()
        self.n_products += 1
        self.event.end()


class MobilityProblem:
    """Saddle-point mobility solver for bodies laid out by a BodyLayout.

    update(q, theta): new configuration of the local bodies (q (m,3), theta (m,4)).
    solve(F) -> U: F (m,6) force/torque per local body -> U (m,6) (u, omega) per local body.

    Parameters
    ----------
    layout : pyrmb.bodies.layout.BodyLayout
        Which bodies and blobs this rank owns.
    backend : object
        Blob mobility backend (``update``/``apply``, docs/architecture.md#backend-protocol).
    prefix : str, optional
        PETSc options prefix of the KSP, given by the problem's owner, unique among the problems
        that live side by side (``tune3_``).  Default (also for None) ``mob_``: the run's
        mobility solver, the user's ``-mob_*`` options.
    petsc_options : dict, optional
        Solver options {name without prefix: value} (``{"ksp_rtol": 1e-8, "pc_type": "none"}``;
        None or True: a flag), over those of `preset`.
    preset : str, optional
        A solver preset, by name in ``solvers/`` or by path; its ``-mob_*`` keys are read under
        `prefix`.  The preset's and `petsc_options`' entries are read by the KSP and PCs while
        they are built and are then removed from the options database; the user's options under
        `prefix` win over both.
    pc_reuse_tol : float, optional
        Rotation (radians) a body may turn before its preconditioner block is refreshed.
    owns_backend : bool, optional
        destroy() also destroys the backend.

    Raises
    ------
    pyrmb.errors.UserError
        The preset is not found or has a key outside ``-mob_``.
    petsc4py.PETSc.Error
        PETSc rejected an option when the KSP was set up.

    Attributes
    ----------
    prefix : str
    solver_options : dict
        ``{name without prefix: value}`` of the options under `prefix` when the KSP and its PCs
        read them (the user's and the given ones).
    unused_options : list of (str, str) or None
        ``(name, value)`` of the given options (preset, petsc_options) that nothing read (None:
        PETSc could not be asked).  Options PETSc reads only during a solve (``ksp_view``,
        ``ksp_converged_reason``) are among them: give those under the prefix yourself.
    """

    def __init__(
        self,
        layout,
        backend,
        prefix=None,
        pc_reuse_tol=DEFAULT_PC_REUSE_TOL,
        owns_backend=False,
        petsc_options=None,
        preset=None,
    ):
        self.layout = layout
        self.prefix = DEFAULT_PREFIX if prefix is None else prefix
        given = dict(preset_options(resolve(preset))) if preset is not None else {}
        given.update(petsc_options or {})
        self.pc_reuse_tol = float(pc_reuse_tol)
        self.owns_backend = owns_backend  # destroy() then also destroys the backend
        self.backend = backend
        comm = PETSc.COMM_WORLD if layout.comm.size == PETSc.COMM_WORLD.size else PETSc.Comm(layout.comm)
        self.comm = comm
        n, N = 3 * layout.n_local_blobs, 3 * layout.n_blobs
        m, Mg = 6 * layout.n_local_bodies, 6 * layout.n_bodies
        self.csr = KinematicsCSR(layout)
        self.mat_ctx = BlobMobilityMat(self, backend)
        self.M = PETSc.Mat().createPython(((n, N), (n, N)), self.mat_ctx, comm=comm)
        self.M.setUp()
        zK, zKT = np.zeros(len(self.csr.K_indices)), np.zeros(len(self.csr.KT_indices))
        self.negK = PETSc.Mat().createAIJ(
            ((n, N), (m, Mg)), csr=(self.csr.K_indptr, self.csr.K_indices, zK), comm=comm
        )
        self.negKT = PETSc.Mat().createAIJ(
            ((m, Mg), (n, N)), csr=(self.csr.KT_indptr, self.csr.KT_indices, zKT), comm=comm
        )
        b0 = layout.body_range[0]
        rows = np.arange(layout.n_local_bodies)
        self.sp_indptr = np.arange(0, 36 * layout.n_local_bodies + 1, 6, dtype=PETSc.IntType)
        self.sp_indices = (
            (6 * (b0 + np.repeat(rows, 6))[:, None] + np.arange(6)).ravel().astype(PETSc.IntType)
        )
        zero_ip = np.arange(m + 1, dtype=PETSc.IntType)
        zero_ix = (6 * b0 + np.arange(m)).astype(PETSc.IntType)
        self.Z = PETSc.Mat().createAIJ(((m, Mg), (m, Mg)), csr=(zero_ip, zero_ix, np.zeros(m)), comm=comm)
        self.Sp = PETSc.Mat().createAIJ(
            ((m, Mg), (m, Mg)),
            bsize=6,
            csr=(self.sp_indptr, self.sp_indices, np.zeros(len(self.sp_indices))),
            comm=comm,
        )
        self.nest = PETSc.Mat().createNest([[self.M, self.negK], [self.negKT, self.Z]], comm=comm)
        self.x = PETSc.Vec().createNest([self.M.createVecRight(), self.Z.createVecRight()], comm=comm)
        self.b = self.x.duplicate()
        with given_options(self.prefix, given) as read:
            self.ksp = self._create_ksp(self.prefix)
        self.solver_options, self.unused_options = read.read, read.unused
        self.R = None
        self.R_pc = None  # rotations used by the preconditioners (see pc_reuse_tol)
        self.theta_pc = None
        self.pc_refreshed = 0  # local bodies whose R_pc the last update refreshed
        self.event_update = PETSc.Log.Event("rmb_configuration_update")
        self.event_pc = PETSc.Log.Event("rmb_preconditioner")
        self.last = {}

    # ----------------------------------------------------------------- KSP set-up
    def _create_ksp(self, prefix):
        ksp = PETSc.KSP().create(comm=self.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(self.nest)
        ksp.setType("fgmres")
        ksp.setGMRESRestart(DEFAULT_RESTART)
        ksp.setTolerances(rtol=DEFAULT_RTOL, max_it=DEFAULT_MAX_IT)
        ksp.setInitialGuessNonzero(True)
        pc = ksp.getPC()
        pc.setType("python")
        pc.setPythonContext(preconditioners.BodyBlockPC())
        ksp.setFromOptions()
        if pc.getType() == "fieldsplit":
            self._configure_fieldsplit(pc, prefix)
        return ksp

    def _configure_fieldsplit(self, pc, prefix):
        """Set the fieldsplit defaults on the PC, then read the options.

        Splits (lambda, U), Schur type and sub-solver defaults on the objects, then each
        object's setFromOptions: the user's -PREFIXpc_fieldsplit_* and -PREFIXfieldsplit_[01]_*
        options override them.
        """
        is_lambda, is_U = self.nest.getNestISs()[0]
        pc.setFieldSplitIS(("0", is_lambda), ("1", is_U))
        pc.setFieldSplitType(PETSc.PC.CompositeType.SCHUR)
        pc.setFromOptions()
        if PETSc.Options(prefix).getString("pc_fieldsplit_type", "schur") == "schur":
            pc.setFieldSplitSchurPreType(PETSc.PC.SchurPreType.USER, self.Sp)
        pc.setUp()  # makes the sub-KSPs
        block, schur = pc.getFieldSplitSubKSP()
        for sub in (block, schur):
            sub.setType(FIELDSPLIT_SUB_KSP)
        block.getPC().setType("python")
        block.getPC().setPythonContext(preconditioners.BlockDiagonalMobilityPC())
        schur.getPC().setType(FIELDSPLIT_1_PC)
        for sub in (block, schur):
            sub.setFromOptions()

    # ----------------------------------------------------------------- configuration
    def update(self, q, theta):
        """New configuration of the local bodies: q (m,3) centres, theta (m,4) unit quaternions."""
        self.event_update.begin()
        lay = self.layout
        self.q = np.asarray(q, dtype=float).reshape(-1, 3)
        theta = np.asarray(theta, dtype=float).reshape(-1, 4)
        self.R = rotation_matrix(theta)
        self._refresh_pc_rotations(theta)
        d = lay.blob_offsets(self.R)
        self.r = self.q[lay.blob_body] + d
        self.backend.update(self.r, lay.blob_radius)
        vK, vKT = self.csr.values(d)
        self.negK.setValuesCSR(self.csr.K_indptr, self.csr.K_indices, vK)
        self.negK.assemble()
        self.negKT.setValuesCSR(self.csr.KT_indptr, self.csr.KT_indices, vKT)
        self.negKT.assemble()
        self.Sp.setValuesCSR(self.sp_indptr, self.sp_indices, self._schur_blocks().ravel())
        self.Sp.assemble()
        self.M.assemble()
        self.nest.assemble()
        self.ksp.setOperators(self.nest)
        self.event_update.end()

    def _refresh_pc_rotations(self, theta):
        """R_pc := R for the bodies turned by more than pc_reuse_tol since their last refresh."""
        if self.R_pc is None or self.pc_reuse_tol <= 0.0:
            self.R_pc, self.theta_pc = self.R, theta.copy()
            self.pc_refreshed = len(theta)
            return
        s = np.where(np.einsum("ni,ni->n", theta, self.theta_pc) < 0.0, -1.0, 1.0)[:, None]
        angle = 4.0 * np.arctan2(
            np.linalg.norm(theta - s * self.theta_pc, axis=1),
            np.linalg.norm(theta + s * self.theta_pc, axis=1),
        )
        stale = angle > self.pc_reuse_tol
        self.R_pc = self.R_pc.copy()
        self.R_pc[stale] = self.R[stale]
        self.theta_pc[stale] = theta[stale]
        self.pc_refreshed = int(np.count_nonzero(stale))

    def _rotations6(self, bodies):
        Q = np.zeros((len(bodies), 6, 6))
        Q[:, :3, :3] = self.R_pc[bodies]
        Q[:, 3:, 3:] = self.R_pc[bodies]
        return Q

    def _schur_blocks(self):
        """Sp_p = -K_p^T M_p^-1 K_p = -Q_p N_ref^-1 Q_p^T (m, 6, 6)."""
        out = np.zeros((self.layout.n_local_bodies, 6, 6))
        for shape, bodies, _ in self.layout.groups:
            Q = self._rotations6(bodies)
            out[bodies] = -np.einsum("bij,jk,blk->bil", Q, shape.factors["Ninv"], Q)
        return out

    def split(self, vec, readonly=False):
        """(blob part (n,3), body part (m,6)) local arrays of a saddle-system Vec (nest or not)."""
        if vec.getType() == "nest":
            a, b = vec.getNestSubVecs()
            a, b = a.getArray(readonly=readonly), b.getArray(readonly=readonly)
        else:  # a monolithic Vec of the MATNEST layout: local blob rows, then local body rows
            arr = vec.getArray(readonly=readonly)
            n = 3 * self.layout.n_local_blobs
            a, b = arr[:n], arr[n:]
        return a.reshape(-1, 3), b.reshape(-1, 6)

    # ----------------------------------------------------------------- block inverses
    def body_block_inverse(self, s, g, lam_out, U_out):
        """Exact inverse of the per-body free-space saddle blocks (BodyBlockPC).

        s (n,3) and g (m,6): the blob and body parts of the vector the inverse is applied to;
        lam_out (n,3) and U_out (m,6) receive the result.
        """
        self.event_pc.begin()
        s = s.reshape(-1, 3)
        g = g.reshape(-1, 6)
        lam_out = lam_out.reshape(-1, 3)
        U_out = U_out.reshape(-1, 6)
        for shape, bodies, blob_index in self.layout.groups:
            f = shape.factors
            R = self.R_pc[bodies]  # (B,3,3); rows of 3-vectors v rotate to the body frame as v R
            B = len(bodies)
            sb = np.matmul(s[blob_index], R).reshape(B, -1)  # R^T s
            gb = np.matmul(g[bodies].reshape(B, 2, 3), R).reshape(B, 6)  # Q^T g
            lt = sb @ f["Minv"]  # M_ref^-1 s'
            Ub = -(gb + sb @ f["W"]) @ f["N"]  # -N (g' + K^T M^-1 s')
            lb = lt + Ub @ f["W"].T  # M^-1 (s' + K U')
            RT = R.transpose(0, 2, 1)  # back to the lab frame: v R^T
            lam_out[blob_index] = np.matmul(lb.reshape(B, -1, 3), RT)
            U_out[bodies] = np.matmul(Ub.reshape(B, 2, 3), RT).reshape(B, 6)
        self.event_pc.end()

    def mobility_block_inverse(self, s, lam_out):
        """lambda_p = R_p M_ref^-1 R_p^T s_p (BlockDiagonalMobilityPC)."""
        self.event_pc.begin()
        s = s.reshape(-1, 3)
        lam_out = lam_out.reshape(-1, 3)
        for shape, bodies, blob_index in self.layout.groups:
            R = self.R_pc[bodies]
            sb = np.matmul(s[blob_index], R).reshape(len(bodies), -1)
            lb = sb @ shape.factors["Minv"]
            lam_out[blob_index] = np.matmul(lb.reshape(len(bodies), -1, 3), R.transpose(0, 2, 1))
        self.event_pc.end()

    # ----------------------------------------------------------------- solve
    def solve(self, F, zero_guess=False):
        """Body velocities U (m,6) for force/torque F (m,6) on the local bodies."""
        lam_b, U_b = self.split(self.b)
        lam_b[:] = 0.0
        U_b[:] = -np.asarray(F, dtype=float).reshape(-1, 6)
        if zero_guess:
            self.x.set(0.0)
        products = self.mat_ctx.n_products
        self.ksp.solve(self.b, self.x)
        reason = self.ksp.getConvergedReason()
        its = self.ksp.getIterationNumber()
        res = self.ksp.getResidualNorm()
        self.last = {
            "iterations": its,
            "residual": res,
            "reason": reason,
            "products": self.mat_ctx.n_products - products,
        }
        if reason < 0:
            names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
            raise SolverError(
                f"mobility KSP diverged: reason {names.get(reason, reason)} after {its} "
                f"iterations, last residual norm {res:.3e} (see -mob_ksp_monitor; try "
                "-mob_ksp_max_it, -mob_ksp_gmres_restart or another solvers/*.opts preset)"
            )
        lam, U = self.split(self.x, readonly=True)
        self.lam = lam.copy()
        return U.copy()

    def destroy(self):
        for obj in (self.ksp, self.nest, self.M, self.negK, self.negKT, self.Z, self.Sp, self.x, self.b):
            obj.destroy()
        if self.owns_backend and hasattr(self.backend, "destroy"):
            self.backend.destroy()
