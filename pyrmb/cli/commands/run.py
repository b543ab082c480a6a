"""python -m pyrmb run: a sedimentation run with PETSc TS, HDF5 frames, checkpoints, restart.

Thin driver (docs/architecture.md#the-run): the options are read into the library's calls,
``api.open_run`` (the run folder, the restart's checks), ``simulation.stop_criteria``, a
``simulation.Simulation`` and the observers of ``api.run_folder_observers`` (frames,
checkpoints), progress lines and the signal guard.  See docs/numerics.md#time-stepping and
docs/formats.md.
"""

import logging
import time

from pyrmb.api import open_run, run_folder_observers
from pyrmb.dynamics.cadence import Cadence
from pyrmb.dynamics.observers import Observer, Progress, SignalGuard
from pyrmb.dynamics.sedimentation import Sedimentation
from pyrmb.dynamics.simulation import Simulation, stop_criteria, ts_options
from pyrmb.errors import UserError
from pyrmb.io.run_folder import failure_message, run_options
from pyrmb.memory import before_setup
from pyrmb.option_text import format_options

_log = logging.getLogger(__name__)

#: Exit status of a run stopped by SIGTERM/SIGINT after its checkpoint.
EXIT_INTERRUPTED = 4


def main(app):
    """Run (or continue) the sedimentation run that the options describe."""
    before_setup(app.comm, app.config)  # memory check, set-up progress lines (docs/reliability.md)
    given = app.opts.getAll()
    system, restart, changed, app.config = open_run(app.comm, app.config, given)
    c = app.config  # a restart keeps its checkpoint's integrator and window (open_run)
    _log.info(f"# pyrmb run: {system.report}")
    refs = system.reference_speeds()
    t_s = 1.0 / refs[0][0]  # t_s = R / U0 with R = 1 (species 0)
    _log.info(
        f"# {system.conf.n_bodies} bodies ({system.case}), U0 = {refs[0][0]:.6g}, U_St = {refs[0][1]:.6g}, "
        f"t_s = {t_s:.6g}; {app.size} rank(s)"
    )
    sed = Sedimentation(
        system.problem, system.local(system.loads), system.box, c.psi0, c.steric_b, guess_order=c.guess_order
    )
    step0, t0 = (restart["step"], restart["time"]) if restart else (0, 0.0)
    t_end, max_steps = stop_criteria(
        t_end=c.t_end, steps=c.steps, dt=c.dt, t_s=t_s, step0=step0, time0=t0, new_dt="-rmb_dt" in changed
    )
    wall0 = time.time()
    stop = dict(t_end=t_end, max_steps=max_steps, integrator=c.integrator)
    if restart is not None:
        sim = Simulation.resume(sed, restart, c.dt * t_s, **stop)
    else:
        sim = Simulation(sed, system.conf.q, system.conf.theta, c.dt * t_s, **stop)
    text = format_options(run_options(app.opts.getAll(), c, ts_options(c.integrator)))
    folder = run_folder_observers(
        sim,
        system,
        c,
        refs,
        text,
        folder=c.output,
        frames=Cadence(steps=c.frame_every),
        checkpoints=dict(every=c.checkpoint_every, minutes=c.checkpoint_minutes),
        restart=restart,
        changed=changed,
    )
    signals = SignalGuard()
    progress = [] if c.quiet else [Progress(t_s, c.progress_every)]
    sim.add(UnusedOptionsWarning(app), *folder, *progress, signals)
    sim.run()
    if sim.failed is not None:
        raise UserError(failure_message(sim.failed))
    _log.info(
        f"# done: step {sim.step}, t = {sim.time / t_s:.6g} t_s, {sed.n_solves} solves, "
        f"{sed.iterations} GMRES iterations, wall {time.time() - wall0:.1f} s; output in {c.output}"
    )
    if signals.received:
        _log.info(
            f"pyrmb run: interrupted by signal {signals.received} at step {sim.step}; "
            f"checkpoint written, continue with -rmb_restart"
        )
        app.comm.Barrier()
        raise SystemExit(EXIT_INTERRUPTED)
    sim.destroy()
    system.destroy()
    return 0


class UnusedOptionsWarning(Observer):
    """After the first step's solves: warn about the options nothing used (``app.warn_unused``)."""

    def __init__(self, app):
        self.app, self.warned = app, False
        self.cadence = Cadence(steps=1, start=False)

    def on_step(self, sim, state):
        if not self.warned:
            self.app.warn_unused(final=False)
            self.warned = True
