"""python -m pyrmb run: a sedimentation run with PETSc TS, HDF5 frames, checkpoints, restart.

Thin driver: initial configuration -> mobility problem -> Sedimentation callbacks -> TS ->
RunOutput monitor.  See docs/numerics.md#time-stepping and docs/formats.md.
"""
import dataclasses
import json
import os
import signal
import time
import warnings

import numpy as np
from petsc4py import PETSc

from .. import __version__
from ..dynamics import Sedimentation, pack_state
from ..errors import UserError, WriteError, writing
from ..initial import initial_configuration
from ..options import parse_options_string, restart_changes
from ..system import external_loads, reference_speeds, make_problem
from .. import trajio

#: Defaults of the time stepper (overridden by -rmb_ts_* options): rk 2a, fixed step.
TS_DEFAULTS = {"ts_type": "rk", "ts_rk_type": "2a", "ts_adapt_type": "none",
               "ts_exact_final_time": "matchstep"}
EXIT_INTERRUPTED = 4
#: Step limit of a run that ends at -rmb_t_end (the end time stops it, not the step count).
MAX_STEPS_WITH_END_TIME = 10**9


def case_string(shapes, counts, L, mobility):
    kinds = "+".join(f"{s.name}:{c}" for s, c in zip(shapes, counts))
    return f"{kinds} L={L:.6g} mobility={mobility}"


def main(app):
    c = app.config
    opts = PETSc.Options()
    for k, v in TS_DEFAULTS.items():
        if not opts.hasName("rmb_" + k):
            opts.setValue("rmb_" + k, v)
    out = c.output
    restart = app.rank0(lambda: prepare_output(out, c.restart))
    if restart is not None and restart.get("note"):
        app.warn(restart.pop("note"))
        restart = None
    conf, L, report = initial_configuration(c)
    counts = np.bincount(conf.species, minlength=len(conf.shapes))
    case = case_string(conf.shapes, counts, L, c.mobility)
    changed = {}
    if restart is not None:
        if restart["case"] != case:
            raise UserError(f"-rmb_restart: the checkpoint in {out} is of case '{restart['case']}', "
                            f"these options give '{case}' (shapes, body count, L and mobility must match)")
        changed = check_restart_options(restart, app.opts.getAll())
        conf = dataclasses.replace(conf, q=np.asarray(restart["q"]), theta=np.asarray(restart["theta"]),
                                   species=np.asarray(restart["species"]))
        report = f"restart from {restart['path']} at step {restart['step']}"
        if changed:
            report += "; changed: " + ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
    app.say(f"# pyrmb run: {report}")
    box = L if c.mobility == "periodic" else 0.0
    refs = reference_speeds(c, conf.shapes, box)
    U0 = refs[0][0]
    t_s = 1.0 / U0                       # t_s = R / U0 with R = 1 (species 0)
    app.say(f"# {conf.n_bodies} bodies ({case}), U0 = {U0:.6g}, U_St = {refs[0][1]:.6g}, t_s = {t_s:.6g}"
            f"; {app.size} rank(s)")
    problem = make_problem(app.comm, c, conf.shapes, conf.species, box, q=conf.q, theta=conf.theta)
    lay = problem.layout
    loads = external_loads(c, conf.n_bodies, conf.loads, conf.shapes, conf.species)
    sed = Sedimentation(problem, lay.local(loads), box, c.psi0, c.steric_b)

    ts = PETSc.TS().create(comm=problem.comm)
    ts.setOptionsPrefix("rmb_")
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    Y = PETSc.Vec().createMPI((7 * lay.n_local_bodies, 7 * lay.n_bodies), comm=problem.comm)
    Y.getArray()[:] = pack_state(lay.local(conf.q), lay.local(conf.theta))
    ts.setRHSFunction(sed.rhs, Y.duplicate())
    writer = RunOutput(app, sed, conf, out, case, L, box, refs, t_s, restart, changed)

    def post_step(ts):
        sed.post_step(ts)
        writer.post_step(ts)
    ts.setPostStep(post_step)
    ts.setTimeStep(c.dt * t_s)
    step0, t0 = (restart["step"], restart["time"]) if restart else (0, 0.0)
    if c.t_end > 0 and c.t_end * t_s <= t0 * (1 + 1e-12):
        raise UserError(f"-rmb_t_end {c.t_end}: the run is already at t = {t0 / t_s:.6g} t_s")
    t_end = c.t_end * t_s if c.t_end > 0 else (c.steps * c.dt * t_s)
    if c.t_end <= 0 and "-rmb_dt" in changed:       # -rmb_steps counts steps of the new dt
        t_end = t0 + max(c.steps - step0, 0) * c.dt * t_s
    ts.setMaxTime(t_end)
    # TS max_steps is absolute; with an end time the time decides (adaptive steps may be many)
    ts.setMaxSteps(max(c.steps, step0) if c.t_end <= 0 else MAX_STEPS_WITH_END_TIME)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setTime(t0)
    ts.setStepNumber(step0)
    ts.setFromOptions()
    if restart is not None and restart.get("lambda_guess") is not None:
        writer.restore_guess(problem, restart)
    sed.on_rhs = writer.on_rhs
    ts.setMonitor(writer.monitor)
    writer.install_signals()
    stage = PETSc.Log.Stage("rmb_time_stepping")
    stage.push()
    try:
        ts.solve(Y)
    finally:
        stage.pop()
        writer.restore_signals()
    writer.finish(ts, Y)
    if writer.failed:
        raise UserError(writer.failed)
    if writer.interrupted:
        raise_interrupt(app, writer)
    problem.destroy()
    return 0


def raise_interrupt(app, writer):
    app.say(f"pyrmb run: interrupted by signal {writer.interrupted} at step {writer.last_step}; "
            f"checkpoint written, continue with -rmb_restart")
    app.comm.Barrier()
    raise SystemExit(EXIT_INTERRUPTED)


def prepare_output(out, restart):
    """Check the run folder (rank 0).  Returns the checkpoint to continue (restart), None (a
    fresh run in a folder without run files) or {'note': ...} (a fresh run replacing the files
    of a run that has no loadable checkpoint).  UserError if the folder cannot be written, or
    holds a run that a fresh start would overwrite, or a restart finds nothing to continue."""
    probe = os.path.join(out, ".pyrmb_write_test")
    try:
        os.makedirs(out, exist_ok=True)
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as exc:
        err = WriteError(getattr(exc, "filename", None) or out, exc)
        raise UserError(f"{err} (-rmb_output)") from None
    files = trajio.run_files(out)
    if restart:
        try:
            return trajio.load_checkpoint(out)
        except UserError as exc:
            if not files:
                raise
            raise UserError(f"{exc}; run without -rmb_restart to start afresh (the files "
                            f"{', '.join(files)} are then kept as *{trajio.PARTIAL}<k>)") from None
    if not files:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ck = trajio.load_checkpoint(out)
    except UserError as exc:
        with writing(out):
            k = trajio.set_aside(out, files)
        return {"note": f"-rmb_output {out}: the run there has no loadable checkpoint ({exc}); "
                        f"starting afresh, its files {', '.join(files)} kept as *{trajio.PARTIAL}{k}"}
    raise UserError(f"-rmb_output {out}: holds a run already ({', '.join(files)}; last checkpoint "
                    f"at step {ck['step']}): continue it with -rmb_restart, or choose another "
                    "folder; nothing was overwritten")


def check_restart_options(restart, options):
    """{flag: [old, new]} of the numerics options a restart changes; UserError naming every
    changed physics option with its old and new value."""
    physics, numerics = restart_changes(parse_options_string(restart["options"]), options)
    if physics:
        raise UserError("-rmb_restart: these options change the physics of the run in "
                        f"{os.path.dirname(restart['path'])}: "
                        + "; ".join(f"{k} {a} in the checkpoint, {b} now" for k, a, b in physics)
                        + " (start a new run to change them)")
    return {k: [a, b] for k, a, b in numerics}


class RunOutput:
    """Frames, checkpoints and progress of a run: the TS monitor (rank 0 writes)."""

    def __init__(self, app, sed, conf, out, case, L, box, refs, t_s, restart, changed):
        self.app, self.sed, self.layout, self.c = app, sed, sed.layout, app.config
        self.out, self.t_s = out, t_s
        self.pending = None
        self.interrupted = None
        self.failed = None              # the error line of a failed write (all ranks)
        self.fresh = restart is None
        self.last_checkpoint = restart["step"] if restart else None
        self.stop_requested = False
        self.last_step = 0
        self.wall_last_ckpt = time.time()
        self.t_start = time.time()
        self.step_start = restart["step"] if restart else 0
        self.t_first = restart["time"] if restart else 0.0
        self.progress_mark = (0, 0)     # (solves, iterations) of sed at the last progress line
        self.species = conf.species
        self.case, self.L = case, L
        self.writer = None
        self.event_io = PETSc.Log.Event("rmb_io")
        path = os.path.join(out, trajio.TRAJECTORY_NAME)

        def open_writer():
            with writing(path):
                if restart is not None:
                    w = trajio.TrajectoryWriter.reopen(path, truncate_to_frames=restart["frames_written"])
                    w.add_segment(restart["step"], restart["time"], app.options_string(), changed)
                    return w
                attrs = dict(code_version=__version__, n_ranks=app.size, L=box, phi=_phi(conf, L), eta=self.c.eta,
                             gravity=-self.c.force[2], force=self.c.force, torque=self.c.torque,
                             U0=refs[0][0], U_St=refs[0][1],
                             options=app.options_string(), seed=self.c.seed, dt=self.c.dt * t_s,
                             ts_type=PETSc.Options().getString("rmb_ts_type", "rk"),
                             mobility=self.c.mobility, case=case, t_s=t_s, box_L=L)
                shapes = [dict(name=s.name, a=s.a, volume=s.volume, U0=u0, U_St=ust, r_ref=s.r_ref)
                          for s, (u0, ust) in zip(conf.shapes, refs)]
                w = trajio.TrajectoryWriter(path, attrs, shapes, conf.species)
                w.add_segment(0, 0.0, app.options_string())
                return w
        self.writer = app.rank0(open_writer, broadcast=False)

    def _io(self, fn):
        """fn() on rank 0 (the writer); a failed write is known to every rank afterwards
        (self.failed: the error line, with the step of the last good checkpoint)."""
        problem = None
        if self.writer is not None and not self.failed:
            try:
                fn()
                WriteError.take_pending()        # a failure HDF5 could only report meanwhile
            except WriteError as exc:
                last = (f"the last good checkpoint is at step {self.last_checkpoint} (continue with "
                        "-rmb_restart once the cause is fixed)" if self.last_checkpoint is not None
                        else "no checkpoint was written")
                problem = f"{exc}; {last}"
        problem = self.app.comm.bcast(problem)
        if problem and not self.failed:
            self.failed = problem

    def install_signals(self):
        """First SIGTERM/SIGINT: finish the step, checkpoint, stop.  The handler then gives the
        signals back to the default action, so a second one (or mpirun's own SIGTERM to the
        remaining ranks when one exits non-zero) ends the process at once."""
        def handler(signum, frame):
            self.interrupted = signum
            self.restore_signals()
        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGINT, handler)

    @staticmethod
    def restore_signals():
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)

    # -------------------------------------------------------------- frames
    def monitor(self, ts, step, t, Y):
        if self.failed:
            return
        self.last_step = step
        y = Y.getArray(readonly=True).copy()
        if step % self.c.frame_every == 0:
            self.pending = (step, t, y)
        if step == self.step_start + 1:
            self.app.warn_unused(final=False)     # after the first step's solves
        stop = self.stop_requested
        due = step > self.step_start and (step % self.c.checkpoint_every == 0
                                          or time.time() - self.wall_last_ckpt > 60 * self.c.checkpoint_minutes)
        due = self.app.comm.bcast(due or (self.fresh and step == 0))   # step 0: restartable at once
        final = step >= ts.getMaxSteps() or t >= ts.getMaxTime() * (1 - 1e-12)
        if due or stop or final:
            self.checkpoint(ts, step, t, y)
        if step > self.step_start and (step % self.c.progress_every == 0 or final) and not self.c.quiet:
            self.progress(ts, step, t)

    def post_step(self, ts):
        """All ranks agree on a signal received by any of them; the TS stops after this step
        (a reason set here ends TSSolve; its final monitor call writes the checkpoint)."""
        if self.failed:
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
            return
        if self.app.comm.allreduce(1 if self.interrupted else 0):
            self.stop_requested = True
            if not self.interrupted:
                self.interrupted = signal.SIGTERM
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)

    def on_rhs(self, t, y, U):
        if self.pending is not None and self.pending[1] == t and np.array_equal(self.pending[2], y):
            self.write_frame(U)

    def write_frame(self, U):
        step, t, y = self.pending
        self.pending = None
        lay = self.layout
        state = lay.allgather_bodies(np.asarray(y).reshape(-1, 7))
        Ug = lay.allgather_bodies(U)
        last = self.sed.problem.last

        def append():
            with writing(self.writer.path):
                self.writer.append(step, t, state[:, :3], state[:, 3:], Ug[:, :3], Ug[:, 3:],
                                   last["iterations"], last["residual"])
                self.writer.flush()
        self.event_io.begin()
        self._io(append)
        self.event_io.end()

    def finish(self, ts, Y):
        if not self.failed and self.pending is not None and self.pending[0] == ts.getStepNumber():
            U, _ = self.sed.velocities(self.pending[2])   # velocities of the final frame
            self.write_frame(U)

        def close():
            with writing(self.writer.path):
                self.writer.close()
        self._io(close)
        if self.failed:     # the file stays open: HDF5 can crash closing a file it failed to write
            return
        self.app.say(f"# done: step {ts.getStepNumber()}, t = {ts.getTime() / self.t_s:.6g} t_s, "
                     f"{self.sed.n_solves} solves, {self.sed.iterations} GMRES iterations, "
                     f"wall {time.time() - self.t_start:.1f} s; output in {self.out}")

    # -------------------------------------------------------------- checkpoints
    def checkpoint(self, ts, step, t, y):
        lay = self.layout
        state = lay.allgather_bodies(y.reshape(-1, 7))
        x = self.sed.problem.x
        lam, U = self.sed.problem.split(x, readonly=True)
        lam_g = lay.allgather_blobs(lam)
        U_g = lay.allgather_bodies(U)
        self.event_io.begin()
        self._io(lambda: trajio.write_checkpoint(self.out, dict(
            step=step, time=t, dt=ts.getTimeStep(), ts_type=ts.getType(), options=self.app.options_string(),
            case=self.case, n_bodies=lay.n_bodies, L=self.L, rng_state=json.dumps({"seed": self.c.seed}),
            frames_written=self.writer.n_frames, q=state[:, :3], theta=state[:, 3:], species=self.species,
            lambda_guess=lam_g, U_guess=U_g)))
        if not self.failed:
            self.last_checkpoint = step
        self.wall_last_ckpt = time.time()
        self.event_io.end()

    def restore_guess(self, problem, restart):
        lay = problem.layout
        lam, U = problem.split(problem.x)
        i0, i1 = lay.blob_range
        b0, b1 = lay.body_range
        lam[:] = np.asarray(restart["lambda_guess"]).reshape(-1, 3)[i0:i1]
        U[:] = np.asarray(restart["U_guess"]).reshape(-1, 6)[b0:b1]

    # -------------------------------------------------------------- progress
    def progress(self, ts, step, t):
        wall = time.time() - self.t_start
        done = step - self.step_start
        per = wall / max(done, 1)
        if ts.getMaxSteps() < MAX_STEPS_WITH_END_TIME:
            left = max(ts.getMaxSteps() - step, 0) * per
        else:
            left = wall * max(ts.getMaxTime() - t, 0.0) / max(t - self.t_first, 1e-300)
        solves, iterations = self.sed.n_solves, self.sed.iterations
        its = (iterations - self.progress_mark[1]) / max(solves - self.progress_mark[0], 1)
        self.progress_mark = (solves, iterations)
        self.app.say(f"step {step:6d}  t/t_s {t / self.t_s:9.4f}  dt/t_s {ts.getTimeStep() / self.t_s:.4g}  "
                     f"GMRES its {its:5.1f}  {1e3 * per:8.1f} ms/step  ETA {left:7.1f} s")


def _phi(conf, L):
    """Volume fraction M V / L^3 (0 in unbounded fluid)."""
    vol = sum(conf.shapes[s].volume for s in conf.species)
    return vol / L**3 if L > 0 else 0.0
