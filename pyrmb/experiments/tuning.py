"""Solver experiments on one configuration: several solver presets, one mobility problem each.

Every Case (a preset options file, extra mob_* options on top of it, the config of its mobility
backend) is loaded under its own options prefix and solves the same mobility problem: one untimed
warm-up solve, then `repeats` timed solves (0: a single solve, timed), each from a zero initial
guess.  A row records the KSP and PC types (read from the KSP after set-up), the iterations, the
true residual ||b - A x|| / ||b|| (with the MATNEST), the times, the velocities, and the error
max_p |U_p - U_ref,p| / max_p |U_ref,p| over the 6-vectors (u, omega R) against the reference
row (the smallest rtol; ties: the smallest Ewald tolerance).

The time-step experiment (step > 0) moves the bodies along their velocities for the time in which
the fastest moves `step` R (and turns by omega dt), then solves again from a zero guess and
warm-started from the previous solution, each with a fresh preconditioner and with the
preconditioner rotations of the previous configuration kept for bodies turned by at most
reuse_tol.  The options no PETSc object read are reported: those of each case that its solver
did not read while it was built (``MobilityProblem.unused_options``) and any the user gave under
the prefixes that stayed unused (``options_left``).

Library code: errors are plain exceptions carrying values (OptionsRejected); the command
pyrmb.cli.commands.tune reads the options and pyrmb.cli.commands.tune_report formats the rows.
"""

import dataclasses
import math
import time

import numpy as np
from petsc4py import PETSc

from pyrmb.bodies.quaternion import normalise, product
from pyrmb.solve.given_options import options_left
from pyrmb.solve.saddle import SolverError
from pyrmb.dynamics.system import System

__all__ = [
    "Case",
    "OptionsRejected",
    "tune_rows",
    "step_configuration",
    "true_residual",
    "pc_name",
]


@dataclasses.dataclass(frozen=True)
class Case:
    """One row of the tuning table.

    One row of the table: a preset file, extra mob_* options on top of it, the config of the
    backend (Ewald tolerance).
    """

    label: str
    path: str
    options: tuple = ()  # ((key without 'mob_', value), ...)
    config: object = None


class OptionsRejected(ValueError):
    """PETSc rejected the options of a case.

    PETSc rejected the options of `case` (a Case) when its solver was set up; `ierr` is
    PETSc's error code (PETSc prints its own message).
    """

    def __init__(self, case, ierr):
        super().__init__(f"PETSc rejected the options of {case.label} (PETSc error {ierr})")
        self.case = case
        self.ierr = ierr


# --------------------------------------------------------------------------- PETSc helpers
def true_residual(problem):
    """||b - A x|| / ||b|| of the last solve, with the saddle MATNEST."""
    r = problem.b.duplicate()
    problem.nest.mult(problem.x, r)
    r.aypx(-1.0, problem.b)
    out = r.norm() / problem.b.norm()
    r.destroy()
    return out


def pc_name(problem):
    """The name of a problem's PC for the table: its type, the Python class or the Schur factorization.

    The Schur factorization is the one the PC read (``solver_options``; PETSc's default full).
    """
    pc = problem.ksp.getPC()
    t = pc.getType()
    if t == "python":
        return f"python({type(pc.getPythonContext()).__name__})"
    if t == "fieldsplit":
        fact = problem.solver_options.get("pc_fieldsplit_schur_fact_type") or "full"
        return f"fieldsplit(schur {fact})"
    return t


def _make_problem(system, case, prefix, mob_options, reuse_tol=0.0):
    """The case's mobility problem on the system's backend.

    The case's problem on the system's backend: the preset, then the case's options, then
    the command line's -mob_* options, under `prefix`.
    """
    try:
        return system.new_problem(
            prefix=prefix,
            preset=case.path,
            petsc_options=dict(case.options + tuple(mob_options)),
            pc_reuse_tol=reuse_tol,
        )
    except PETSc.Error as exc:
        raise OptionsRejected(case, exc.ierr) from exc


def _timed_solve(comm, problem, F, zero_guess, x0=None):
    if x0 is not None:
        for dst, src in zip(problem.split(problem.x), x0):
            dst[:] = src
    comm.Barrier()
    t0 = time.perf_counter()
    converged = True
    try:
        U = problem.solve(F, zero_guess=zero_guess)
    except SolverError:
        converged = False
        U = problem.split(problem.x, readonly=True)[1].copy()
    comm.Barrier()
    return U, time.perf_counter() - t0, converged


def step_configuration(q, theta, U, step, L):
    """The configuration one step on.

    The configuration after a step in which the fastest body moves `step` (units of R):
    q + u dt, exp(omega dt) theta; returns (q, theta, dt, max rotation angle).
    """
    speed = np.linalg.norm(U[:, :3], axis=1).max()
    dt = step / speed if speed > 0 else 0.0
    q2 = q + dt * U[:, :3]
    if L > 0:
        q2 = np.mod(q2, L)
    rot = dt * U[:, 3:]
    angle = np.linalg.norm(rot, axis=1)
    axis = np.where(angle[:, None] > 0, rot / np.where(angle > 0, angle, 1.0)[:, None], [1.0, 0.0, 0.0])
    dq = np.concatenate([np.cos(0.5 * angle)[:, None], np.sin(0.5 * angle)[:, None] * axis], axis=1)
    return q2, normalise(product(dq, theta)), dt, float(angle.max())


# --------------------------------------------------------------------------- the experiment
def tune_rows(
    comm, conf, L, cases, repeats=3, step=0.0, mob_options=(), prefix_base="tune", reuse_tol=math.inf
):
    """Run every Case on the configuration; returns (rows, left).  Collective on comm.

    Each row: preset, ksp_type, pc_type, rtol, ewald_tol, iterations, converged, true_residual,
    ms_per_solve, ms_per_solve_min, ms_per_iteration, U (global (M, 6) list), and with step > 0
    the step_* keys (iterations and ms of the four time-step variants) and step_angle; the
    "reuse" variants keep the preconditioner rotations of bodies turned by at most reuse_tol
    (default: of all bodies).  Case k's options prefix is ``f"{prefix_base}{k}_"``.  left:
    [(name, value)] of the options under these prefixes that no PETSc object read (None if PETSc
    could not be asked).
    """
    systems, rows, prefixes, unused = {}, [], [], {}
    try:
        for k, case in enumerate(cases):
            c = case.config
            key = (c.mobility, c.ewald_tol, c.ewald_xi)
            if key not in systems:  # one backend per mobility and Ewald parameters
                systems[key] = System(comm, c, conf, L, ewald_options=False)
            system = systems[key]
            if k == 0:
                layout = system.layout
                F = layout.local(system.loads)
                q, theta = layout.local(conf.q), layout.local(conf.theta)
            prefix = f"{prefix_base}{k}_"
            prefixes.append(prefix)
            problem = _make_problem(system, case, prefix, mob_options)
            unused[prefix] = problem.unused_options
            problem.update(q, theta)
            times = []
            for i in range(repeats + 1):
                U, dt, converged = _timed_solve(comm, problem, F, zero_guess=True)
                if i > 0 or repeats == 0:
                    times.append(dt)
            its = int(problem.last["iterations"])
            ms = 1e3 * float(np.mean(times))
            row = {
                "preset": case.label,
                "path": case.path,
                "ksp_type": problem.ksp.getType(),
                "pc_type": pc_name(problem),
                "rtol": float(problem.ksp.getTolerances()[0]),
                "ewald_tol": float(c.ewald_tol) if c.mobility == "periodic" else None,
                "iterations": its,
                "converged": converged,
                "true_residual": float(true_residual(problem)),
                "ms_per_solve": ms,
                "ms_per_solve_min": 1e3 * float(np.min(times)),
                "ms_per_iteration": ms / max(its, 1),
                "U": layout.allgather_bodies(U).tolist(),
            }
            if step > 0:
                row.update(
                    _step_experiment(
                        comm,
                        layout,
                        system,
                        case,
                        prefix,
                        mob_options,
                        problem,
                        q,
                        theta,
                        F,
                        U,
                        step,
                        L,
                        reuse_tol,
                    )
                )
            problem.destroy()
            rows.append(row)
    finally:
        for system in systems.values():
            system.destroy()
    _errors_against_reference(rows)
    left = options_left(prefixes)
    if left is None or any(u is None for u in unused.values()):
        return rows, None
    return rows, [item for prefix in prefixes for item in unused[prefix]] + left


def _step_experiment(
    comm, layout, system, case, prefix, mob_options, problem, q, theta, F, U, step, L, reuse_tol
):
    """Iterations and ms at the configuration one step on.

    Iterations and ms at the configuration one step on: zero guess / warm start, fresh /
    reused preconditioner rotations.
    """
    Ug = layout.allgather_bodies(U)
    qg, thg = layout.allgather_bodies(q), layout.allgather_bodies(theta)
    q2, th2, dt, angle = step_configuration(qg, thg, Ug, step, L)
    q2, th2 = layout.local(q2), layout.local(th2)
    x0 = [a.copy() for a in problem.split(problem.x, readonly=True)]
    out = {"step_dt": dt, "step_angle": angle}
    problem.update(q2, th2)  # fresh preconditioner
    variants = [("", problem)]
    reuse = _make_problem(system, case, prefix, mob_options, reuse_tol=reuse_tol)
    reuse.update(q, theta)
    reuse.update(q2, th2)  # keeps the rotations of (q, theta) within reuse_tol
    out["step_pc_refreshed"] = int(comm.allreduce(reuse.pc_refreshed))
    variants.append(("_reuse", reuse))
    for tag, prob in variants:
        _, t, _ = _timed_solve(comm, prob, F, zero_guess=True)
        out[f"step_its_zero{tag}"], out[f"step_ms_zero{tag}"] = int(prob.last["iterations"]), 1e3 * t
        _, t, _ = _timed_solve(comm, prob, F, zero_guess=False, x0=x0)
        out[f"step_its_warm{tag}"], out[f"step_ms_warm{tag}"] = int(prob.last["iterations"]), 1e3 * t
    reuse.destroy()
    return out


def _errors_against_reference(rows):
    ok = [r for r in rows if r["converged"]] or rows
    ref = min(ok, key=lambda r: (r["rtol"], r["ewald_tol"] or 0.0))
    Uref = np.array(ref["U"])
    scale = np.linalg.norm(Uref, axis=1).max()
    for r in rows:
        r["reference"] = ref["preset"]
        r["error"] = (
            float(np.linalg.norm(np.array(r["U"]) - Uref, axis=1).max() / scale) if scale > 0 else 0.0
        )
