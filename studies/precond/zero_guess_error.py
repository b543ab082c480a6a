"""Study: from a zero guess, the relative residual against the actual error of U, per iteration.

Solves the run's mobility problem once to rtol 1e-12 (the reference) and once from zero to
rtol 1e-6 with a monitor that prints, at every FGMRES iteration, the relative residual, its
blob (velocity) and body (force) parts, and the relative errors of U, Omega and lambda against
the reference. One rank.

    python studies/precond/zero_guess_error.py -options_file runs/spheres.opts -rmb_phi 0.1 -rmb_config studies/bench/states/sphere0.1.txt
"""

import sys

import petsc4py

petsc4py.init(sys.argv)

import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402

from pyrmb.cli.app import App  # noqa: E402
from pyrmb.dynamics.system import System  # noqa: E402

#: Tolerance of the reference solve.
REFERENCE_RTOL = 1e-12


def reference(argv):
    """The system of the options argv and its solution to REFERENCE_RTOL: (system, problem, U)."""
    app = App(argv, "solve")
    system = System.from_config(MPI.COMM_WORLD, app.config, ewald_options=False)
    ref = system.new_problem(petsc_options={"ksp_rtol": REFERENCE_RTOL, "ksp_max_it": 400})
    system.update(ref)
    return system, ref, system.solve(ref, zero_guess=True)


def main(argv):
    system, ref, U_ref = reference(argv)
    lam_ref = ref.lam.copy()
    problem = system.new_problem(petsc_options={"ksp_rtol": 1e-6})
    system.update(problem)
    b = np.linalg.norm(system.local(system.loads))
    scale = np.linalg.norm(U_ref[:, :3])
    rows = []

    def monitor(ksp, it, rnorm):
        lam, U = problem.split(ksp.buildSolution(), readonly=True)
        r_lam, r_U = problem.split(ksp.buildResidual(), readonly=True)
        rows.append(
            (
                it,
                rnorm / b,
                np.linalg.norm(r_lam) / b,
                np.linalg.norm(r_U) / b,
                np.linalg.norm(U[:, :3] - U_ref[:, :3]) / scale,
                np.linalg.norm(U[:, 3:] - U_ref[:, 3:]) / scale,
                np.linalg.norm(lam - lam_ref) / np.linalg.norm(lam_ref),
            )
        )

    problem.ksp.setMonitor(monitor)
    system.solve(problem, zero_guess=True)
    print(f"reference: {ref.last['iterations']} iterations to rtol {REFERENCE_RTOL:g}")
    print(" it  |r|/|b|    |r_lam|/|b| |r_U|/|b|   err U      err Omega  err lambda")
    for row in rows:
        print(f"{row[0]:3d} " + " ".join(f"{v:.3e}" for v in row[1:]))


if __name__ == "__main__":
    main(sys.argv[1:])
