"""Sedimentation dynamics: the PETSc TS right-hand side and post-step
(docs/numerics.md#time-stepping).

State Y, 7 per local body: (q, theta).  RHS: forces (gravity + steric) -> mobility solve ->
dq/dt = u, dtheta/dt = 1/2 (0, omega) (x) theta.  Post-step: renormalise quaternions, wrap centres.
"""
import numpy as np
from petsc4py import PETSc

from . import quaternion as quat
from .steric import body_forces_torques, steric_forces

__all__ = ["Sedimentation", "pack_state", "unpack_state"]


def pack_state(q, theta):
    return np.concatenate([q, theta], axis=1).ravel()


def unpack_state(y):
    y = np.asarray(y).reshape(-1, 7)
    return y[:, :3], y[:, 3:]


class Sedimentation:
    """Owns the mobility problem and the loads; provides the TS callbacks.

    problem: MobilityProblem; loads: (m,6) external force/torque on the local bodies;
    L: box side (0 = free space); psi0, b_over_a: steric parameters (psi0 = 0 switches it off).
    n_solves, iterations: mobility solves so far and their GMRES iterations;
    on_rhs: optional hook(t, y, U) called after every RHS evaluation (the run's frame writer).
    """

    def __init__(self, problem, loads, L, psi0, b_over_a):
        self.problem = problem
        self.layout = problem.layout
        self.loads = np.asarray(loads, dtype=float)
        self.L = float(L)
        self.psi0 = float(psi0)
        self.b_over_a = float(b_over_a)
        self.n_solves = 0
        self.iterations = 0
        self.on_rhs = None     # hook(t, y, U) called after every RHS evaluation
        self.event_steric = PETSc.Log.Event("rmb_steric_forces")
        self.global_blob_body = np.repeat(np.arange(self.layout.n_bodies),
                                          np.diff(self.layout.body_blob_offsets))
        self.all_radius = self.layout.allgather_blobs(self.layout.blob_radius)

    def forces(self, q):
        """External plus steric force/torque on the local bodies (m,6); blobs from problem.r."""
        F = self.loads.copy()
        if self.psi0 > 0 and self.layout.n_bodies > 1:
            self.event_steric.begin()
            lay = self.layout
            r_all = lay.allgather_blobs(self.problem.r)
            f_all = steric_forces(r_all, self.global_blob_body, self.all_radius,
                                  self.L if self.L > 0 else None, self.psi0, self.b_over_a)
            i0, i1 = lay.blob_range
            Fs, Ts = body_forces_torques(f_all[i0:i1], self.problem.r, lay.blob_body, q,
                                         lay.n_local_bodies, None)
            F[:, :3] += Fs
            F[:, 3:] += Ts
            self.event_steric.end()
        return F

    def velocities(self, y):
        """(U (m,6), ydot) at the state y (7m,)."""
        q, theta = unpack_state(y)
        self.problem.update(q, theta)
        U = self.problem.solve(self.forces(q))
        self.n_solves += 1
        self.iterations += self.problem.last["iterations"]
        omega = np.concatenate([np.zeros((len(U), 1)), U[:, 3:]], axis=1)
        ydot = np.concatenate([U[:, :3], 0.5 * quat.product(omega, theta)], axis=1)
        return U, ydot.ravel()

    # --------------------------------------------------------------- TS callbacks
    def rhs(self, ts, t, Y, F):
        y = Y.getArray(readonly=True)
        U, ydot = self.velocities(y)
        F.getArray()[:] = ydot
        if self.on_rhs is not None:
            self.on_rhs(t, y, U)

    def post_step(self, ts):
        Y = ts.getSolution()
        y = Y.getArray().reshape(-1, 7)
        y[:, 3:] = quat.normalise(y[:, 3:])
        if self.L > 0:
            y[:, :3] = np.mod(y[:, :3], self.L)
