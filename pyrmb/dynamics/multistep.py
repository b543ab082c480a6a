"""The second-order Adams-Bashforth step as a PETSc TS of type python (docs/numerics.md#time-stepping).

``AdamsBashforth2`` is a petsc4py TSPYTHON context: set it on a TS with

    ts.setType(PETSc.TS.Type.PYTHON)
    ts.setPythonContext(AdamsBashforth2())

(or ``-ts_type python -ts_python_type pyrmb.dynamics.multistep.AdamsBashforth2``).  A step from (t_n, Y_n)
with the step h = dt_n evaluates the right-hand side once, F_n = F(t_n, Y_n), and sets

    Y_{n+1} = Y_n + h [(1 + r/2) F_n - (r/2) F_{n-1}],   r = dt_n / dt_{n-1},

the variable-step form, exact for a right-hand side linear in t, so that the short last step
that PETSc's ``matchstep`` makes keeps second order.  Without a history (the first step, or a
restart from a checkpoint without one) the step is one Heun step (two evaluations), also
second order.  The history (F_{n-1}, dt_{n-1}) is what a checkpoint keeps for an exact restart
(``history`` / ``set_history``).

With a python ``step``, petsc4py 3.18's TSStep counts the step but leaves the time alone
(checked: the time stays at its start otherwise), so the step advances the time itself.  The
next step size comes from the TS's adaptor (``ts_adapt.adapt_choose``: TSAdaptChoose through
ctypes), as in PETSc's own rk: with the adaptor ``none`` it is the same step, clipped
by ``matchstep`` to end at the final time.
"""

import numpy as np

from pyrmb.dynamics.ts_adapt import adapt_choose, adapt_type

__all__ = ["AdamsBashforth2"]

#: The only adaptor type of this fixed-step scheme (it has no error estimate).
FIXED_STEP_ADAPT = "none"


class AdamsBashforth2:
    """TSPYTHON context of the variable-step second-order Adams-Bashforth scheme.

    Attributes
    ----------
    rhs_prev : array, shape (n,) or None
        F_{n-1}, the right-hand side of the previous step (local part of the TS vector).
    dt_prev : float or None
        dt_{n-1}, the size of the previous step (simulation units).
    evaluations : int
        Right-hand-side evaluations so far.
    """

    def __init__(self):
        self.rhs_prev = None
        self.dt_prev = None
        self.evaluations = 0

    # ------------------------------------------------------------------ history
    def history(self):
        """(F_{n-1} (n,) copy, dt_{n-1}) of the last step, or None before the first."""
        if self.rhs_prev is None:
            return None
        return self.rhs_prev.copy(), self.dt_prev

    def set_history(self, rhs_prev, dt_prev):
        """Continue after a step whose right-hand side was rhs_prev (n,) and size dt_prev.

        Parameters
        ----------
        rhs_prev : array, shape (n,) or None
            F_{n-1} of the local part of the TS vector; None: no history (a Heun step next).
        dt_prev : float
            dt_{n-1} (simulation units, > 0).
        """
        if rhs_prev is None:
            self.rhs_prev = self.dt_prev = None
            return
        if not dt_prev > 0:
            raise ValueError(f"AdamsBashforth2.set_history: dt_prev = {dt_prev} must be > 0")
        self.rhs_prev = np.array(rhs_prev, dtype=float).ravel()
        self.dt_prev = float(dt_prev)

    # ------------------------------------------------------------------ TSPYTHON hooks
    def setUp(self, ts):
        """Check the adaptor: this is a fixed-step scheme (no error estimate)."""
        kind = adapt_type(ts)
        if kind != FIXED_STEP_ADAPT:
            raise ValueError(f"AdamsBashforth2 is a fixed-step scheme: ts_adapt_type {kind}, need none")

    def step(self, ts):
        """One step from (t_n, Y_n): Y_{n+1} in place, the time advanced, the next step set.

        The work vectors live for one step only: a context that holds PETSc vectors crashes
        the interpreter's exit if its TS is never destroyed (checked with petsc4py 3.18).
        """
        t, h = ts.getTime(), ts.getTimeStep()
        Y = ts.getSolution()
        work = Y.duplicate()
        try:
            ts.computeRHSFunction(t, Y, work)
            self.evaluations += 1
            F = work.getArray(readonly=True).copy()
            if self.rhs_prev is None or self.rhs_prev.shape != F.shape:
                # Heun: Y* = Y + h F_n, Y_{n+1} = Y + h/2 (F_n + F(t + h, Y*))
                stage = Y.duplicate()
                try:
                    stage.getArray()[:] = Y.getArray(readonly=True) + h * F
                    ts.computeRHSFunction(t + h, stage, work)
                finally:
                    stage.destroy()
                self.evaluations += 1
                Y.getArray()[:] += 0.5 * h * (F + work.getArray(readonly=True))
            else:
                r = h / self.dt_prev
                Y.getArray()[:] += h * ((1.0 + 0.5 * r) * F - (0.5 * r) * self.rhs_prev)
        finally:
            work.destroy()
        self.rhs_prev, self.dt_prev = F, h
        next_h = adapt_choose(ts, h)
        ts.setTime(t + h)
        ts.setTimeStep(next_h)

    def view(self, ts, viewer):
        """A line for ``-ts_view``."""
        viewer.printfASCII("  Adams-Bashforth 2, variable step (pyrmb.dynamics.multistep)\n")
