"""python -m pyrmb run: a sedimentation run with PETSc TS, HDF5 frames, checkpoints, restart.

Thin driver (docs/architecture.md#the-run): the options become the initial configuration, the
mobility problem and the dynamics, a ``simulation.Simulation`` with its stop criteria, and the
observers of ``pyrmb.observers`` (frames, checkpoints, progress, signals).  See
docs/numerics.md#time-stepping and docs/formats.md.
"""

import atexit
import dataclasses
import json
import logging
import os
import time
import warnings


from ..dynamics import Sedimentation
from ..errors import UserError, WriteError, writing
from ..api import trajectory_record
from ..inputs import changed_inputs, run_inputs
from ..memory import before_setup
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
    system, restart, changed = starting_state(app)
    c = app.config  # a restart keeps its checkpoint's integrator and window (starting_state)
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
    before_setup(app.comm, c)  # memory check, set-up progress lines (docs/reliability.md)
    restart = app.rank0(lambda: prepare_output(c.output, c.restart))
    if restart is not None and restart.get("note"):
        _log.warning(restart.pop("note"))
        restart = None
    kept = {} if restart is None else kept_numerics(restart, app.opts.getAll(), c)
    if kept:
        app.config = c = dataclasses.replace(c, **kept)
    system = System.from_config(app.comm, c)
    case = system.case
    changed = {}
    if restart is not None:
        if restart["case"] != case:
            raise UserError(
                f"-rmb_restart: the checkpoint in {c.output} is of case '{restart['case']}', "
                f"these options give '{case}' (shapes, body count, L and mobility must match)"
            )
        changed = check_restart_options(restart, run_options(app.opts.getAll(), c))
        edited = app.rank0(lambda: changed_inputs(restart.get("inputs"), run_inputs(system.shapes, c.config)))
        if edited:
            raise UserError(
                f"-rmb_restart: the run in {c.output} was defined by other files: "
                + "; ".join(edited)
                + " (start a new run to change them)"
            )
        system = system.with_state(restart["q"], restart["theta"], restart["species"])
        report = f"restart from {restart['path']} at step {restart['step']}"
        if changed:
            report += "; changed: " + ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
        if kept:
            report += "; kept from the checkpoint (not given): " + ", ".join(
                f"-rmb_{k} {v}" for k, v in kept.items()
            )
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
    text = format_options(run_options(app.opts.getAll(), c))  # with what make_problem added
    conf, L, case = system.conf, system.L, system.case
    guard = WriteGuard(app.comm, last_checkpoint=restart["step"] if restart else None)
    inputs = app.rank0(lambda: json.dumps(run_inputs(conf.shapes, c.config), sort_keys=True))
    attrs, shapes = trajectory_record(system, c, refs, text, c.dt * t_s, sim.ts_type, app.size, inputs)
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
        inputs=attrs["inputs"],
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
    if step0 > 0 and c.steps <= step0:
        raise UserError(
            f"-rmb_steps {c.steps}: the run is already at step {step0} (-rmb_steps counts from the "
            "run's start; give a larger value or -rmb_t_end)"
        )
    if "-rmb_dt" in changed:  # -rmb_steps counts steps of the new dt
        return t0 + max(c.steps - step0, 0) * c.dt * t_s, max(c.steps, step0)
    return c.steps * c.dt * t_s, max(c.steps, step0)


#: Numerics a restart keeps from its checkpoint unless the options give them, with the value
#: that a checkpoint which does not name them ran with (the defaults when it was written):
#: their defaults may change, a run's statistics must not (docs/formats.md#run-segments-reference-speeds-and-restart-rules).
KEPT_NUMERICS = {"integrator": "rk2a", "ewald_window": "gaussian"}


def kept_numerics(restart, given, config):
    """The integrator and window of a checkpoint that a restart keeps.

    Parameters
    ----------
    restart : dict
        The checkpoint (its ``options`` string).
    given : dict
        {name: value} of the options given to the restart.
    config : Config
        The restart's options.

    Returns
    -------
    dict
        {name: value} of each of ``KEPT_NUMERICS`` not given to the restart whose checkpoint
        value (or, unnamed there, its ``KEPT_NUMERICS`` value) differs from ``config``.
    """
    old = parse_options_string(restart["options"])
    kept = {}
    for name, unnamed in KEPT_NUMERICS.items():
        if "rmb_" + name in given:
            continue
        value = old.get("rmb_" + name, unnamed)
        if value != getattr(config, name):
            kept[name] = value
    return kept


def run_options(given, config):
    """The run's options as its files record them.

    The options given, the TS defaults of the integrator (simulation.ts_defaults, set on the
    TS in code) that were not, and the integrator and window the run uses (``KEPT_NUMERICS``),
    named even when they were not given, so that the record does not depend on the defaults.

    Parameters
    ----------
    given : dict
        {name: value} of the PETSc options database (names without '-').
    config : Config
        The run's options (for a restart, with what it keeps from its checkpoint).

    Returns
    -------
    dict
        {name: value}, the TS defaults under the prefix of the run's TS.
    """
    ts = {TS_PREFIX + k: v for k, v in ts_defaults(config.integrator).items()}
    kept = {"rmb_" + name: str(getattr(config, name)) for name in KEPT_NUMERICS}
    return {**ts, **given, **kept}


def failure_message(failure):
    """The error line of a failed write (observers.WriteFailure), with the step to continue from."""
    last = (
        f"the last good checkpoint is at step {failure.last_checkpoint} (continue with "
        "-rmb_restart once the cause is fixed)"
        if failure.last_checkpoint is not None
        else "no checkpoint was written"
    )
    return f"{failure.error}; {last}"


def make_output_folder(out):
    """Create the run folder `out` and check that a file can be written there (rank 0).

    The folders this creates are removed again at the exit of the process if they are still
    empty then: a run whose input checks fail leaves nothing behind.

    Parameters
    ----------
    out : str
        -rmb_output.

    Raises
    ------
    UserError
        ``cannot write PATH: REASON (-rmb_output)``.
    """
    missing, above = [], os.path.abspath(out)
    while not os.path.lexists(above):
        missing.append(above)
        above = os.path.dirname(above)
    probe = os.path.join(out, ".pyrmb_write_test")
    try:
        os.makedirs(out, exist_ok=True)
        if missing:
            atexit.register(_remove_if_empty, missing)
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as exc:
        err = WriteError(getattr(exc, "filename", None) or out, exc)
        raise UserError(f"{err} (-rmb_output)") from None


def _remove_if_empty(folders):
    """Remove the folders (innermost first) while they are empty."""
    for folder in folders:
        try:
            os.rmdir(folder)
        except OSError:  # not empty (the run wrote into it), or gone
            return


def prepare_output(out, restart):
    """Check the run folder before a run (rank 0).

    Check the run folder (rank 0).  Returns the checkpoint to continue (restart), None (a
    fresh run in a folder without run files) or {'note': ...} (a fresh run replacing the files
    of a run that has no loadable checkpoint).  UserError if the folder cannot be written, or
    holds a run that a fresh start would overwrite, or a restart finds nothing to continue.
    """
    if restart and not os.path.isdir(out):
        raise UserError(f"-rmb_restart: -rmb_output {out} is no folder, so there is no run to continue")
    make_output_folder(out)
    files = trajio.run_files(out)
    if restart:
        try:
            ck = trajio.load_checkpoint(out)
        except UserError as exc:
            if not files:
                raise
            raise UserError(
                f"{exc}; run without -rmb_restart to start afresh (the files "
                f"{', '.join(files)} are then kept as *{trajio.PARTIAL}<k>)"
            ) from None
        try:
            trajio.check_continuable(
                os.path.join(out, trajio.TRAJECTORY_NAME), ck["frames_written"], ck["step"]
            )
        except UserError as exc:
            raise UserError(
                f"-rmb_restart: cannot continue the trajectory of the checkpoint at step {ck['step']} "
                f"({exc}); nothing was written: the folder is kept as it is, start afresh in "
                "another folder"
            ) from None
        return ck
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
