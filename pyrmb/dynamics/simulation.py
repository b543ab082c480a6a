"""The time integration of a sedimentation run as a library object (docs/architecture.md#the-run).

A ``Simulation``, in the manner of Dedalus' initial-value solver, owns

- the PETSc TS (options prefix ``dyn_``, ``TS_PREFIX``: its options are ``-dyn_ts_*``), with its
  defaults set on the object in code and the user's ``-dyn_ts_*`` options read last by
  ``setFromOptions``;
- the start: the state, step number and time, and the warm-start guess of a checkpoint;
- the stop criteria: an end time and a step limit (whichever comes first), or a stop that an
  observer asks for;
- a list of observers (``pyrmb.dynamics.observers``): frame writer, checkpointer, progress, signal guard,
  or any object with the same hooks, and the one scheduler of their cadences
  (``pyrmb.dynamics.cadence``): at each due state it computes the body velocities once, if a
  due observer needs them, and hands the state to the due observers.

Its inputs are plain pieces: the dynamics (``dynamics.Sedimentation``, which owns the mobility
problem and the loads), the global initial state, the time step and the stop criteria.  The
option layer (``commands/run.py``) turns the config into these numbers.

    sim = Simulation(sed, q, theta, dt, t_end=T)
    sim.add(FrameWriter(...), Checkpointer(...), Progress(...), SignalGuard())
    sim.run()
"""

import atexit
import time
import weakref

import numpy as np
from petsc4py import PETSc

from pyrmb.dynamics.cadence import Cadence
from pyrmb.dynamics.observers import State
from pyrmb.dynamics.sedimentation import pack_state
from pyrmb.dynamics.multistep import AdamsBashforth2
from pyrmb.dynamics.ts_adapt import set_adapt_type
from pyrmb.errors import UserError

__all__ = [
    "Simulation",
    "TS_PREFIX",
    "TS_DEFAULTS",
    "INTEGRATORS",
    "ts_defaults",
    "ts_options",
    "stop_criteria",
    "NO_STEP_LIMIT",
    "END_TIME_RTOL",
]

#: Options prefix of the run's TS (its options are -dyn_ts_type, ...; docs/usage.md#options).
#: Its own prefix, so that no TS option can be taken for one of pyrmb's -rmb_* options.
TS_PREFIX = "dyn_"

#: Defaults of the time stepper, set on the TS in code (docs/numerics.md#time-stepping): rk of
#: type 2a (Heun, two solves per step), fixed step, final time matched by a last step.  The
#: user's -dyn_ts_* options override them (setFromOptions is called last).
TS_DEFAULTS = {
    "ts_type": "rk",
    "ts_rk_type": "2a",
    "ts_adapt_type": "none",
    "ts_exact_final_time": "matchstep",
}
#: The integrators of -rmb_integrator: rk2a (PETSc's rk 2a, the TS_DEFAULTS) and ab2 (the
#: variable-step Adams-Bashforth 2 of pyrmb.dynamics.multistep, one solve per step, a TS of type python).
INTEGRATORS = ("rk2a", "ab2")
#: TS step limit of a run that ends at an end time (the time stops it, not the step count).
NO_STEP_LIMIT = 10**9
#: A run has reached its end time when t >= t_end (1 - END_TIME_RTOL): the time of the last step
#: carries the rounding of the sum of the steps.
END_TIME_RTOL = 1e-12
_EXACT_FINAL_TIME = {
    "matchstep": PETSc.TS.ExactFinalTime.MATCHSTEP,
    "stepover": PETSc.TS.ExactFinalTime.STEPOVER,
    "interpolate": PETSc.TS.ExactFinalTime.INTERPOLATE,
}


def ts_defaults(integrator="rk2a"):
    """The TS options set in code for an integrator (the user's -dyn_ts_* override them).

    Parameters
    ----------
    integrator : str
        One of INTEGRATORS.

    Returns
    -------
    dict
        {option name without prefix: value}: TS_DEFAULTS for rk2a; for ab2 the type python
        (with the AdamsBashforth2 context) and the same adaptor and final-time rule.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator {integrator!r}: choose one of {', '.join(INTEGRATORS)}")
    if integrator == "rk2a":
        return dict(TS_DEFAULTS)
    return {
        "ts_type": "python",
        "ts_adapt_type": TS_DEFAULTS["ts_adapt_type"],
        "ts_exact_final_time": TS_DEFAULTS["ts_exact_final_time"],
    }


def ts_options(integrator="rk2a"):
    """``ts_defaults`` under the TS's prefix: {``dyn_ts_type``: value, ...} (what a run records)."""
    return {TS_PREFIX + k: v for k, v in ts_defaults(integrator).items()}


def stop_criteria(*, t_end, steps, dt, t_s, step0=0, time0=0.0, new_dt=False):
    """End time and step limit of a run (the TS's) from an end time or a step count.

    Parameters
    ----------
    t_end : float
        End time in t_s (> 0), or 0: the run ends after `steps` steps.
    steps : int
        The step number the run ends at (counted from the run's start, step 0).
    dt : float
        Time step in t_s.
    t_s : float
        The time unit (simulation units).
    step0, time0 : int, float
        Step and time (simulation units) of the start (a checkpoint's for a restart).
    new_dt : bool
        A restart with another dt: `steps` counts steps of the new dt from the checkpoint.

    Returns
    -------
    t_end : float
        End time (simulation units).
    max_steps : int or None
        The absolute step limit; None for a run to an end time (adaptive steps may be many).

    Raises
    ------
    UserError
        If the start is at or past the end already (naming -rmb_t_end or -rmb_steps).
    """
    if t_end > 0 and t_end * t_s <= time0 * (1 + END_TIME_RTOL):
        raise UserError(f"-rmb_t_end {t_end}: the run is already at t = {time0 / t_s:.6g} t_s")
    if t_end > 0:
        return t_end * t_s, None
    if step0 > 0 and steps <= step0:
        raise UserError(
            f"-rmb_steps {steps}: the run is already at step {step0} (-rmb_steps counts from the "
            "run's start; give a larger value or -rmb_t_end)"
        )
    if new_dt:
        return time0 + max(steps - step0, 0) * dt * t_s, max(steps, step0)
    return steps * dt * t_s, max(steps, step0)


#: The Simulations not yet destroyed.  A TS of type python (ab2) that is still alive when
#: petsc4py finalises PETSc crashes the exit (PETSc's garbage clean-up resets it and calls into
#: the Python context after the interpreter is gone; checked with petsc4py 3.18), so their TSs
#: are destroyed at the interpreter's exit, before that (a run that ends with an error).
_LIVE = weakref.WeakSet()


@atexit.register
def _destroy_live():
    for sim in list(_LIVE):
        sim.destroy()


def _local_solution(layout, lam, U):
    """The rows of this rank of a solution (lam (N, 3), U (M, 6)) of all blobs and bodies."""
    (i0, i1), (b0, b1) = layout.blob_range, layout.body_range
    return np.asarray(lam).reshape(-1, 3)[i0:i1], np.asarray(U).reshape(-1, 6)[b0:b1]


class Simulation:
    """A sedimentation run: the TS, its start, its stop criteria and its observers.

    Parameters
    ----------
    dynamics : Sedimentation
        The right-hand side and post-step (it owns the mobility problem and the loads).
    q : array, shape (M, 3)
        Centres of all bodies at the start.
    theta : array, shape (M, 4)
        Unit quaternions of all bodies at the start.
    dt : float
        Time step (simulation units; the first one for an adaptive scheme).
    t_end : float or None
        End time (simulation units, absolute); None: no end time.
    max_steps : int or None
        Step number (absolute) at which the run stops; None: no step limit.  At least one of
        t_end and max_steps must be given.
    step, time : int, float
        Step number and time of the start state (those of a checkpoint for a restart).
    guess : (array (N, 3), array (M, 6)) or None
        Warm-start guess of the first solve for all blobs and bodies (a checkpoint's
        ``lambda_guess``, ``U_guess``); None: the solver's zero guess.
    integrator : str
        ``rk2a`` or ``ab2`` (INTEGRATORS): the TS set in code (``ts_defaults``) before the
        user's options are read.
    solutions : sequence of (float, array (N, 3), array (M, 6)) or None
        (t_k, lambda_k, U_k) of all blobs and bodies: the earlier solves the next guesses are
        extrapolated from (a checkpoint's ``guess_t``, ``guess_lambda``, ``guess_U``;
        docs/numerics.md#initial-guess); None: none yet.
    history : (array (M, 7), float) or None
        (F_{n-1} of all bodies, dt_{n-1}) of a multistep scheme (a checkpoint's ``rhs_prev``,
        ``dt_prev``); used if the TS has a context with ``set_history`` (ab2), else ignored.
        None: the scheme starts without history (ab2: one Heun step).
    observers : sequence
        Observers (see ``pyrmb.dynamics.observers.Observer``), called in this order.
    prefix : str
        Options prefix of the TS (``TS_PREFIX``; another one for a second Simulation in a
        process whose options must not reach it).

    Attributes
    ----------
    ts : PETSc.TS
        The time stepper (set up, options read).
    step0, time0 : int, float
        Step number and time of the start.
    stopping : bool
        An observer asked to stop: the current step is the last.
    failed : object or None
        What an observer reported with ``fail`` (the run then stops after this step).
    """

    def __init__(
        self,
        dynamics,
        q,
        theta,
        dt,
        *,
        t_end=None,
        max_steps=None,
        step=0,
        time=0.0,
        guess=None,
        solutions=None,
        integrator="rk2a",
        history=None,
        observers=(),
        prefix=TS_PREFIX,
    ):
        if t_end is None and max_steps is None:
            raise ValueError("Simulation: give an end time t_end or a step limit max_steps")
        self.dynamics = dynamics
        self.prefix = prefix
        self.layout = lay = dynamics.layout
        self.comm = lay.comm
        self.step0, self.time0 = int(step), float(time)
        self.observers = list(observers)
        self.stopping = False
        self.failed = None
        self.Y = PETSc.Vec().createMPI((7 * lay.n_local_bodies, 7 * lay.n_bodies), comm=dynamics.comm)
        self.Y.getArray()[:] = pack_state(lay.local(np.asarray(q)), lay.local(np.asarray(theta)))
        self.ts = self._create_ts(prefix, dt, t_end, max_steps, ts_defaults(integrator))
        _LIVE.add(self)
        if history is not None and self.multistep is not None:
            rhs, dt_prev = history
            self.multistep.set_history(lay.local(np.asarray(rhs).reshape(-1, 7)).ravel(), dt_prev)
        if guess is not None:
            dynamics.set_warm_start(*_local_solution(lay, *guess))
        if solutions is not None:
            dynamics.set_solutions([(t, *_local_solution(lay, lam, U)) for t, lam, U in solutions])

    @classmethod
    def resume(cls, dynamics, checkpoint, dt, **kw):
        """The Simulation that continues a checkpoint.

        The Simulation that continues a checkpoint (``rmbio.load_checkpoint``): its state,
        step, time and, if it has one, the warm-start guess of its next solve.

        Parameters
        ----------
        dynamics : Sedimentation
            The dynamics (of the checkpoint's bodies, in its species order).
        checkpoint : dict
            ``q`` (M, 3), ``theta`` (M, 4), ``step``, ``time``; optional ``lambda_guess``
            (N, 3) and ``U_guess`` (M, 6), the earlier solutions ``guess_t`` (K,),
            ``guess_lambda`` (K, N, 3), ``guess_U`` (K, M, 6), and the multistep history
            ``rhs_prev`` (M, 7) with ``dt_prev``.
        dt : float
            Time step (simulation units).
        **kw
            The other arguments of Simulation (``t_end``, ``max_steps``, ``observers``, ...).

        Returns
        -------
        Simulation
        """
        guess = None
        if checkpoint.get("lambda_guess") is not None:
            guess = (checkpoint["lambda_guess"], checkpoint["U_guess"])
        solutions = None
        if checkpoint.get("guess_t") is not None:
            solutions = list(zip(checkpoint["guess_t"], checkpoint["guess_lambda"], checkpoint["guess_U"]))
        history = None
        if checkpoint.get("rhs_prev") is not None:
            history = (checkpoint["rhs_prev"], checkpoint["dt_prev"])
        return cls(
            dynamics,
            checkpoint["q"],
            checkpoint["theta"],
            dt,
            step=checkpoint["step"],
            time=checkpoint["time"],
            guess=guess,
            solutions=solutions,
            history=history,
            **kw,
        )

    def _create_ts(self, prefix, dt, t_end, max_steps, defaults):
        ts = PETSc.TS().create(comm=self.dynamics.comm)
        ts.setOptionsPrefix(prefix)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setType(defaults["ts_type"])
        if defaults["ts_type"] == PETSc.TS.Type.PYTHON:
            ts.setPythonContext(AdamsBashforth2())
        else:
            ts.setRKType(defaults["ts_rk_type"])
        set_adapt_type(ts, defaults["ts_adapt_type"])
        ts.setExactFinalTime(_EXACT_FINAL_TIME[defaults["ts_exact_final_time"]])
        ts.setRHSFunction(self.dynamics.rhs, self.Y.duplicate())
        ts.setPostStep(self._post_step)
        ts.setTimeStep(dt)
        if t_end is not None:
            ts.setMaxTime(t_end)
        ts.setMaxSteps(NO_STEP_LIMIT if max_steps is None else max_steps)
        ts.setTime(self.time0)
        ts.setStepNumber(self.step0)
        ts.setFromOptions()
        ts.setMonitor(self._monitor)
        return ts

    # -------------------------------------------------------------- what observers read
    @property
    def step(self):
        """Step number of the current state."""
        return self.ts.getStepNumber()

    @property
    def time(self):
        """Time of the current state (simulation units)."""
        return self.ts.getTime()

    @property
    def dt(self):
        """Current time step (simulation units)."""
        return self.ts.getTimeStep()

    @property
    def ts_type(self):
        """Name of the TS scheme in use (after the options)."""
        return self.ts.getType()

    @property
    def multistep(self):
        """The TS's python context if it keeps a history (ab2), else None."""
        if self.ts.getType() != PETSc.TS.Type.PYTHON:
            return None
        ctx = self.ts.getPythonContext()
        return ctx if hasattr(ctx, "set_history") else None

    def history(self):
        """(F_{n-1} (m, 7) local, dt_{n-1}) of a multistep scheme, or None (for a checkpoint)."""
        ctx = self.multistep
        h = None if ctx is None else ctx.history()
        return None if h is None else (h[0].reshape(-1, 7), h[1])

    @property
    def t_end(self):
        """End time of the TS (simulation units)."""
        return self.ts.getMaxTime()

    @property
    def max_steps(self):
        """Step limit of the TS (NO_STEP_LIMIT for a run to an end time)."""
        return self.ts.getMaxSteps()

    @property
    def step_limited(self):
        """True if the step limit, not the end time, ends the run."""
        return self.ts.getMaxSteps() < NO_STEP_LIMIT

    def at_end(self, step, t):
        """True if the state (step, t) is the last one of the stop criteria."""
        return step >= self.ts.getMaxSteps() or t >= self.ts.getMaxTime() * (1 - END_TIME_RTOL)

    def warm_start(self):
        """(lam (n, 3), U (m, 6)): the local guess of the next solve (for a checkpoint)."""
        return self.dynamics.warm_start()

    def solutions(self):
        """[(t_k, lam_k (n, 3), U_k (m, 6))]: the local solutions the next guesses extrapolate."""
        return self.dynamics.solutions()

    # -------------------------------------------------------------- control
    def add(self, *observers):
        """Append observers (called after those given before)."""
        self.observers.extend(observers)

    def fail(self, reason):
        """Stop the run after this step (collective).

        Stop the run after this step because of `reason` (collective: every rank calls it
        with the same reason).  No observer's ``on_step`` is called after this.
        """
        if self.failed is None:
            self.failed = reason

    def run(self):
        """Integrate until a stop criterion, a stop asked by an observer, or a failure.

        The hooks: ``on_start`` of every observer, then the TS solve (``on_step`` of the due
        observers at the start state and after every step, ``wants_stop`` after every step),
        then ``after_loop`` (also when an exception ends the loop), then ``on_finish``.
        """
        started = []
        stage = PETSc.Log.Stage("rmb_time_stepping")
        self._cadences = [Cadence(steps=1) if obs.cadence is None else obs.cadence for obs in self.observers]
        self._wall_clock = any(c.wall is not None for c in self._cadences)
        self._started, self._shortened = False, None
        try:
            for obs in self.observers:
                obs.on_start(self)
                started.append(obs)
            wall = time.time()
            for cadence in self._cadences:
                cadence.reset(self.time, wall)
            stage.push()
            try:
                self.ts.solve(self.Y)
            finally:
                stage.pop()
        finally:
            for obs in started:
                obs.after_loop(self)
        for obs in self.observers:
            obs.on_finish(self)

    def destroy(self):
        """Free the TS and the state vector (the dynamics' problem is its owner's)."""
        self.ts.destroy()
        self.Y.destroy()
        _LIVE.discard(self)

    # -------------------------------------------------------------- TS callbacks
    def _monitor(self, ts, step, t, Y):
        """Hand the state to the due observers, with its velocities if one needs them."""
        if self.failed is not None:
            return
        first = not self._started
        self._started = True
        last = self.stopping or self.at_end(step, t)
        wall = time.time()
        due = [c.due(step, t, wall, first, last) for c in self._cadences]
        if self._wall_clock:
            due = self.comm.bcast(due)  # rank 0's clock decides
        for cadence, is_due in zip(self._cadences, due):
            if is_due:
                cadence.fired(t, wall)
        y = Y.getArray(readonly=True).copy()
        U = solve = None
        if any(d and obs.needs_velocities for d, obs in zip(due, self.observers)):
            U, solve = self.dynamics.state_velocities(t, y)
        state = State(step=step, t=t, y=y, U=U, solve=solve, last=last)
        for is_due, obs in zip(due, self.observers):
            if is_due and self.failed is None:
                obs.on_step(self, state)

    def _post_step(self, ts):
        """Stop after this step on a failure or when an observer asks; land on time cadences.

        After the dynamics' post-step: stop after this step on a failure or when an observer
        asks (a reason set here ends TSSolve; its final monitor call is the last on_step).
        Otherwise the next step is shortened if it would pass the next multiple of a time
        cadence (``Cadence.shorten``), and the step size before a shortened step is given back
        after it.
        """
        self.dynamics.post_step(ts)
        if self.failed is not None:
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
            return
        if any([obs.wants_stop(self) for obs in self.observers]):
            self.stopping = True
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
            return
        h = ts.getTimeStep()
        if self._shortened is not None:
            short, nominal = self._shortened
            self._shortened = None
            if h == short:  # the adaptor kept the shortened step: the step before it again
                h = nominal
                ts.setTimeStep(h)
        t = ts.getTime()
        short = min([c.shorten(t, h) for c in self._cadences], default=h)
        if short < h:
            ts.setTimeStep(short)
            self._shortened = (short, h)
