"""Study: body blocks plus a body-level coarse correction (CoarseBodyPC), measured no fewer iterations.

Once shipped as ``pyrmb.solve.preconditioners.CoarseBodyPC`` (solvers/body_coarse.opts); it gave the
same GMRES iterations as BodyBlockPC (docs/performance.md#first-pass-cell-pruning-and-what-each-lever-gave),
so it lives here.  The body-level mobility it uses is ``pyrmb.mobility.periodic.body_mobility``.

    PYTHONPATH=studies/precond python -m pyrmb tune -rmb_shapes cube125:125 -rmb_phi 0.4 -rmb_ewald_tol 1e-4 \
        -rmb_tune_presets body_block,studies/precond/body_coarse.opts -rmb_tune_repeats 0 -rmb_tune_step 0
"""

import numpy as np

from pyrmb.solve.preconditioners import BodyBlockPC


class CoarseBodyPC(BodyBlockPC):
    """Body blocks plus a body-level coarse correction of the coupling of the body loads.

    Each body is one RPY sphere of its translational hydrodynamic radius R_h at its centre; C is
    the 3M x 3M translational mobility of these spheres (periodic: ``periodic.body_mobility``,
    free space: pairwise RPY) minus the free-space self term 1/(6 pi eta R_h) of each sphere, so
    its diagonal is the periodic self-image correction and its off-diagonal blocks the
    far-field coupling of the net forces (the collective backflow).  Applied additively: the
    body-block inverse, then U += C F with F = -g the body-load part of the residual
    (after ``MobilityProblem.body_block_inverse``).  C is built once per configuration (the rows of
    the local bodies) and applied as a dense product (M = 125: 375 x 375).

    Measured (docs/performance.md): the same GMRES iterations as BodyBlockPC.  After each body-block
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
            from pyrmb.mobility.periodic.body_mobility import BodyEwald

            if self._ewald is None or self._ewald.L != L:
                self._ewald = BodyEwald(L, radius, p.backend.eta)
            C = self._ewald.rows(p.q, np.arange(b0, b1), species[b0:b1], q_all, species)
        else:
            from pyrmb.mobility.periodic.body_mobility import free_rows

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
        self.problem.body_block_inverse(s, g, lam, U)
        # lambda keeps its body-block value: the rigid motion that the other bodies' loads
        # induce is an incident flow on the blobs of p, not a force density on p
        U += self._coarse(-g)

    def view(self, pc, viewer):
        viewer.printfASCII(
            "  pyrmb body-block preconditioner with a body-level coarse correction "
            "(one RPY sphere of radius R_h per body)\n"
        )
