"""The Python API: build a system, a simulation and its observers, then run (docs/usage.md#python).

::

    import pyrmb
    system = pyrmb.System.periodic({"sphere42": 8}, phi=0.1, seed=1, ewald_tol=1e-3)
    sim = pyrmb.Simulation(system, dt=0.2)                  # dt in t_s
    sim.observe(pyrmb.io.Trajectory("out/api"), every=1.0)  # a frame every 1 t_s
    sim.run(t_end=4.0)                                      # to t = 4 t_s
    print(pyrmb.analysis.summary("out/api"))

No PETSc options are needed: every parameter is an explicit keyword with its unit.  Units are
those of the paper (docs/conventions.md): lengths in R (the body radius, R = 1), times in
t_s = R / U0 (U0 the settling speed of one body of the first species alone in the box), the
viscosity eta and the force per body |F| (1 by default) set the code's time unit.  The run's
options are recorded in its files as the equivalent ``-rmb_*`` options, so that
``python -m pyrmb run ... -rmb_restart`` can continue a run made here (docs/formats.md).
The PETSc objects (the TS, the mobility KSP/PC) still read their prefixed options
(``-dyn_ts_*``, ``-mob_*``) if any are set, after the defaults set in code.

The run-folder functions (``open_run``, ``run_folder_observers``, ``trajectory_record``) are
those of ``python -m pyrmb run`` too: the command line only reads its options into them.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os

import numpy as np

from pyrmb import __version__
from pyrmb.errors import UserError, rank0_call
from pyrmb.option_text import format_options
from pyrmb.options import read_config

__all__ = [
    "System",
    "Simulation",
    "Trajectory",
    "Scheduled",
    "open_run",
    "run_folder_observers",
    "trajectory_record",
]

_log = logging.getLogger(__name__)


def _text(value) -> str:
    """An option value as the text of its ``-rmb_*`` option (vectors comma-separated)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list, np.ndarray)):
        return ",".join(repr(float(v)) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


class System:
    """Rigid bodies in a box, their loads and their mobility: what a :class:`Simulation` moves.

    Build it with :meth:`periodic` (a triply periodic box, the paper's set-up) or :meth:`free`
    (unbounded fluid).  The initial configuration is the equilibrium hard-particle Monte Carlo
    of the given volume fraction and seed (docs/numerics.md), exactly as ``python -m pyrmb run``
    makes it for the same options.

    Parameters
    ----------
    species : dict of {str: int}
        Bodies per shape: a built-in shape (``sphere42``, ``cube125``, ...) or a vertex file.
    mobility : {'periodic', 'free'}
        The fluid: a periodic box of side L, or unbounded.
    phi : float
        Solid volume fraction (of the box; for ``free`` the box of the Monte Carlo).
    seed : int
        Seed of the Monte Carlo initial configuration.
    psi0 : float
        Strength of the steric repulsion, in units of |F| (docs/numerics.md).
    steric_b : float
        Range of the steric repulsion, in units of the blob radius a.
    ewald_tol : float
        Relative tolerance of the periodic mobility product (``-rmb_ewald_tol``).
    ewald_window : {'gaussian', 'es'}
        Spreading window of the periodic mobility.
    force : sequence of 3 float
        External force on every body (code units; |F| sets the time unit).
    eta : float
        Viscosity.
    comm : mpi4py communicator, optional
        The ranks the bodies are laid out on (default: ``MPI.COMM_WORLD``).

    Attributes
    ----------
    options : dict
        The equivalent ``-rmb_*`` options {name without '-': value text}.
    """

    def __init__(
        self,
        species: dict,
        *,
        mobility: str,
        phi: float,
        seed: int = 1,
        psi0: float = 0.011,
        steric_b: float = 0.1,
        ewald_tol: float = 1e-4,
        ewald_window: str = "gaussian",
        force=(0.0, 0.0, -1.0),
        eta: float = 1.0,
        comm=None,
    ):
        from mpi4py import MPI

        from pyrmb.dynamics.system import System as _System

        if not species:
            raise ValueError("System: species is empty (give {shape: count})")
        self.options = {
            "rmb_shapes": ",".join(f"{name}:{int(n)}" for name, n in species.items()),
            "rmb_mobility": mobility,
            "rmb_phi": _text(float(phi)),
            "rmb_seed": _text(int(seed)),
            "rmb_psi0": _text(float(psi0)),
            "rmb_steric_b": _text(float(steric_b)),
            "rmb_ewald_tol": _text(float(ewald_tol)),
            "rmb_ewald_window": ewald_window,
            "rmb_force": _text(force),
            "rmb_eta": _text(float(eta)),
        }
        self.config = read_config(self.options)
        self.comm = MPI.COMM_WORLD if comm is None else comm
        self._system = _System.from_config(self.comm, self.config)
        self._refs = None

    @classmethod
    def periodic(cls, species: dict, **kw) -> "System":
        """Bodies in a triply periodic box (the paper's set-up); keywords of :class:`System`."""
        return cls(species, mobility="periodic", **kw)

    @classmethod
    def free(cls, species: dict, **kw) -> "System":
        """Bodies in unbounded fluid; keywords of :class:`System`."""
        return cls(species, mobility="free", **kw)

    @property
    def n_bodies(self) -> int:
        """The number of bodies M."""
        return self._system.n_bodies

    @property
    def L(self) -> float:
        """Side of the box, in units of R."""
        return self._system.L

    @property
    def phi(self) -> float:
        """Solid volume fraction of the box."""
        return self._system.phi

    @property
    def case(self) -> str:
        """Shapes, counts, box and mobility: what a restart must match."""
        return self._system.case

    @property
    def q(self) -> np.ndarray:
        """Body centres at the start, shape (M, 3), in units of R (a copy)."""
        return np.array(self._system.conf.q)

    @property
    def theta(self) -> np.ndarray:
        """Body orientations at the start as unit quaternions (w, x, y, z), shape (M, 4)."""
        return np.array(self._system.conf.theta)

    def reference_speeds(self) -> list:
        """(U0, U_St) per species, code units: alone in the box, and in unbounded fluid."""
        if self._refs is None:
            self._refs = self._system.reference_speeds()
        return self._refs

    @property
    def U0(self) -> float:
        """Settling speed of one body of the first species alone in the box (code units)."""
        return self.reference_speeds()[0][0]

    @property
    def t_s(self) -> float:
        """The time unit t_s = R / U0, in code units (R = 1)."""
        return 1.0 / self.U0

    def destroy(self) -> None:
        """Free the mobility problem and its backend (collective)."""
        self._system.destroy()


def trajectory_record(system, config, refs, options, dt, ts_type, n_ranks, inputs):
    """The root attributes and species records of a new run's ``trajectory.h5``.

    One record for ``python -m pyrmb run`` and for :class:`Trajectory` (docs/formats.md).

    Parameters
    ----------
    system : pyrmb.dynamics.system.System
        The bodies at the start (shapes, species, box, case).
    config : pyrmb.options.Config
        The run's options.
    refs : list of (float, float)
        (U0, U_St) per species, code units.
    options : str
        The run's options string.
    dt : float
        The time step, code units.
    ts_type : str
        The PETSc TS type.
    n_ranks : int
        The ranks of the run.
    inputs : str
        JSON of the digests of the files the run read (pyrmb.io.inputs.run_inputs).

    Returns
    -------
    attrs : dict
        Root attributes (``rmbio.TrajectoryWriter``).
    shapes : list of dict
        One record per species (``rmbio.TrajectoryWriter``).
    """
    attrs = dict(
        code_version=__version__,
        n_ranks=n_ranks,
        L=system.box,
        phi=system.phi,
        eta=config.eta,
        gravity=-config.force[2],
        force=config.force,
        torque=config.torque,
        U0=refs[0][0],
        U_St=refs[0][1],
        options=options,
        seed=config.seed,
        dt=dt,
        ts_type=ts_type,
        mobility=config.mobility,
        case=system.case,
        t_s=1.0 / refs[0][0],
        box_L=system.L,
        inputs=inputs,
    )
    shapes = [
        dict(name=sh.name, a=sh.a, volume=sh.volume, U0=u0, U_St=ust, r_ref=sh.r_ref)
        for sh, (u0, ust) in zip(system.conf.shapes, refs)
    ]
    return attrs, shapes


def open_run(comm, config, given):
    """The start of a run in the folder ``config.output``: fresh, or continuing its checkpoint.

    The folder is prepared (``run_folder.prepare_output``: made writable, a run without a
    loadable checkpoint set aside); for a restart (``config.restart``) the checkpoint is
    loaded and checked against the options: the same case, no changed physics, the same input
    files; the integrator and window it ran with are kept unless given.

    Parameters
    ----------
    comm : mpi4py communicator
        The run's ranks.
    config : pyrmb.options.Config
        The run's options.
    given : dict
        {name: value} of the options given (the PETSc options database).

    Returns
    -------
    system : pyrmb.dynamics.system.System
        The bodies at the start (the checkpoint's state and species for a restart), with a
        ``report`` line.
    restart : dict or None
        The loaded checkpoint (``rmbio.load_checkpoint``) of a restart.
    changed : dict
        {flag: [old, new]} of the numerics options a restart changes.
    config : pyrmb.options.Config
        The options, with what a restart keeps from its checkpoint.
    """
    from pyrmb.dynamics.simulation import ts_options
    from pyrmb.dynamics.system import System as _System
    from pyrmb.io import run_folder
    from pyrmb.io.inputs import changed_inputs, run_inputs

    restart = rank0_call(comm, lambda: run_folder.prepare_output(config.output, config.restart))
    if restart is not None and restart.get("note"):
        _log.warning(restart.pop("note"))
        restart = None
    kept = {} if restart is None else run_folder.kept_numerics(restart, given, config)
    if kept:
        config = dataclasses.replace(config, **kept)
    system = _System.from_config(comm, config)
    changed = {}
    if restart is None:
        return system, None, changed, config
    if restart["case"] != system.case:
        raise UserError(
            f"-rmb_restart: the checkpoint in {config.output} is of case '{restart['case']}', "
            f"these options give '{system.case}' (shapes, body count, L and mobility must match)"
        )
    options = run_folder.run_options(given, config, ts_options(config.integrator))
    changed = run_folder.check_restart_options(restart, options)
    edited = rank0_call(
        comm, lambda: changed_inputs(restart.get("inputs"), run_inputs(system.shapes, config.config))
    )
    if edited:
        raise UserError(
            f"-rmb_restart: the run in {config.output} was defined by other files: "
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
    return system, restart, changed, config


def run_folder_observers(
    sim, system, config, refs, options, *, folder, frames, checkpoints, restart=None, changed=None
):
    """The checkpoint and frame observers of a run folder (docs/formats.md).

    One record for ``python -m pyrmb run`` and for :class:`Trajectory`: the root attributes
    and species of ``trajectory.h5`` (``trajectory_record``), the checkpoints that continue it.

    Parameters
    ----------
    sim : pyrmb.dynamics.simulation.Simulation
        The run (its TS set up: the scheme is recorded).
    system : pyrmb.dynamics.system.System
        The bodies at the start.
    config : pyrmb.options.Config
        The run's options.
    refs : list of (float, float)
        (U0, U_St) per species, code units (``System.reference_speeds``).
    options : str
        The run's options string (recorded).
    folder : str
        The run folder (prepared: ``run_folder.prepare_output``).
    frames : Cadence
        When a frame is written.
    checkpoints : dict
        Keywords of the checkpoint cadence: ``every`` (steps or None), ``minutes``,
        ``time_every`` (simulation units or None).
    restart, changed : dict or None
        The checkpoint of a restart and the numerics options it changes (``open_run``).

    Returns
    -------
    list of Observer
        [Checkpointer, FrameWriter], sharing one WriteGuard.
    """
    from pyrmb import io as rmbio
    from pyrmb.dynamics.observers import Checkpointer, FrameWriter, WriteGuard
    from pyrmb.io.inputs import run_inputs

    comm = system.comm
    inputs = rank0_call(comm, lambda: json.dumps(run_inputs(system.shapes, config.config), sort_keys=True))
    attrs, shapes = trajectory_record(system, config, refs, options, sim.dt, sim.ts_type, comm.size, inputs)
    guard = WriteGuard(comm, last_checkpoint=restart["step"] if restart else None)
    resume = None
    if restart is not None:
        resume = dict(
            frames=restart["frames_written"], step=restart["step"], time=restart["time"], changed=changed
        )
    path = os.path.join(folder, rmbio.TRAJECTORY_NAME)
    species = system.conf.species
    return [
        Checkpointer(
            folder,
            guard,
            checkpoints.get("every"),
            checkpoints.get("minutes", math.inf),
            restart is None,
            options,
            system.case,
            system.L,
            config.seed,
            species,
            inputs=inputs,
            time_every=checkpoints.get("time_every"),
        ),
        FrameWriter(path, attrs, shapes, species, frames, guard, options, resume),
    ]


class Trajectory:
    """Observer that writes a run folder: ``trajectory.h5`` frames and checkpoints.

    The folder is that of ``python -m pyrmb run`` (docs/formats.md): frames of all bodies
    with their velocities, checkpoints to continue from (``-rmb_restart``).

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder; it must not hold a run already.
    checkpoint_every : float, optional
        A checkpoint every this many t_s (default: every 10 frames), and at the end.
    """

    def __init__(self, folder, *, checkpoint_every: float | None = None):
        self.folder = os.fspath(folder)
        self.checkpoint_every = checkpoint_every

    def observers(self, sim, core, every: float) -> list:
        """The run's checkpoint and frame observers, bound to a started run.

        Parameters
        ----------
        sim : Simulation
            The API's run (its system and options).
        core : pyrmb.dynamics.simulation.Simulation
            The run's time stepping.
        every : float
            The frame cadence, in t_s.
        """
        from pyrmb.dynamics.cadence import Cadence
        from pyrmb.io import run_folder

        system = sim.system
        note = rank0_call(system.comm, lambda: run_folder.prepare_output(self.folder, False))
        if note is not None:  # the files of a run without a loadable checkpoint, set aside
            _log.warning(note["note"])
        options = format_options({**system.options, **sim.options})
        t_s = system.t_s
        checkpoint_every = 10 * every if self.checkpoint_every is None else self.checkpoint_every
        return run_folder_observers(
            core,
            system._system,
            system.config,
            system.reference_speeds(),
            options,
            folder=self.folder,
            frames=Cadence(time=every * t_s),
            checkpoints=dict(time_every=checkpoint_every * t_s),
        )


class Scheduled:
    """An observer with the cadence that :meth:`Simulation.observe` gave it.

    Parameters
    ----------
    observer : pyrmb.dynamics.observers.Observer
        Its hooks are passed on as they are.
    cadence : pyrmb.dynamics.cadence.Cadence
        When its ``on_step`` is called.
    """

    def __init__(self, observer, cadence):
        self.observer, self.cadence = observer, cadence

    def __getattr__(self, name):
        return getattr(self.observer, name)


class Simulation:
    """A sedimentation run of a :class:`System`: time stepping, observers, stop.

    Parameters
    ----------
    system : System
        The bodies; the simulation moves them (the system is not changed).
    dt : float
        Time step, in units of t_s.
    integrator : {'rk2a', 'ab2'}
        rk2a: two solves per step; ab2: Adams-Bashforth 2, one solve per step
        (docs/numerics.md#time-stepping).
    guess_order : int
        Order of the extrapolated initial guess of each solve (docs/numerics.md#initial-guess).
    """

    def __init__(
        self, system: System, *, dt: float, integrator: str = "rk2a", guess_order: int | None = None
    ):
        from pyrmb.options import Config

        if not dt > 0:
            raise ValueError(f"Simulation: dt = {dt} t_s must be > 0")
        self.system, self.dt, self.integrator = system, float(dt), integrator
        self.guess_order = Config.guess_order if guess_order is None else int(guess_order)
        self.options = {
            "rmb_dt": _text(self.dt),
            "rmb_integrator": integrator,
            "rmb_guess_order": _text(self.guess_order),
        }
        read_config(self.options)  # the same checks as the command line's
        self._observed = []
        self.step = 0
        self.time = 0.0

    def observe(self, observer, *, every: float) -> None:
        """Add an observer, called every ``every`` t_s.

        A cadence in t_s is a time: the observer is called at t = 0, every, 2 every, ...; a
        step that would pass one of these times is shortened to end on it (docs/usage.md#python).

        Parameters
        ----------
        observer : Trajectory or pyrmb.dynamics.observers.Observer
            A run-folder writer, or any observer.
        every : float
            Its cadence, in units of t_s (> 0).
        """
        if not every > 0:
            raise ValueError(f"Simulation.observe: every = {every} t_s must be > 0")
        self._observed.append((observer, float(every)))

    def run(self, *, t_end: float) -> "Simulation":
        """Run from the system's configuration to ``t_end`` (in t_s).

        Returns
        -------
        Simulation
            self, with ``step`` and ``time`` (in t_s) of the end state.
        """
        from pyrmb.dynamics.cadence import Cadence
        from pyrmb.dynamics.sedimentation import Sedimentation
        from pyrmb.dynamics.simulation import Simulation as _Core

        system = self.system
        s, c = system._system, system.config
        t_s = system.t_s
        if not t_end > 0:
            raise ValueError(f"Simulation.run: t_end = {t_end} t_s must be > 0")
        sed = Sedimentation(
            s.problem, s.local(s.loads), s.box, c.psi0, c.steric_b, guess_order=self.guess_order
        )
        core = _Core(
            sed, s.conf.q, s.conf.theta, self.dt * t_s, t_end=t_end * t_s, integrator=self.integrator
        )
        try:
            for observer, every in self._observed:
                if isinstance(observer, Trajectory):
                    core.add(*observer.observers(self, core, every))
                else:
                    core.add(Scheduled(observer, Cadence(time=every * t_s)))
            core.run()
            if core.failed is not None:
                raise UserError(str(core.failed.error))
            self.step, self.time = core.step, core.time / t_s
        finally:
            core.destroy()
        return self
