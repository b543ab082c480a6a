"""Preconditioners of the mobility saddle system, as PETSc PCPYTHON contexts.

They can be built with no arguments, so options select them by name:
  -mob_pc_type python -mob_pc_python_type pyrmb.preconditioners.BodyBlockPC
  -mob_fieldsplit_0_pc_type python
  -mob_fieldsplit_0_pc_python_type pyrmb.preconditioners.BlockDiagonalMobilityPC
  -mob_pc_type python -mob_pc_python_type pyrmb.preconditioners.CoarseBodyPC
The per-body algebra lives in pyrmb.saddle.MobilityProblem (it owns the body rotations and the
per-shape factors); the contexts find the problem through the shell Mat's Python context.
"""

import numpy as np

__all__ = ["BodyBlockPC", "BlockDiagonalMobilityPC", "CoarseBodyPC", "find_problem"]


def find_problem(A):
    """The MobilityProblem behind the saddle MATNEST or the blob-mobility shell Mat."""
    if A.getType() == "nest":
        A = A.getNestSubMatrix(0, 0)
    ctx = A.getPythonContext() if A.getType() == "python" else None
    problem = getattr(ctx, "problem", None)
    if problem is None:
        raise TypeError(
            "pyrmb preconditioners need the pyrmb mobility operator (MATNEST or its "
            f"MATPYTHON block), got a Mat of type {A.getType()}"
        )
    return problem


class _ProblemPC:
    """Finds the MobilityProblem from the PC's operator in setUp (the problem owns the data)."""

    def __init__(self):
        self.problem = None

    def setUp(self, pc):
        A, _ = pc.getOperators()
        self.problem = find_problem(A)


class BodyBlockPC(_ProblemPC):
    """Exact inverse of the block-diagonal saddle matrix, one block per body.

    Exact inverse of the block-diagonal saddle matrix (one block per body, free-space
    self-mobility): lambda~ = M_p^-1 s_p, U_p = -N_p (g_p + K_p^T lambda~),
    lambda_p = M_p^-1 (s_p + K_p U_p).  Batched per shape with the body-frame factors.
    """

    def apply(self, pc, x, y):
        s, g = self.problem.split(x, readonly=True)
        lam, U = self.problem.split(y)
        self.problem.body_block_inverse(s, g, lam, U)

    def view(self, pc, viewer):
        viewer.printfASCII(
            "  pyrmb body-block preconditioner: exact inverse of the per-body free-space saddle blocks\n"
        )


class BlockDiagonalMobilityPC(_ProblemPC):
    """blockdiag(M)^-1 on the blob field: lambda_p = R_p M_ref^-1 R_p^T s_p (fieldsplit A00)."""

    def apply(self, pc, x, y):
        self.problem.mobility_block_inverse(x.getArray(readonly=True), y.getArray())

    def view(self, pc, viewer):
        viewer.printfASCII("  pyrmb block-diagonal free-space blob mobility inverse\n")


class CoarseBodyPC(_ProblemPC):
    """Body blocks plus a body-level coarse correction of the coupling of the body loads.

    Each body is one RPY sphere of its translational hydrodynamic radius R_h at its centre; C is
    the 3M x 3M translational mobility of these spheres (periodic: ``periodic.body_mobility``,
    free space: pairwise RPY) minus the free-space self term 1/(6 pi eta R_h) of each sphere, so
    its diagonal is the periodic self-image correction and its off-diagonal blocks the
    far-field coupling of the net forces (the collective backflow).  Applied additively: the
    body-block inverse, then U += C F with F = -g the body-load part of the residual
    (``MobilityProblem.body_block_inverse``).  C is built once per configuration (the rows of
    the local bodies) and applied as a dense product (M = 125: 375 x 375).

    Measured (README, Performance): the same GMRES iterations as BodyBlockPC.  After each body-block
    application K^T lambda = F holds exactly, so the net-force (Stokeslet) coupling is resolved
    in one iteration already; the slow modes are force-free couplings (stresslets, near
    field), which one point force per body cannot represent.  Applying C to the force the body
    blocks see, F = -(g + K^T M_p^-1 s), instead doubles the iterations (it treats force-free
    responses as point forces).
    """

    def __init__(self):
        super().__init__()
        self._q = None
        self._ewald = None

    def _rebuild(self):
        p = self.problem
        lay = p.layout
        q_all = lay.allgather_bodies(p.q)
        radius = np.array([s.translational_radius for s in lay.shapes])
        species = np.asarray(lay.species, dtype=np.int64)
        b0, b1 = lay.body_range
        L = getattr(p.backend, "L", 0.0)
        if L > 0:
            from .periodic.body_mobility import BodyEwald

            if self._ewald is None or self._ewald.L != L:
                self._ewald = BodyEwald(L, radius, p.backend.eta)
            C = self._ewald.rows(p.q, np.arange(b0, b1), species[b0:b1], q_all, species)
        else:
            from .periodic.body_mobility import free_rows

            C = free_rows(
                p.q, np.arange(b0, b1), radius[species[b0:b1]], q_all, radius[species], p.backend.eta
            )
        mu0 = 1.0 / (6.0 * np.pi * p.backend.eta * radius[species[b0:b1]])
        rows = np.arange(3 * (b1 - b0))
        C[rows, 3 * b0 + rows] -= np.repeat(mu0, 3)
        self.C = C
        self._q = p.q

    def _coarse(self, F):
        lay = self.problem.layout
        F_all = lay.allgather_bodies(np.ascontiguousarray(F[:, :3]))
        dU = np.zeros_like(F)
        dU[:, :3] = (self.C @ F_all.ravel()).reshape(-1, 3)
        return dU

    def apply(self, pc, x, y):
        if self._q is not self.problem.q:
            self._rebuild()
        s, g = self.problem.split(x, readonly=True)
        lam, U = self.problem.split(y)
        self.problem.body_block_inverse(s, g, lam, U, coarse=self._coarse)

    def view(self, pc, viewer):
        viewer.printfASCII(
            "  pyrmb body-block preconditioner with a body-level coarse correction "
            "(one RPY sphere of radius R_h per body)\n"
        )
