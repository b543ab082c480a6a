"""Preconditioners of the mobility saddle system, as PETSc PCPYTHON contexts.

They can be built with no arguments, so options select them by name:
  -mob_pc_type python -mob_pc_python_type pyrmb.solve.preconditioners.BodyBlockPC
  -mob_fieldsplit_0_pc_type python
  -mob_fieldsplit_0_pc_python_type pyrmb.solve.preconditioners.BlockDiagonalMobilityPC
  -mob_pc_type python -mob_pc_python_type pyrmb.solve.preconditioners.PairDeflationPC
  -mob_pc_type python -mob_pc_python_type pyrmb.solve.preconditioners.MultipoleDeflationPC
The per-body algebra lives in pyrmb.solve.saddle.MobilityProblem (it owns the body rotations and the
per-shape factors); the contexts find the problem through the shell Mat's Python context.
(The body-level coarse correction CoarseBodyPC, measured no fewer iterations than BodyBlockPC, is a
study: studies/precond/coarse_body.py.)
"""

from pyrmb.solve.multipole_deflation import FAR_DEGREE, MODE_DEGREE, NEAR_DISTANCE
from pyrmb.solve.pair_deflation import PAIR_DISTANCE, PAIR_SIGMA

__all__ = [
    "BodyBlockPC",
    "BlockDiagonalMobilityPC",
    "PairDeflationPC",
    "MultipoleDeflationPC",
    "find_problem",
]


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


#: The options of PairDeflationPC, under the PC's prefix: (name, default, meaning), for -help.
PAIR_OPTIONS = (
    ("pc_pairs_distance", PAIR_DISTANCE, "centre distance (R) below which two bodies are a pair"),
    ("pc_pairs_sigma", PAIR_SIGMA, "deflate a pair's modes with eigenvalue outside [1 - s, 1 + s]"),
    ("pc_pairs_reuse", 0.0, "keep the coarse space while bodies move < X R (0: rebuild)"),
)

#: The options of MultipoleDeflationPC, under the PC's prefix.
MULTIPOLE_OPTIONS = (
    ("pc_multipoles_degree", MODE_DEGREE, "degree 1-3 of the polynomial fields that make each body's modes"),
    ("pc_multipoles_near", NEAR_DISTANCE, "centre distance (R) within which bodies couple blob by blob"),
    ("pc_multipoles_far", FAR_DEGREE, "force moments 0-2 carried by the far, periodic coupling"),
    ("pc_multipoles_reuse", 0.0, "keep the coarse space while bodies move < X R (0: rebuild)"),
)


def help_lines(prefix="mob_"):
    """The -help lines of the preconditioners' own options."""
    lines = []
    for title, table in (
        ("PairDeflationPC (solvers/body_pairs.opts)", PAIR_OPTIONS),
        ("MultipoleDeflationPC (solvers/body_multipoles.opts)", MULTIPOLE_OPTIONS),
    ):
        lines.append(f"Options of {title}, under the KSP's prefix:")
        for n, d, h in table:
            kind = "int " if isinstance(d, int) else "real"
            lines.append(f"  -{prefix}{n:<22s} {kind}   default {str(d)!r:<16s} {h}")
    return lines


class _DeflationPC(_ProblemPC):
    """Body blocks deflated by a coarse space rebuilt per configuration (or kept while bodies stay).

    Subclasses read their options (``_read``), make the coarse-space object (``_make``: with
    ``build(q_all, R_all)``, ``coefficients(s)``, ``deflate(s, c)``, ``m`` and ``stats``) and
    name their build event.  Per application: c = E^-1 Z^T s, the body blocks on
    (s - A_coarse Z c, g), then lambda += Z c.  A kept coarse space is a fixed linear map, so
    GMRES still converges to the solve's tolerance; it only needs more iterations as the
    configuration drifts.
    """

    event_name = ""  # the -log_view event of the build
    reuse_option = ""  # the option, under the prefix, of the reuse distance

    def __init__(self):
        super().__init__()
        self._q = None
        self.deflation = None
        self.reuse = 0.0
        self.built_at = None  # (q, R) of all bodies at the last build
        self.builds = 0

    def setFromOptions(self, pc):
        from petsc4py import PETSc

        from pyrmb.errors import UserError

        prefix = pc.getOptionsPrefix() or ""
        opts = PETSc.Options(prefix)
        self._read(opts, prefix)
        name = self.reuse_option
        self.reuse = opts.getReal(name, self.reuse)
        if not self.reuse >= 0:
            raise UserError(f"-{prefix}{name} {self.reuse:g}: must be 0 or positive (units of R)")
        self.deflation = None

    def _rebuild(self):
        from petsc4py import PETSc

        from pyrmb.solve.pair_deflation import moved_since

        p = self.problem
        lay = p.layout
        q, R = lay.allgather_bodies(p.q), lay.allgather_bodies(p.R)
        self._q = p.q
        if self.deflation is not None and self.reuse > 0:
            if moved_since(self.built_at, q, R, lay, getattr(p.backend, "L", 0.0)) <= self.reuse:
                return
        if self.deflation is None:
            self.deflation = self._make(p)
            self.event_build = PETSc.Log.Event(self.event_name)
        self.event_build.begin()
        self.deflation.build(q, R)
        self.event_build.end()
        self.built_at = (q, R)
        self.builds += 1

    def apply(self, pc, x, y):
        p = self.problem
        if self._q is not p.q:
            self._rebuild()
        s, g = p.split(x, readonly=True)
        lam, U = p.split(y)
        defl = self.deflation
        if defl.m == 0:  # an empty coarse space: plain body blocks
            p.body_block_inverse(s, g, lam, U)
            return
        c = defl.coefficients(s)
        s2, zc = defl.deflate(s, c)
        p.body_block_inverse(s2, g, lam, U)
        lam += zc

    def _kept(self):
        return f", kept while bodies move less than {self.reuse:g} R" if self.reuse > 0 else ""

    def _built(self):
        st = self.deflation.stats if self.deflation is not None else {}
        if not st:
            return ""
        return "; " + ", ".join(f"{v} {k}" for k, v in st.items()) + f", {self.builds} builds"


class PairDeflationPC(_DeflationPC):
    """Body blocks deflated by the slow modes of close pairs of bodies (``pyrmb.solve.pair_deflation``).

    docs/numerics.md#pair-deflation.  Options, under the PC's prefix (``-mob_`` for the runs'
    solve): ``-mob_pc_pairs_distance D`` (centre distance in R, default 3.2),
    ``-mob_pc_pairs_sigma S`` (keep the pair modes with |mu - 1| > S, default 0.25) and
    ``-mob_pc_pairs_reuse X`` (keep the coarse space until a body has moved by more than X R
    relative to the mean motion, blob displacement by rotation included; default 0: rebuild at
    every configuration).
    """

    event_name = "rmb_pair_deflation_build"
    reuse_option = "pc_pairs_reuse"

    def __init__(self):
        super().__init__()
        self.distance, self.sigma = PAIR_DISTANCE, PAIR_SIGMA

    def _read(self, opts, prefix):
        from pyrmb.errors import UserError

        self.distance = opts.getReal("pc_pairs_distance", self.distance)
        self.sigma = opts.getReal("pc_pairs_sigma", self.sigma)
        if not self.distance > 0:
            raise UserError(f"-{prefix}pc_pairs_distance {self.distance:g}: must be positive (units of R)")
        if not 0.0 < self.sigma < 1.0:
            raise UserError(f"-{prefix}pc_pairs_sigma {self.sigma:g}: must lie in (0, 1)")

    def _make(self, p):
        from pyrmb.solve.pair_deflation import PairDeflation

        return PairDeflation(p.layout, p.backend.eta, getattr(p.backend, "L", 0.0), self.distance, self.sigma)

    def view(self, pc, viewer):
        viewer.printfASCII(
            f"  pyrmb body blocks deflated by close-pair modes: pairs closer than {self.distance:g} R, "
            f"modes with |mu - 1| > {self.sigma:g}{self._kept()}{self._built()}\n"
        )


class MultipoleDeflationPC(_DeflationPC):
    """Body blocks deflated by every body's polynomial force-free modes (``pyrmb.solve.multipole_deflation``).

    docs/numerics.md#multipole-deflation.  Options, under the PC's prefix:
    ``-mob_pc_multipoles_degree D`` (1-3, default 3), ``-mob_pc_multipoles_near X`` (centre
    distance in R within which bodies couple blob by blob, default 4), ``-mob_pc_multipoles_far F``
    (0-2: the force moments of the far, periodic coupling, default 2) and
    ``-mob_pc_multipoles_reuse X`` (as ``-mob_pc_pairs_reuse``).
    """

    event_name = "rmb_multipole_deflation_build"
    reuse_option = "pc_multipoles_reuse"

    def __init__(self):
        super().__init__()
        self.degree, self.near, self.far = MODE_DEGREE, NEAR_DISTANCE, FAR_DEGREE

    def _read(self, opts, prefix):
        from pyrmb.errors import UserError

        self.degree = opts.getInt("pc_multipoles_degree", self.degree)
        self.near = opts.getReal("pc_multipoles_near", self.near)
        self.far = opts.getInt("pc_multipoles_far", self.far)
        if self.degree not in (1, 2, 3):
            raise UserError(f"-{prefix}pc_multipoles_degree {self.degree}: must be 1, 2 or 3")
        if not self.near > 0:
            raise UserError(f"-{prefix}pc_multipoles_near {self.near:g}: must be positive (units of R)")
        if self.far not in (0, 1, 2):
            raise UserError(f"-{prefix}pc_multipoles_far {self.far}: must be 0, 1 or 2")

    def _make(self, p):
        from pyrmb.solve.multipole_deflation import MultipoleDeflation

        L = getattr(p.backend, "L", 0.0)
        return MultipoleDeflation(p.layout, p.backend.eta, L, self.degree, self.near, self.far)

    def view(self, pc, viewer):
        viewer.printfASCII(
            f"  pyrmb body blocks deflated by polynomial body modes of degree {self.degree}: blob couplings "
            f"closer than {self.near:g} R, far moments of degree {self.far}{self._kept()}{self._built()}\n"
        )
