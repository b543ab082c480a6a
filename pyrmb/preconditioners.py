"""Preconditioners of the mobility saddle system, as PETSc PCPYTHON contexts.

They can be built with no arguments, so options select them by name:
  -mob_pc_type python -mob_pc_python_type pyrmb.preconditioners.BodyBlockPC
  -mob_fieldsplit_0_pc_type python
  -mob_fieldsplit_0_pc_python_type pyrmb.preconditioners.BlockDiagonalMobilityPC
The per-body algebra lives in pyrmb.saddle.MobilityProblem (it owns the body rotations and the
per-shape factors); the contexts find the problem through the shell Mat's Python context.
"""

__all__ = ["BodyBlockPC", "BlockDiagonalMobilityPC", "find_problem"]


def find_problem(A):
    """The MobilityProblem behind the saddle MATNEST or the blob-mobility shell Mat."""
    if A.getType() == "nest":
        A = A.getNestSubMatrix(0, 0)
    ctx = A.getPythonContext() if A.getType() == "python" else None
    problem = getattr(ctx, "problem", None)
    if problem is None:
        raise TypeError("pyrmb preconditioners need the pyrmb mobility operator (MATNEST or its "
                        f"MATPYTHON block), got a Mat of type {A.getType()}")
    return problem


class _ProblemPC:
    """Finds the MobilityProblem from the PC's operator in setUp (the problem owns the data)."""

    def __init__(self):
        self.problem = None

    def setUp(self, pc):
        A, _ = pc.getOperators()
        self.problem = find_problem(A)


class BodyBlockPC(_ProblemPC):
    """Exact inverse of the block-diagonal saddle matrix (one block per body, free-space
    self-mobility): lambda~ = M_p^-1 s_p, U_p = -N_p (g_p + K_p^T lambda~),
    lambda_p = M_p^-1 (s_p + K_p U_p).  Batched per shape with the body-frame factors."""

    def apply(self, pc, x, y):
        s, g = self.problem.split(x, readonly=True)
        lam, U = self.problem.split(y)
        self.problem.body_block_inverse(s, g, lam, U)

    def view(self, pc, viewer):
        viewer.printfASCII("  pyrmb body-block preconditioner: exact inverse of the per-body "
                           "free-space saddle blocks\n")


class BlockDiagonalMobilityPC(_ProblemPC):
    """blockdiag(M)^-1 on the blob field: lambda_p = R_p M_ref^-1 R_p^T s_p (fieldsplit A00)."""

    def apply(self, pc, x, y):
        self.problem.mobility_block_inverse(x.getArray(readonly=True), y.getArray())

    def view(self, pc, viewer):
        viewer.printfASCII("  pyrmb block-diagonal free-space blob mobility inverse\n")
