"""Sedimentation dynamics: the PETSc TS right-hand side and post-step.

Sedimentation dynamics: the PETSc TS right-hand side and post-step
(docs/numerics.md#time-stepping).

State Y, 7 per local body: (q, theta).  RHS: forces (gravity + steric) -> mobility solve ->
dq/dt = u, dtheta/dt = 1/2 (0, omega) (x) theta.  Post-step: renormalise quaternions, wrap centres.

What a run's Simulation and observers need from the solver is exposed here, so that they never
touch the mobility problem: the velocities at a state between steps (``state_velocities``,
called by the Simulation once per state that a due observer needs them at: the frame's
velocities, whose solve the next right-hand side at that state reuses), the warm-start vector
of the next solve (``warm_start`` / ``set_warm_start``: the checkpoint's guess), the solutions
it is extrapolated from (``solutions`` / ``set_solutions``, docs/numerics.md#initial-guess) and
counters of the solves (``n_solves``, ``iterations``, ``products``, ``seconds``).
"""

import time

import numpy as np
from petsc4py import PETSc

from pyrmb.bodies import quaternion as quat
from pyrmb.solve.guess import GUESS_ORDER, SolutionHistory
from pyrmb.dynamics.steric import body_forces_torques, steric_forces

__all__ = ["Sedimentation", "pack_state", "unpack_state"]

#: Parts of a right-hand side timed in ``Sedimentation.seconds`` (in this order).
TIMED_PARTS = ("update", "forces", "solve")


def pack_state(q, theta):
    """TS state of the local bodies.

    Parameters
    ----------
    q : array, shape (m, 3)
        Centres.
    theta : array, shape (m, 4)
        Unit quaternions.

    Returns
    -------
    array, shape (7 m,)
        (q, theta) per body, body after body.
    """
    return np.concatenate([q, theta], axis=1).ravel()


def unpack_state(y):
    """(q (m, 3), theta (m, 4)) views of a TS state y (7 m,)."""
    y = np.asarray(y).reshape(-1, 7)
    return y[:, :3], y[:, 3:]


class Sedimentation:
    """Owns the mobility problem and the loads; provides the TS callbacks.

    Parameters
    ----------
    problem : MobilityProblem
        The saddle-point solver of the bodies (its layout is this object's layout).
    loads : array, shape (m, 6)
        External force and torque on the local bodies.
    L : float
        Box side (0: unbounded fluid, no wrapping).
    psi0, b_over_a : float
        Steric strength and range (docs/numerics.md); psi0 = 0 switches it off.
    guess_order : int
        K of the initial guess (``guess.SolutionHistory``): each solve of a right-hand side
        starts from the solutions of the last K + 1 solve times extrapolated to its time
        (-rmb_guess_order; 0: from the last solution).

    Attributes
    ----------
    n_solves, iterations, products : int
        Mobility solves so far, their GMRES iterations and mobility products.
    seconds : array, shape (3,)
        Wall seconds of this rank in the configuration updates, the forces and the solves
        (``TIMED_PARTS``).
    last_velocities : array, shape (m, 6) or None
        (u, omega) of the local bodies from the last solve.
    last_solve : dict
        ``iterations``, ``residual``, ``reason``, ``products`` of the last solve.
    """

    def __init__(self, problem, loads, L, psi0, b_over_a, guess_order=GUESS_ORDER):
        self.problem = problem
        self.layout = problem.layout
        self.comm = problem.comm
        self.loads = np.asarray(loads, dtype=float)
        self.L = float(L)
        self.psi0 = float(psi0)
        self.b_over_a = float(b_over_a)
        self.n_solves = 0
        self.iterations = 0
        self.products = 0
        self.seconds = np.zeros(len(TIMED_PARTS))
        self.last_velocities = None
        self.last_solve = {}
        self._reuse = None  # (t, y, ydot, guess, solutions) of state_velocities, for the next RHS
        self.history = SolutionHistory(guess_order)
        self.event_steric = PETSc.Log.Event("rmb_steric_forces")
        self.global_blob_body = np.repeat(
            np.arange(self.layout.n_bodies), np.diff(self.layout.body_blob_offsets)
        )
        self.all_radius = self.layout.allgather_blobs(self.layout.blob_radius)
        i0, i1 = self.layout.blob_range
        self.own_blobs = np.zeros(self.layout.n_blobs, dtype=bool)  # steric forces of this rank's blobs
        self.own_blobs[i0:i1] = True

    def forces(self, q):
        """External plus steric force/torque on the local bodies (m,6); blobs from problem.r."""
        F = self.loads.copy()
        if self.psi0 > 0 and self.layout.n_bodies > 1:
            self.event_steric.begin()
            lay = self.layout
            r_all = lay.allgather_blobs(self.problem.r)
            f_all = steric_forces(
                r_all,
                self.global_blob_body,
                self.all_radius,
                self.L if self.L > 0 else None,
                self.psi0,
                self.b_over_a,
                own=self.own_blobs,
            )
            i0, i1 = lay.blob_range
            Fs, Ts = body_forces_torques(
                f_all[i0:i1], self.problem.r, lay.blob_body, q, lay.n_local_bodies, None
            )
            F[:, :3] += Fs
            F[:, 3:] += Ts
            self.event_steric.end()
        return F

    def velocities(self, y, t=None):
        """Velocities at a state: one configuration update, forces and a warm-started solve.

        Parameters
        ----------
        y : array, shape (7 m,)
            State of the local bodies (pack_state).
        t : float or None
            Time of the state (simulation units): the solve starts from the earlier solutions
            extrapolated to t and is kept for the next ones (``history``).  None: from the
            last solution, and not kept.

        Returns
        -------
        U : array, shape (m, 6)
            (u, omega) of the local bodies.
        ydot : array, shape (7 m,)
            dy/dt: (u, 1/2 (0, omega) (x) theta) per body.
        """
        q, theta = unpack_state(y)
        t0 = time.perf_counter()
        self.problem.update(q, theta)
        t1 = time.perf_counter()
        F = self.forces(q)
        t2 = time.perf_counter()
        if t is not None:
            start = self.history.guess(t)
            if start is not None:
                self._write_guess(*start)
        U = self.problem.solve(F)
        if t is not None:
            self.history.record(t, *self.problem.split(self.problem.x, readonly=True))
        t3 = time.perf_counter()
        self.seconds += (t1 - t0, t2 - t1, t3 - t2)
        self.last_solve = dict(self.problem.last)
        self.n_solves += 1
        self.iterations += self.last_solve["iterations"]
        self.products += self.last_solve["products"]
        self.last_velocities = U
        omega = np.concatenate([np.zeros((len(U), 1)), U[:, 3:]], axis=1)
        ydot = np.concatenate([U[:, :3], 0.5 * quat.product(omega, theta)], axis=1)
        return U, ydot.ravel()

    def state_velocities(self, t, y):
        """Velocities at the TS state between steps (a frame's), without costing a solve.

        The solve is the one the next right-hand side would do: that right-hand side, if it is
        evaluated at exactly (t, y) (the first stage of an explicit Runge-Kutta step is),
        reuses it, and ``warm_start`` keeps the guess this solve started from.  So a run gives
        the same numbers with and without these calls (docs/numerics.md#time-stepping).

        Parameters
        ----------
        t : float
            Time of the state (simulation units).
        y : array, shape (7 m,)
            State of the local bodies.

        Returns
        -------
        U : array, shape (m, 6)
            (u, omega) of the local bodies at (t, y).
        info : dict
            ``iterations``, ``residual``, ``reason``, ``products`` of its solve.
        """
        guess, solutions = self.warm_start(), self.solutions()
        y = np.array(y, dtype=float)
        U, ydot = self.velocities(y, t)
        self._reuse = (t, y, ydot, guess, solutions)
        return U, dict(self.last_solve)

    def warm_start(self):
        """The initial guess of the next solve (what a checkpoint keeps).

        Returns
        -------
        lam : array, shape (n, 3)
            Blob force densities of the local blobs.
        U : array, shape (m, 6)
            Velocities of the local bodies.
        """
        if self._reuse is not None:
            lam, U = self._reuse[3]
            return lam.copy(), U.copy()
        lam, U = self.problem.split(self.problem.x, readonly=True)
        return lam.copy(), U.copy()

    def set_warm_start(self, lam, U):
        """Start the next solve from (lam (n, 3), U (m, 6)) of the local blobs and bodies."""
        self._write_guess(lam, U)
        self._reuse = None

    def _write_guess(self, lam, U):
        x_lam, x_U = self.problem.split(self.problem.x)
        x_lam[:] = np.asarray(lam).reshape(-1, 3)
        x_U[:] = np.asarray(U).reshape(-1, 6)

    def solutions(self):
        """The solutions the next solve's guess is extrapolated from (what a checkpoint keeps).

        Returns
        -------
        list of (float, array (n, 3), array (m, 6))
            (t_k, lambda_k, U_k) of the local blobs and bodies, oldest first
            (``guess.SolutionHistory.entries``); before the solve of ``state_velocities`` if
            the next right-hand side will reuse it.
        """
        if self._reuse is not None:
            return list(self._reuse[4])
        return self.history.snapshot()

    def set_solutions(self, entries):
        """Extrapolate the next guesses from entries (t, lam (n, 3), U (m, 6)), oldest first."""
        self.history.restore(entries)
        self._reuse = None

    # --------------------------------------------------------------- TS callbacks
    def rhs(self, ts, t, Y, F):
        """TS right-hand side: F = dY/dt at (t, Y)."""
        y = Y.getArray(readonly=True)
        reuse, self._reuse = self._reuse, None
        if reuse is not None and reuse[0] == t and np.array_equal(reuse[1], y):
            ydot = reuse[2]
        else:
            _, ydot = self.velocities(y, t)
        F.getArray()[:] = ydot

    def post_step(self, ts):
        """TS post-step: unit quaternions again, centres wrapped into [0, L)^3."""
        Y = ts.getSolution()
        y = Y.getArray().reshape(-1, 7)
        y[:, 3:] = quat.normalise(y[:, 3:])
        if self.L > 0:
            y[:, :3] = np.mod(y[:, :3], self.L)
