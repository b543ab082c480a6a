"""bench step: milliseconds per time step of the production runs, with its parts.

The cases are exactly the run definitions ``runs/spheres.opts`` and ``runs/cubes.opts`` (their
-rmb_* values and their -mob_* solver options, e.g. -mob_ksp_rtol 1e-5) at phi = 0.1 and 0.4,
MC initial states (seed 1), dt = -rmb_dt t_s.  A step is a step of ``run``'s Simulation (its TS
of -rmb_integrator, rk2a by default, unless -dyn_ts_* says otherwise): rk2a makes two RHS
evaluations per step, ab2 one, each a configuration update, forces (gravity + steric) and a
warm-started mobility solve; the split comes from the counters of ``dynamics.Sedimentation``.  The first ``--warmup`` steps (default 10: numba, FFTW plans, the warm start
settling) are untimed; the next ``--steps`` (default 5) are timed.

Printed per case (times are the maximum over ranks): ms/step, its split into update / forces /
solve (pc: its preconditioner part), solves per step, products (mobility applications) per solve, GMRES iterations per solve, the backend's
ms per step in each phase (real space, spreading, FFT, k-scaling, interpolation, communication;
they include the backend's share of the update) and the peak resident memory of every rank
(resource.getrusage ru_maxrss: the peak of the process so far, so of this case and the ones
before it; ``--cases`` with one case gives that case's own peak).  Options after the word: ``--cases sphere0.1,cube0.4``
(default all four), ``--steps N``, ``--warmup N``, ``--state FILE`` (one case: start from the
last frame of FILE, a trajectory or checkpoint .h5 of that case's run, instead of the Monte Carlo
state, so that the steps are those of a relaxed suspension).  Options given on the command line override
the run files' (``-mob_pc_python_type ...`` compares preconditioners, ``-rmb_dt 0.1`` steps).

The module imports pyrmb absolutely.
"""

import argparse
import dataclasses
import logging
import os
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from pyrmb.cli.commands.bench_cases import peak_memory_mb
from pyrmb.dynamics.sedimentation import Sedimentation
from pyrmb.errors import UserError
from pyrmb.dynamics.observers import Observer
from pyrmb.options import _BY_NAME
from pyrmb.options import parse_value as _parse
from pyrmb.dynamics.simulation import Simulation
from pyrmb.dynamics.system import System
from pyrmb.solve.presets import MOBILITY_PREFIX

_log = logging.getLogger(__name__)

#: (label, run file, phi) of the benchmark cases (docs/performance.md#the-benchmarks).
CASES = (
    ("sphere0.1", "spheres.opts", 0.1),
    ("sphere0.4", "spheres.opts", 0.4),
    ("cube0.1", "cubes.opts", 0.1),
    ("cube0.4", "cubes.opts", 0.4),
)
WARMUP = 10
STEPS = 5
PHASES = ("real", "spread", "fft", "scale", "interp", "comm")
#: Run-file options that do not change a step (output, length of the run).
IGNORED = ("t_end", "steps", "frame_every", "checkpoint_every", "output", "progress_every")


def runs_dir():
    """runs/ of the source tree this pyrmb is imported from."""
    import pyrmb

    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(pyrmb.__file__))), "runs")


def read_run_file(path):
    """(rmb values {name: value}, mob options {key: raw}) of a run definition .opts file."""
    from pyrmb.solve.presets import read_preset  # the one reader of options files (option_text)

    rmb, mob = {}, {}
    for key, raw in read_preset(path):
        if key.startswith("rmb_") and key[4:] not in IGNORED:
            opt = _BY_NAME.get(key[4:])
            if opt is None:
                raise UserError(f"{path}: unknown option -{key}")
            rmb[key[4:]] = _parse(opt, raw)
        elif key.startswith("mob_"):
            mob[key] = raw
    return rmb, mob


def main(app, extra=()):
    """Print the milliseconds per time step of the cases, with their parts.

    Parameters
    ----------
    app : pyrmb.cli.app.App
        The command's application (config, communicator, output).
    extra : sequence of str
        The ``--`` flags of the benchmark (``--cases``, ...).
    """
    ap = argparse.ArgumentParser(prog="pyrmb bench step")
    ap.add_argument("--cases", default=",".join(c[0] for c in CASES))
    ap.add_argument("--steps", type=int, default=STEPS)
    ap.add_argument("--warmup", type=int, default=WARMUP)
    ap.add_argument("--state", default="")
    args = ap.parse_args(list(extra))
    chosen = args.cases.split(",")
    if args.state and len(chosen) != 1:
        raise UserError(f"bench step --state {args.state}: give one case with --cases (have {args.cases})")
    if args.state and not os.path.isfile(args.state):
        raise UserError(
            f"bench step --state {args.state}: no such file (a .txt configuration or a run's .h5)"
        )
    unknown = [c for c in chosen if c not in [k[0] for k in CASES]]
    if unknown:
        raise UserError(
            f"bench step --cases {args.cases}: unknown {unknown}; "
            f"choose from {', '.join(k[0] for k in CASES)}"
        )
    start = f"from {args.state}" if args.state else "from the Monte Carlo state of seed 1"
    _log.info(
        f"# bench step: runs/*.opts settings, integrator {app.config.integrator}, {args.steps} timed "
        f"steps after {args.warmup} {start}, {app.size} rank(s), warm-started solves (guess order "
        f"{app.config.guess_order}); times max over ranks"
    )
    _log.info(
        f"  {'case':<10s} {'ms/step':>8s} {'update':>7s} {'forces':>7s} {'solve':>7s} "
        f"{'pc':>6s} {'sol/step':>8s} {'prod/sol':>8s} {'its/sol':>7s} | "
        + " ".join(f"{p:>6s}" for p in PHASES)
        + " | peak MB per rank"
    )
    for label, fname, phi in CASES:
        if label not in chosen:
            continue
        rmb, mob = read_run_file(os.path.join(runs_dir(), fname))
        rmb = {k: v for k, v in rmb.items() if "rmb_" + k not in app.options}  # the command line wins
        r = time_case(
            app,
            dataclasses.replace(
                app.config, **rmb, phi=phi, L=0.0, config=args.state, allow_overlaps=bool(args.state), seed=1
            ),
            args.warmup,
            args.steps,
            solver_options={k[len(MOBILITY_PREFIX) :]: v for k, v in mob.items()},
        )
        peaks = app.comm.allgather(peak_memory_mb())
        _log.info(
            f"  {label:<10s} {r['ms']:8.1f} {r['update']:7.1f} {r['forces']:7.1f} "
            f"{r['solve']:7.1f} {r['pc']:6.1f} {r['solves']:8.2f} {r['products']:8.2f} {r['its']:7.2f} | "
            + " ".join(f"{r['phase'][p]:6.1f}" for p in PHASES)
            + " | "
            + " ".join(f"{m:.0f}" for m in peaks)
        )
    return 0


class _StepClock(Observer):
    """The observer that times the steps of a bench run after its warm-up.

    The timed part of a bench run: the counters of the dynamics and the seconds of the problem's
    preconditioner event (``rmb_preconditioner``, PETSc's log) at step `warmup` (untimed
    before), the wall time from there to the end (max over ranks).
    """

    def __init__(self, warmup, pc_event):
        self.warmup, self.pc_event = warmup, pc_event
        self.start = None
        self.pc = 0.0  # the event's seconds at the last step, read inside the steps' log stage

    def _counters(self, sed):
        return np.concatenate([sed.seconds, [sed.products, sed.iterations, sed.n_solves, self.pc]])

    def on_step(self, sim, state):
        self.pc = self.pc_event.getPerfInfo()["time"]  # of the current log stage: the time stepping
        if state.step == self.warmup:
            self.start = self._counters(sim.dynamics)
            sim.dynamics.problem.backend.timings(reset=True)
            sim.comm.Barrier()
            self.t0 = time.perf_counter()

    def on_finish(self, sim):
        sim.comm.Barrier()
        self.wall = time.perf_counter() - self.t0
        self.used = self._counters(sim.dynamics) - self.start


def time_case(app, c, warmup, steps, solver_options=None):
    """Time `steps` steps of the case after `warmup` untimed ones.

    Parameters
    ----------
    app : App
        The command's context (communicator).
    c : Config
        The case's options.
    warmup, steps : int
        Untimed and timed steps.
    solver_options : dict, optional
        The run file's mobility solver options {name without ``mob_``: value}: the problem's
        ``petsc_options`` under ``mob_`` (the user's -mob_* options win, as in a run).

    Returns
    -------
    dict
        ``ms`` per step and its parts ``update``, ``forces``, ``solve``, ``pc`` (ms per step, max
        over ranks), ``solves`` per step, ``products`` and ``its`` per solve, ``phase``: the backend's ms per step
        in each of PHASES.
    """
    system = System.from_config(app.comm, c, ewald_options=False)
    conf, L = system.conf, system.box
    U0 = system.reference_speeds()[0][0]  # of the run's own force
    t_s = 1.0 / U0  # t_s = R/U0 with R = 1, as in run
    problem = system.new_problem(prefix=MOBILITY_PREFIX, petsc_options=solver_options)
    sed = Sedimentation(problem, system.local(system.loads), L, c.psi0, c.steric_b, guess_order=c.guess_order)
    PETSc.Log.begin()  # the event times of PETSc's log (also what -log_view prints)
    clock = _StepClock(warmup, problem.event_pc)
    sim = Simulation(
        sed,
        conf.q,
        conf.theta,
        c.dt * t_s,
        max_steps=warmup + steps,
        integrator=c.integrator,
        observers=[clock],
    )
    sim.run()
    t = problem.backend.timings(reset=True)
    sim.destroy()
    problem.destroy()
    system.destroy()
    update, forces, solve, products, its, solves, pc = clock.used
    mx = lambda v: app.comm.allreduce(v, op=MPI.MAX) * 1e3 / steps  # noqa: E731
    return dict(
        ms=mx(clock.wall),
        update=mx(update),
        forces=mx(forces),
        solve=mx(solve),
        pc=mx(pc),
        solves=solves / steps,
        products=products / max(solves, 1),
        its=its / max(solves, 1),
        phase={p: mx(t[p]) for p in PHASES},
    )
