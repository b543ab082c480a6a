"""Observers of a Simulation: frames, checkpoints, progress lines, the signal guard.

Observers of a Simulation: frames, checkpoints, progress lines, the signal guard
(docs/architecture.md#the-run).

An observer is any object with the hooks of ``Observer``; the Simulation calls them, on every
rank and in the order of its list, so an observer may use collective operations in any hook.
Observers only observe: each declares once when it is due (its ``cadence``,
``pyrmb.dynamics.cadence.Cadence``) and whether it needs the body velocities at the state
(``needs_velocities``); the Simulation computes those velocities once per due state (the solve
that the next step's first right-hand side reuses) and hands the ``State`` to every due
observer.  No observer starts a solve, and none depends on another: the frame count that a
checkpoint records is kept by the run's ``WriteGuard``, which the file observers share.  Rank 0
writes the files; a failed write is known to every rank (``WriteGuard``) and stops the run
after the step.
"""

import json
import logging
import math
import signal
import time
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from pyrmb import io as rmbio
from pyrmb.dynamics.cadence import Cadence
from pyrmb.errors import WriteError, on_rank0, rank0_call, writing

_log = logging.getLogger(__name__)

__all__ = [
    "State",
    "Observer",
    "WriteFailure",
    "WriteGuard",
    "FrameWriter",
    "Checkpointer",
    "Progress",
    "SignalGuard",
]

#: Seconds per minute (the checkpoint cadence -rmb_checkpoint_minutes is in minutes).
SECONDS_PER_MINUTE = 60.0


@dataclass(frozen=True)
class State:
    """The state of a run handed to its due observers (local rows of this rank).

    Attributes
    ----------
    step : int
        Step number.
    t : float
        Time (simulation units).
    y : array, shape (7 m,)
        A copy of the local TS state (q, theta) per body (``sedimentation.pack_state``).
    U : array, shape (m, 6) or None
        (u, omega) of the local bodies at this state, if a due observer needs them.
    solve : dict or None
        ``iterations``, ``residual``, ``reason``, ``products`` of the solve of U.
    last : bool
        The state is the last of the run (a stop criterion, or a stop an observer asked for).
    """

    step: int
    t: float
    y: np.ndarray
    U: np.ndarray = None
    solve: dict = None
    last: bool = False


class Observer:
    """The hooks a Simulation calls (each a no-op here; all collective).

    - ``cadence``: when ``on_step`` is called (``Cadence``; None: at every state).
    - ``needs_velocities``: True if ``on_step`` reads ``state.U`` and ``state.solve``.
    - ``on_start(sim)``: before the first step, after the TS is set up.
    - ``on_step(sim, state)``: at the start state and after accepted steps (after the
      post-step) when the cadence is due, with the ``State``.  Not called any more once the
      run has failed (``sim.failed``).
    - ``wants_stop(sim) -> bool``: after every step; True ends the run after this step.
    - ``after_loop(sim)``: right after the time loop, also when an exception ends it: give back
      what ``on_start`` took from the process.
    - ``on_finish(sim)``: after ``after_loop`` when the loop ended without an exception.
    """

    cadence = None
    needs_velocities = False

    def on_start(self, sim):
        pass

    def on_step(self, sim, state):
        pass

    def wants_stop(self, sim):
        return False

    def after_loop(self, sim):
        pass

    def on_finish(self, sim):
        pass


class WriteFailure:
    """A failed write of a run: its error line and the last checkpoint written before it.

    Parameters
    ----------
    error : str
        ``cannot write PATH: REASON`` (``errors.WriteError``).
    last_checkpoint : int or None
        Step of the last good checkpoint (None: none was written).
    """

    def __init__(self, error, last_checkpoint):
        self.error, self.last_checkpoint = error, last_checkpoint

    def __str__(self):
        return self.error


class WriteGuard:
    """Writes done by rank 0 whose failure every rank learns; shared by the file observers.

    It also keeps what a checkpoint records about the frames (``frames_before``), so that the
    checkpointer does not read the frame writer.

    Parameters
    ----------
    comm : mpi4py communicator
        The run's communicator (rank 0 writes).
    last_checkpoint : int or None
        Step of the checkpoint the run starts from (a restart), else None; the Checkpointer
        advances it.

    Attributes
    ----------
    n_frames : int
        Frames in the trajectory (rank 0; those kept from before a restart included).
    last_frame : int or None
        Step of the last frame written by this run.
    """

    def __init__(self, comm, last_checkpoint=None):
        self.comm = comm
        self.last_checkpoint = last_checkpoint
        self.n_frames = 0
        self.last_frame = None
        self.event = PETSc.Log.Event("rmb_io")

    def frames_before(self, step):
        """The number of frames on disk before step `step` (rank 0).

        Frames on disk with a step number below `step` (rank 0; the checkpoint's
        ``frames_written``: the frame of the checkpoint's own step is written again by a
        restart, so the count is the same whether that frame is written before or after the
        checkpoint).
        """
        return self.n_frames - (1 if self.last_frame == step else 0)

    def write(self, sim, fn):
        """Write with fn() on rank 0, failing the run on every rank if it fails.

        fn() on rank 0 unless the run has failed; a WriteError it raises (or one HDF5
        reported meanwhile) fails the run on every rank (``sim.fail(WriteFailure)``).
        """
        if sim.failed is not None:
            return
        _, problem = on_rank0(self.comm, lambda: (fn(), WriteError.take_pending()), WriteError)
        if problem:
            sim.fail(WriteFailure(problem, self.last_checkpoint))

    def open(self, fn):
        """Open a file with fn() on rank 0, raising its error on every rank.

        fn() on rank 0, its result there (None elsewhere); a UserError it raises (a file
        that cannot be created) is raised on every rank.
        """
        return rank0_call(self.comm, fn, broadcast=False)


class FrameWriter(Observer):
    """``trajectory.h5`` (and its ``.xdmf``): a frame at every due state (docs/formats.md).

    A frame is the state of all bodies and their velocities at that state (``state.U``: the
    solve that the next step's first right-hand side reuses), with the GMRES iterations and
    residual of that solve.

    Parameters
    ----------
    path : str
        The trajectory file.
    attrs : dict
        Root attributes of a new trajectory (``rmbio.TrajectoryWriter``).
    shapes : list of dict
        One dict per species (``rmbio.TrajectoryWriter``).
    species : array of int, shape (M,)
        Species of every body.
    cadence : Cadence
        When a frame is written (``Cadence(steps=k)``: at every step number divisible by k).
    guard : WriteGuard
        The run's write guard (it counts the frames).
    options : str
        The run's options, recorded in the ``/segments`` row of this run.
    resume : dict or None
        For a restart: ``frames`` (frames to keep, the checkpoint's ``frames_written``),
        ``step``, ``time`` and ``changed`` ({flag: [old, new]}) of the new segment.
    """

    needs_velocities = True

    def __init__(self, path, attrs, shapes, species, cadence, guard, options, resume=None):
        self.path, self.attrs, self.shapes, self.species = path, attrs, shapes, species
        self.cadence, self.guard, self.options, self.resume = cadence, guard, options, resume
        self.writer = None  # the TrajectoryWriter (rank 0)

    def on_start(self, sim):
        def open_writer():
            with writing(self.path):
                r = self.resume
                if r is not None:
                    w = rmbio.TrajectoryWriter.reopen(self.path, truncate_to_frames=r["frames"])
                    w.add_segment(r["step"], r["time"], self.options, r["changed"])
                    return w
                w = rmbio.TrajectoryWriter(self.path, self.attrs, self.shapes, self.species)
                w.add_segment(0, 0.0, self.options)
                return w

        self.writer = self.guard.open(open_writer)
        if self.writer is not None:
            self.guard.n_frames = self.writer.n_frames

    def on_step(self, sim, state):
        lay = sim.layout
        body = lay.gather_bodies(state.y.reshape(-1, 7))  # on the writing rank 0 only
        Ug = lay.gather_bodies(state.U)

        def append():
            with writing(self.writer.path):
                self.writer.append(
                    state.step,
                    state.t,
                    body[:, :3],
                    body[:, 3:],
                    Ug[:, :3],
                    Ug[:, 3:],
                    state.solve["iterations"],
                    state.solve["residual"],
                )
                self.writer.flush()

        self.guard.event.begin()
        self.guard.write(sim, append)
        self.guard.event.end()
        if self.writer is not None:
            self.guard.n_frames = self.writer.n_frames
        self.guard.last_frame = state.step

    def on_finish(self, sim):
        def close():
            with writing(self.writer.path):
                self.writer.close()

        # after a failure the file stays open: HDF5 can crash closing a file it failed to write
        self.guard.write(sim, close)


class Checkpointer(Observer):
    """The observer that writes ``checkpoint.h5``.

    ``checkpoint.h5``: every `every` steps, every `minutes` of wall time, when the run stops
    early and at its end (docs/formats.md; ``rmbio.write_checkpoint``).

    A checkpoint holds the state of all bodies, the step, time and time step, the guess of
    the next solve (``sim.warm_start``), the solutions it is extrapolated from
    (``sim.solutions``) and, for a multistep scheme (ab2), the previous
    right-hand side and step (``sim.history``), so that a restart reproduces the uninterrupted
    run.

    Parameters
    ----------
    folder : str
        The run folder.
    guard : WriteGuard
        The run's write guard (its ``last_checkpoint`` is advanced here; its frame count is
        recorded as ``frames_written``).
    every : int or None
        A checkpoint at every step number divisible by it (after the start step).
    minutes : float
        Also one when this many minutes of wall time have passed since the last (rank 0's
        clock decides; inf: none by wall time).
    at_start : bool
        Also one at the start state (a fresh run: restartable at once).
    options, case : str
        The run's options and case string, recorded in every checkpoint.
    L : float
        Box side recorded (0: unbounded fluid).
    seed : int
        Seed of the initial state (``rng_state``).
    species : array of int, shape (M,)
        Species of every body.
    inputs : str, optional
        The digests of the files the run read (JSON of ``pyrmb.io.inputs.run_inputs``), recorded
        in every checkpoint so that a restart refuses an input file edited since.
    time_every : float or None
        Also one at every multiple of this time (simulation units; the Python API's cadence).
    """

    def __init__(
        self,
        folder,
        guard,
        every,
        minutes,
        at_start,
        options,
        case,
        L,
        seed,
        species,
        inputs=None,
        time_every=None,
    ):
        self.inputs = inputs
        self.folder, self.guard = folder, guard
        wall = SECONDS_PER_MINUTE * minutes if math.isfinite(minutes) else None
        self.cadence = Cadence(steps=every, time=time_every, wall=wall, start=at_start, end=True)
        self.options, self.case, self.L, self.seed, self.species = options, case, L, seed, species

    def on_step(self, sim, state):
        """Write the checkpoint of the state (collective)."""
        step = state.step
        lay = sim.layout  # the global arrays are gathered to the writing rank 0 only
        body = lay.gather_bodies(state.y.reshape(-1, 7))
        lam, U = sim.warm_start()
        lam_g = lay.gather_blobs(lam)
        U_g = lay.gather_bodies(U)
        sols = sim.solutions()  # the same count and times on every rank
        guess_t = np.array([e[0] for e in sols]) if sols else None
        guess_lam = [lay.gather_blobs(e[1]) for e in sols] if sols else None
        guess_U = [lay.gather_bodies(e[2]) for e in sols] if sols else None
        if sols and sim.comm.rank == 0:
            guess_lam, guess_U = np.array(guess_lam), np.array(guess_U)
        history = sim.history()  # ab2's (F_{n-1}, dt_{n-1}), the same on every rank
        rhs_prev = None if history is None else lay.gather_bodies(history[0])
        dt_prev = None if history is None else history[1]
        self.guard.event.begin()
        self.guard.write(
            sim,
            lambda: rmbio.write_checkpoint(
                self.folder,
                dict(
                    step=step,
                    time=state.t,
                    dt=sim.dt,
                    ts_type=sim.ts_type,
                    options=self.options,
                    case=self.case,
                    n_bodies=lay.n_bodies,
                    L=self.L,
                    rng_state=json.dumps({"seed": self.seed}),
                    frames_written=self.guard.frames_before(step),
                    q=body[:, :3],
                    theta=body[:, 3:],
                    species=self.species,
                    lambda_guess=lam_g,
                    U_guess=U_g,
                    guess_t=guess_t,
                    guess_lambda=guess_lam,
                    guess_U=guess_U,
                    rhs_prev=rhs_prev,
                    dt_prev=dt_prev,
                    inputs=self.inputs,
                ),
            ),
        )
        if sim.failed is None:
            self.guard.last_checkpoint = step
        self.guard.event.end()


class Progress(Observer):
    """The observer that logs progress lines (stdout, rank 0).

    A progress line every `every` steps and at the end: time, time step, GMRES iterations
    per solve since the last line, wall milliseconds per step, the estimated seconds left.

    Parameters
    ----------
    t_s : float
        The time unit of the lines (simulation units).
    every : int
        A line at every step number divisible by it.
    """

    def __init__(self, t_s, every):
        self.t_s = t_s
        self.cadence = Cadence(steps=every, start=False, end=True)
        self.wall0 = time.time()
        self.mark = (0, 0)  # (solves, iterations) at the last line

    def on_start(self, sim):
        self.wall0 = time.time()
        self.mark = (sim.dynamics.n_solves, sim.dynamics.iterations)

    def on_step(self, sim, state):
        step, t = state.step, state.t
        wall = time.time() - self.wall0
        per = wall / max(step - sim.step0, 1)
        if sim.step_limited:
            left = max(sim.max_steps - step, 0) * per
        else:
            left = wall * max(sim.t_end - t, 0.0) / max(t - sim.time0, 1e-300)
        solves, iterations = sim.dynamics.n_solves, sim.dynamics.iterations
        its = (iterations - self.mark[1]) / max(solves - self.mark[0], 1)
        self.mark = (solves, iterations)
        _log.info(
            f"step {step:6d}  t/t_s {t / self.t_s:9.4f}  dt/t_s {sim.dt / self.t_s:.4g}  "
            f"GMRES its {its:5.1f}  {1e3 * per:8.1f} ms/step  ETA {left:7.1f} s"
        )


class SignalGuard(Observer):
    """The observer that ends the run cleanly on SIGTERM or SIGINT.

    SIGTERM/SIGINT end the run cleanly: the step in progress is finished, every rank agrees
    (a signal that reached any rank counts), and the run stops after that step, so its last
    ``on_step`` (the checkpointer's) sees ``sim.stopping``.

    The handler gives the signals back to their default action, so a second one (or mpirun's
    own SIGTERM to the remaining ranks when one exits non-zero) ends the process at once.

    Attributes
    ----------
    received : int or None
        The signal that stopped the run (SIGTERM on a rank that only heard of it).
    """

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self):
        self.received = None

    def on_start(self, sim):
        def handler(signum, frame):
            self.received = signum
            self.restore()

        for signum in self.SIGNALS:
            signal.signal(signum, handler)

    def wants_stop(self, sim):
        if sim.comm.allreduce(1 if self.received else 0):
            if not self.received:
                self.received = signal.SIGTERM
            return True
        return False

    def after_loop(self, sim):
        self.restore()

    @staticmethod
    def restore():
        """The default actions of SIGTERM and SIGINT."""
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
