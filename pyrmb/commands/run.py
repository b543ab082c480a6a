"""python -m pyrmb run: a sedimentation run with PETSc TS, HDF5 frames, checkpoints, restart.

Thin driver (docs/architecture.md#the-run): the options become the initial configuration, the
mobility problem and the dynamics, a ``simulation.Simulation`` with its stop criteria, and the
observers of ``pyrmb.observers`` (frames, checkpoints, progress, signals).  See
docs/numerics.md#time-stepping and docs/formats.md.
"""

import logging
import os
import time
import warnings


from .. import __version__
from ..dynamics import Sedimentation
from ..errors import UserError, WriteError, writing
from ..observers import Checkpointer, FrameWriter, Observer, Progress, SignalGuard, WriteGuard
from ..options import format_options, parse_options_string, restart_changes
from ..simulation import END_TIME_RTOL, Simulation, ts_defaults
from ..system import System
from .. import trajio

_log = logging.getLogger(__name__)

EXIT_INTERRUPTED = 4
#: Prefix of the run's TS options (-rmb_ts_type, ...).
TS_PREFIX = "rmb_"


def main(app):
    """Run (or continue) the sedimentation run that the options describe."""
    c = app.config
    system, restart, changed = starting_state(app)
    conf, box = system.conf, system.box
    refs = system.reference_speeds()
    U0 = refs[0][0]
    t_s = 1.0 / U0  # t_s = R / U0 with R = 1 (species 0)
    _log.info(
        f"# {conf.n_bodies} bodies ({system.case}), U0 = {U0:.6g}, U_St = {refs[0][1]:.6g}, t_s = {t_s:.6g}"
        f"; {app.size} rank(s)"
    )
    sed = Sedimentation(
        system.problem, system.local(system.loads), box, c.psi0, c.steric_b, guess_order=c.guess_order
    )
    step0, t0 = (restart["step"], restart["time"]) if restart else (0, 0.0)
    t_end, max_steps = stop_criteria(c, t_s, step0, t0, changed)
    wall0 = time.time()
    stop = dict(t_end=t_end, max_steps=max_steps, prefix=TS_PREFIX, integrator=c.integrator)
    sim = (
        Simulation.resume(sed, restart, c.dt * t_s, **stop)
        if restart is not None
        else Simulation(sed, conf.q, conf.theta, c.dt * t_s, **stop)
    )
    signals = SignalGuard()
    sim.add(*run_observers(app, sim, system, refs, t_s, restart, changed), signals)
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


def starting_state(app):
    """The run folder checked, the initial configuration or that of the checkpoint to continue.

    Parameters
    ----------
    app : App
        The command's context.

    Returns
    -------
    system : System
        The bodies at the start (the checkpoint's state and species for a restart), their
        box, case and problem (system.System).
    restart : dict or None
        The loaded checkpoint (trajio.load_checkpoint) of a restart.
    changed : dict
        {flag: [old, new]} of the numerics options a restart changes.
    """
    c = app.config
    restart = app.rank0(lambda: prepare_output(c.output, c.restart))
    if restart is not None and restart.get("note"):
        _log.warning(restart.pop("note"))
        restart = None
    system = System.from_config(app.comm, c)
    case = system.case
    changed = {}
    if restart is not None:
        if restart["case"] != case:
            raise UserError(
                f"-rmb_restart: the checkpoint in {c.output} is of case '{restart['case']}', "
                f"these options give '{case}' (shapes, body count, L and mobility must match)"
            )
        changed = check_restart_options(restart, run_options(app.opts.getAll(), c.integrator))
        system = system.with_state(restart["q"], restart["theta"], restart["species"])
        report = f"restart from {restart['path']} at step {restart['step']}"
        if changed:
            report += "; changed: " + ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
        system.report = report
    _log.info(f"# pyrmb run: {system.report}")
    return system, restart, changed


def run_observers(app, sim, system, refs, t_s, restart, changed):
    """The observers of a run, in their order.

    The observers of a run, in their order (docs/architecture.md#the-run): the unused-option
    warning, checkpoints, progress lines (unless -rmb_quiet), frames.

    Parameters
    ----------
    app : App
        The command's context.
    sim : Simulation
        The run (its TS set up: the scheme is recorded).
    system : System
        The bodies at the start, their box side L, volume fraction and case.
    refs : list of (float, float)
        (U0, U_St) per species (system.reference_speeds).
    t_s : float
        The time unit (simulation units).
    restart, changed : dict or None, dict
        The checkpoint of a restart and the numerics options it changes (starting_state).

    Returns
    -------
    list of Observer
    """
    c = app.config
    text = format_options(run_options(app.opts.getAll(), c.integrator))  # with what make_problem added
    conf, L, case, box = system.conf, system.L, system.case, system.box
    guard = WriteGuard(app.comm, last_checkpoint=restart["step"] if restart else None)
    attrs = dict(
        code_version=__version__,
        n_ranks=app.size,
        L=box,
        phi=system.phi,
        eta=c.eta,
        gravity=-c.force[2],
        force=c.force,
        torque=c.torque,
        U0=refs[0][0],
        U_St=refs[0][1],
        options=text,
        seed=c.seed,
        dt=c.dt * t_s,
        ts_type=sim.ts_type,
        mobility=c.mobility,
        case=case,
        t_s=t_s,
        box_L=L,
    )
    shapes = [
        dict(name=s.name, a=s.a, volume=s.volume, U0=u0, U_St=ust, r_ref=s.r_ref)
        for s, (u0, ust) in zip(conf.shapes, refs)
    ]
    resume = (
        None
        if restart is None
        else dict(
            frames=restart["frames_written"], step=restart["step"], time=restart["time"], changed=changed
        )
    )
    frames = FrameWriter(
        os.path.join(c.output, trajio.TRAJECTORY_NAME),
        attrs,
        shapes,
        conf.species,
        c.frame_every,
        guard,
        text,
        resume,
    )
    checkpoints = Checkpointer(
        c.output,
        guard,
        frames,
        c.checkpoint_every,
        c.checkpoint_minutes,
        restart is None,
        text,
        case,
        L,
        c.seed,
        conf.species,
    )
    progress = [] if c.quiet else [Progress(t_s, c.progress_every)]
    # frames after progress: a frame's solve counts in the GMRES figures of the next step
    return [UnusedOptionsWarning(app), checkpoints, *progress, frames]


class UnusedOptionsWarning(Observer):
    """After the first step's solves: warn about the options nothing used (``app.warn_unused``)."""

    def __init__(self, app):
        self.app = app

    def on_step(self, sim, step, t, y):
        if step == sim.step0 + 1:
            self.app.warn_unused(final=False)


def stop_criteria(c, t_s, step0, t0, changed):
    """End time and step limit of the TS from -rmb_t_end, -rmb_steps and -rmb_dt.

    Parameters
    ----------
    c : Config
        The run's options.
    t_s : float
        The time unit (simulation units).
    step0, t0 : int, float
        Step and time of the start (a checkpoint's for a restart).
    changed : dict
        Numerics options a restart changes (check_restart_options).

    Returns
    -------
    t_end : float
        End time (simulation units): -rmb_t_end t_s, else the time of -rmb_steps steps of dt
        (for a restart with a new -rmb_dt: the steps left, of the new dt).
    max_steps : int or None
        The absolute step limit (-rmb_steps); None for a run to an end time (adaptive steps
        may be many).
    """
    if c.t_end > 0 and c.t_end * t_s <= t0 * (1 + END_TIME_RTOL):
        raise UserError(f"-rmb_t_end {c.t_end}: the run is already at t = {t0 / t_s:.6g} t_s")
    if c.t_end > 0:
        return c.t_end * t_s, None
    if "-rmb_dt" in changed:  # -rmb_steps counts steps of the new dt
        return t0 + max(c.steps - step0, 0) * c.dt * t_s, max(c.steps, step0)
    return c.steps * c.dt * t_s, max(c.steps, step0)


def run_options(given, integrator="rk2a"):
    """The run's options as its files record them.

    The run's options as its files record them: the options given, and the TS defaults
    of the integrator (simulation.ts_defaults, set on the TS in code) that were not.

    Parameters
    ----------
    given : dict
        {name: value} of the PETSc options database (names without '-').
    integrator : str
        -rmb_integrator (rk2a or ab2).

    Returns
    -------
    dict
        {name: value}, the TS defaults under the prefix of the run's TS.
    """
    return {**{TS_PREFIX + k: v for k, v in ts_defaults(integrator).items()}, **given}


def failure_message(failure):
    """The error line of a failed write (observers.WriteFailure), with the step to continue from."""
    last = (
        f"the last good checkpoint is at step {failure.last_checkpoint} (continue with "
        "-rmb_restart once the cause is fixed)"
        if failure.last_checkpoint is not None
        else "no checkpoint was written"
    )
    return f"{failure.error}; {last}"


def prepare_output(out, restart):
    """Check the run folder before a run (rank 0).

    Check the run folder (rank 0).  Returns the checkpoint to continue (restart), None (a
    fresh run in a folder without run files) or {'note': ...} (a fresh run replacing the files
    of a run that has no loadable checkpoint).  UserError if the folder cannot be written, or
    holds a run that a fresh start would overwrite, or a restart finds nothing to continue.
    """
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
            raise UserError(
                f"{exc}; run without -rmb_restart to start afresh (the files "
                f"{', '.join(files)} are then kept as *{trajio.PARTIAL}<k>)"
            ) from None
    if not files:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ck = trajio.load_checkpoint(out)
    except UserError as exc:
        with writing(out):
            k = trajio.set_aside(out, files)
        return {
            "note": f"-rmb_output {out}: the run there has no loadable checkpoint ({exc}); "
            f"starting afresh, its files {', '.join(files)} kept as *{trajio.PARTIAL}{k}"
        }
    raise UserError(
        f"-rmb_output {out}: holds a run already ({', '.join(files)}; last checkpoint "
        f"at step {ck['step']}): continue it with -rmb_restart, or choose another "
        "folder; nothing was overwritten"
    )


def check_restart_options(restart, options):
    """The numerics options a restart changes.

    {flag: [old, new]} of the numerics options a restart changes; UserError naming every
    changed physics option with its old and new value.
    """
    physics, numerics = restart_changes(parse_options_string(restart["options"]), options)
    if physics:
        raise UserError(
            "-rmb_restart: these options change the physics of the run in "
            f"{os.path.dirname(restart['path'])}: "
            + "; ".join(f"{k} {a} in the checkpoint, {b} now" for k, a, b in physics)
            + " (start a new run to change them)"
        )
    return {k: [a, b] for k, a, b in numerics}
