"""Study: the blob (velocity) rows of the saddle system multiplied by c, from a zero guess.

The saddle system [M -K; -K^T 0] is solved with its first block row times c (M -> c M,
K -> c K; the body-block preconditioner sees s / c), so the same Krylov method minimises another
residual norm.  For each c it prints the iteration at which the relative residual reaches 1e-5
and 1e-6 and at which the relative error of U (against a solve to rtol 1e-12) reaches 1e-4, 1e-5
and 1e-6, then the residual / error pairs of every iteration.  One rank.  CS=1,5,20 sets the c.

    CS=1,5,20 python studies/precond/row_scaling.py -options_file runs/spheres.opts -rmb_phi 0.1 -rmb_config studies/bench/states/sphere0.1.txt -rmb_allow_overlaps

docs/numerics.md#what-limits-the-body-block-iterations: the error of U per iteration does not
depend on c; only where the residual crosses rtol does.
"""

import os
import sys

import petsc4py

petsc4py.init(sys.argv)

import numpy as np  # noqa: E402

from zero_guess_error import reference  # noqa: E402  (studies/precond, beside this file)

#: Tolerance of the scaled solves (run past every threshold; the reference's is 1e-12).
STUDY_RTOL = 1e-9


def scaled_problem(system, c):
    """A fresh problem whose blob rows are multiplied by c (operator, kinematics and PC input)."""
    problem = system.new_problem(petsc_options={"ksp_rtol": STUDY_RTOL, "ksp_max_it": 200})
    system.update(problem)
    mult = problem.mat_ctx.mult

    def scaled_mult(mat, x, y):
        mult(mat, x, y)
        y.scale(c)

    problem.mat_ctx.mult = scaled_mult
    problem.negK.scale(c)
    inverse = problem.body_block_inverse

    def scaled_inverse(s, g, lam, U, coarse=None):
        inverse(np.asarray(s) / c, g, lam, U, coarse)

    problem.body_block_inverse = scaled_inverse
    return problem


def first_below(rows, column, threshold):
    return next((row[0] for row in rows if row[column] < threshold), None)


def main(argv):
    system, _, U_ref = reference(argv)
    scale = np.linalg.norm(U_ref)
    b = np.linalg.norm(system.local(system.loads))
    for c in (float(v) for v in os.environ.get("CS", "1,5,20").split(",")):
        problem = scaled_problem(system, c)
        rows = []

        def monitor(ksp, it, rnorm, problem=problem, rows=rows):
            _, U = problem.split(ksp.buildSolution(), readonly=True)
            rows.append((it, rnorm / b, np.linalg.norm(U - U_ref) / scale))

        problem.ksp.setMonitor(monitor)
        system.solve(problem, zero_guess=True)
        res = [first_below(rows, 1, t) for t in (1e-5, 1e-6)]
        err = [first_below(rows, 2, t) for t in (1e-4, 1e-5, 1e-6)]
        print(f"c = {c:g}: residual 1e-5 / 1e-6 at iterations {res}; U error 1e-4 / 1e-5 / 1e-6 at {err}")
        print("   it:residual/error  " + " ".join(f"{i}:{r:.1e}/{e:.1e}" for i, r, e in rows))


if __name__ == "__main__":
    main(sys.argv[1:])
