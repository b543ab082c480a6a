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
(``-rmb_ts_*``, ``-mob_*``) if any are set, after the defaults set in code.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from . import __version__
from .errors import UserError
from .options import format_options, read_config

__all__ = ["System", "Simulation", "Trajectory", "Every"]

#: Relative tolerance of a cadence that must be a whole number of steps.
CADENCE_RTOL = 1e-9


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

        from .system import System as _System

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
    system : pyrmb.system.System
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
        JSON of the digests of the files the run read (pyrmb.inputs.run_inputs).

    Returns
    -------
    attrs : dict
        Root attributes (``trajio.TrajectoryWriter``).
    shapes : list of dict
        One record per species (``trajio.TrajectoryWriter``).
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

    def observers(self, sim, core, frame_steps: int) -> list:
        """The run's frame and checkpoint observers (pyrmb.observers), bound to a started run."""
        from . import trajio
        from .inputs import run_inputs
        from .observers import Checkpointer, FrameWriter, WriteGuard

        system = sim.system
        s = system._system
        if trajio.run_files(self.folder):
            raise UserError(f"{self.folder} holds a run already; choose another folder")
        os.makedirs(self.folder, exist_ok=True)
        options = format_options({**system.options, **sim.options})
        c = system.config
        inputs = json.dumps(run_inputs(s.shapes, c.config), sort_keys=True)
        attrs, shapes = trajectory_record(
            s, c, system.reference_speeds(), options, core.dt, core.ts_type, system.comm.size, inputs
        )
        guard = WriteGuard(system.comm)
        frames = FrameWriter(
            os.path.join(self.folder, trajio.TRAJECTORY_NAME),
            attrs,
            shapes,
            s.species,
            frame_steps,
            guard,
            options,
        )
        every = 10 * frame_steps if self.checkpoint_every is None else sim.steps_of(self.checkpoint_every)
        checkpoints = Checkpointer(
            self.folder,
            guard,
            frames,
            every,
            math.inf,
            True,
            options,
            s.case,
            s.L,
            c.seed,
            s.species,
            inputs=attrs["inputs"],
        )
        return [checkpoints, frames]


class Every:
    """An observer called at every ``steps``-th step only (the cadence of :meth:`Simulation.observe`).

    Parameters
    ----------
    observer : pyrmb.observers.Observer
        Its ``on_start``, ``on_finish`` and ``after_loop`` are passed on as they are.
    steps : int
        ``on_step`` is passed on at the step numbers divisible by it.
    """

    def __init__(self, observer, steps: int):
        self.observer, self.steps = observer, int(steps)

    def __getattr__(self, name):
        return getattr(self.observer, name)

    def on_step(self, sim, step, t, y):
        if step % self.steps == 0:
            self.observer.on_step(sim, step, t, y)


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
        from .options import Config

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

    def steps_of(self, every: float) -> int:
        """A cadence of ``every`` t_s as a whole number of steps (ValueError if it is not)."""
        k = every / self.dt
        n = int(round(k))
        if n < 1 or abs(k - n) > CADENCE_RTOL * k:
            raise ValueError(f"a cadence of {every} t_s is not a whole number of steps of dt = {self.dt} t_s")
        return n

    def observe(self, observer, *, every: float) -> None:
        """Add an observer, called every ``every`` t_s (a whole number of steps).

        Parameters
        ----------
        observer : Trajectory or pyrmb.observers.Observer
            A run-folder writer, or any observer (its ``on_step`` is called every step).
        every : float
            Its cadence, in units of t_s.
        """
        self._observed.append((observer, self.steps_of(every)))

    def run(self, *, t_end: float) -> "Simulation":
        """Run from the system's configuration to ``t_end`` (in t_s).

        Returns
        -------
        Simulation
            self, with ``step`` and ``time`` (in t_s) of the end state.
        """
        from .dynamics import Sedimentation
        from .simulation import Simulation as _Core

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
            for observer, steps in self._observed:
                if isinstance(observer, Trajectory):
                    core.add(*observer.observers(self, core, steps))
                else:
                    core.add(Every(observer, steps))
            core.run()
            if core.failed is not None:
                raise UserError(str(core.failed.error))
            self.step, self.time = core.step, core.time / t_s
        finally:
            core.destroy()
        return self
