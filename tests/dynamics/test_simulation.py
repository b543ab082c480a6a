"""The Simulation object and its observer hooks, in process (free space, a few spheres).

- A custom observer sees every step, and the velocities it asks for at a state equal an
  independent dense solve at that state, without changing the trajectory or costing a solve.
- A stop asked by an observer, then a Simulation resumed from the state, warm-start guess and
  earlier solutions (the guesses' extrapolation) of that step, continues bit-identically to the
  uninterrupted run.
- An exception in an observer ends the run with that exception; ``after_loop`` still runs.
- The TS defaults are set on the TS, not written into the options database, and the user's
  options under the TS prefix win; the prefix is dyn_, and -rmb_ts_* is refused naming it.
- Observers only observe: the Simulation computes the velocities once per due state and hands
  them to every due observer (no observer can start a solve: the Simulation has no method for
  it), so observers in any order see the same numbers and the run costs no extra solve.
- The one scheduler: cadences in steps, in time (a step that would pass a multiple is shortened
  to land on it; a time cadence of whole steps changes no bit), in wall time.
- A checkpoint whose options name the TS options -rmb_ts_* (the old prefix) restarts as
  unchanged.
"""

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from helpers import dense_saddle_velocities
from pyrmb.bodies.clusters import random_cluster
from pyrmb.dynamics.sedimentation import Sedimentation
from pyrmb.dynamics.cadence import Cadence
from pyrmb.dynamics.observers import Observer
from pyrmb.options import read_config
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.simulation import Simulation
from pyrmb.dynamics.system import external_loads, make_problem

CONFIG = read_config({"rmb_mobility": "free"})
#: Solver tolerance of these tests (the dense comparison is at 1e3 times it).
RTOL = 1e-10
STEPS = 4
DT = 2.0  # simulation units (a sphere42 settles at U0 ~ 0.05 R per unit time)
PREFIX = "simtest_"


@pytest.fixture(scope="module")
def bodies():
    shapes = [load_shape("sphere42")]
    q, theta, species = random_cluster(shapes, [3], phi=0.1, seed=4)
    opts = PETSc.Options()
    opts.setValue(PREFIX + "ksp_rtol", str(RTOL))
    yield shapes, species, q, theta
    opts.delValue(PREFIX + "ksp_rtol")


def dynamics(bodies):
    shapes, species, q, theta = bodies
    problem = make_problem(MPI.COMM_WORLD, CONFIG, shapes, species, 0.0, prefix=PREFIX)
    loads = external_loads(CONFIG, len(species))
    return Sedimentation(problem, problem.layout.local(loads), 0.0, 0.0, 0.1)


class Recorder(Observer):
    """Every on_step's (step, t, state of all bodies); with `velocities`, also the state's U."""

    def __init__(self, velocities=False, stop_at=None, cadence=None):
        self.needs_velocities, self.stop_at, self.cadence = velocities, stop_at, cadence
        self.steps, self.times, self.states, self.U, self.stopping = [], [], [], [], []
        self.started = self.finished = self.after = 0

    def on_start(self, sim):
        self.started += 1

    def on_step(self, sim, state):
        step, t = state.step, state.t
        self.steps.append(step)
        self.times.append(t)
        self.states.append(sim.layout.allgather_bodies(state.y.reshape(-1, 7)))
        self.stopping.append(sim.stopping)
        if self.needs_velocities:
            assert state.solve["reason"] > 0
            self.U.append(sim.layout.allgather_bodies(state.U))
        if self.stop_at == step:
            lam, U = sim.warm_start()
            self.guess = (sim.layout.allgather_blobs(lam), sim.layout.allgather_bodies(U))
            lay = sim.layout
            self.solutions = [
                (t, lay.allgather_blobs(a), lay.allgather_bodies(b)) for t, a, b in sim.solutions()
            ]

    def wants_stop(self, sim):
        return sim.step == self.stop_at

    def after_loop(self, sim):
        self.after += 1

    def on_finish(self, sim):
        self.finished += 1


def run(bodies, observer, start=None, more=(), **kw):
    sed = dynamics(bodies)
    _, _, q, theta = bodies
    kw = {"max_steps": STEPS, **kw}
    observers = [observer, *more]
    if start is None:
        sim = Simulation(sed, q, theta, DT, observers=observers, prefix=PREFIX, **kw)
    else:
        sim = Simulation.resume(sed, start, DT, observers=observers, prefix=PREFIX, **kw)
    try:
        sim.run()
        return sim.step, sed.n_solves
    finally:
        sim.destroy()
        sed.problem.destroy()


@pytest.fixture(scope="module")
def plain(bodies):
    rec = Recorder()
    run(bodies, rec)
    return rec


def test_observer_sees_every_step_and_the_velocities_of_each_state(bodies, plain):
    shapes, species, _, _ = bodies
    rec = Recorder(velocities=True)
    step, n_solves = run(bodies, rec)
    assert step == STEPS and rec.steps == list(range(STEPS + 1))
    assert np.allclose(rec.times, DT * np.arange(STEPS + 1), rtol=1e-14)
    assert (rec.started, rec.after, rec.finished) == (1, 1, 1)
    # rk2a: two solves per step; the velocities at a state are the next step's first solve,
    # so asking for them costs only the one at the last state
    assert n_solves == 2 * STEPS + 1
    # ... and leaves the trajectory exactly as it is without them
    assert all(np.array_equal(a, b) for a, b in zip(plain.states, rec.states))
    F = external_loads(CONFIG, len(species))
    for state, U in zip(rec.states, rec.U):
        Uref = dense_saddle_velocities(shapes, species, state[:, :3], state[:, 3:], F)
        assert np.linalg.norm(U - Uref) <= 1e3 * RTOL * np.linalg.norm(Uref)


@pytest.mark.parametrize("stop_at", [1, 2])
def test_stop_and_resume_continue_bit_identically(bodies, plain, stop_at):
    first = Recorder(velocities=True, stop_at=stop_at)
    step, _ = run(bodies, first)
    assert step == stop_at and first.steps == list(range(stop_at + 1))
    assert first.stopping == [False] * stop_at + [True]
    state = first.states[-1]
    checkpoint = dict(
        q=state[:, :3],
        theta=state[:, 3:],
        step=stop_at,
        time=first.times[-1],
        lambda_guess=first.guess[0],
        U_guess=first.guess[1],
        guess_t=np.array([e[0] for e in first.solutions]),
        guess_lambda=np.array([e[1] for e in first.solutions]),
        guess_U=np.array([e[2] for e in first.solutions]),
    )
    second = Recorder(velocities=True)
    step, _ = run(bodies, second, start=checkpoint)
    assert step == STEPS and second.steps == list(range(stop_at, STEPS + 1))
    assert all(np.array_equal(a, b) for a, b in zip(plain.states[stop_at:], second.states))
    uninterrupted = Recorder(velocities=True)
    run(bodies, uninterrupted)
    assert all(np.array_equal(a, b) for a, b in zip(uninterrupted.U[stop_at:], second.U))


class Failing(Recorder):
    """Raises in on_step at step 2."""

    def on_step(self, sim, state):
        super().on_step(sim, state)
        if state.step == 2:
            raise ValueError("observer failed at step 2")


def test_exception_in_an_observer_ends_the_run_after_loop_still_called(bodies):
    rec = Failing()
    with pytest.raises(ValueError, match="observer failed at step 2"):
        run(bodies, rec)
    assert rec.steps == [0, 1, 2] and (rec.started, rec.after, rec.finished) == (1, 1, 0)


def adapt_type(ts, path):
    """The TSAdapt type of ts, from its view (petsc4py 3.18 has no TSAdapt class)."""
    viewer = PETSc.Viewer().createASCII(str(path), comm=ts.comm)
    ts.view(viewer)
    viewer.destroy()
    lines = path.read_text().splitlines()
    i = next(k for k, line in enumerate(lines) if "TSAdapt Object" in line)
    return lines[i + 1].split("type:")[1].strip()


def test_ts_defaults_are_set_on_the_ts_and_options_win(bodies, tmp_path):
    _, _, q, theta = bodies
    opts = PETSc.Options()
    before = opts.getAll()
    sed = dynamics(bodies)
    sim = Simulation(sed, q, theta, DT, t_end=1.0, prefix="simts_")
    assert (sim.ts_type, sim.ts.getRKType(), adapt_type(sim.ts, tmp_path / "a")) == ("rk", "2a", "none")
    assert opts.getAll() == before  # nothing written into the database
    sim.destroy()
    user = {"simts_ts_rk_type": "3bs", "simts_ts_adapt_type": "basic"}
    for k, v in user.items():
        opts.setValue(k, v)
    try:
        sim = Simulation(sed, q, theta, DT, t_end=1.0, prefix="simts_")
        assert (sim.ts_type, sim.ts.getRKType(), adapt_type(sim.ts, tmp_path / "b")) == ("rk", "3bs", "basic")
        sim.destroy()
    finally:
        for k in user:
            opts.delValue(k)
    sed.problem.destroy()


def test_velocities_once_per_due_state_whatever_the_order(bodies, plain):
    every3 = dict(velocities=True, cadence=Cadence(steps=3))
    a, b, c = Recorder(**every3), Recorder(**every3), Recorder()
    _, n_solves = run(bodies, a, more=[b, c])
    assert not hasattr(Simulation, "velocities")  # an observer has no way to start a solve
    assert a.steps == b.steps == [0, 3] and c.steps == list(range(STEPS + 1))
    # rk2a: two solves per step; the velocities at steps 0 and 3 are the next steps' first
    # solves, computed once for both observers: not one solve more than without them
    assert n_solves == 2 * STEPS
    assert all(np.array_equal(x, y) for x, y in zip(c.states, plain.states))
    a2, b2, c2 = Recorder(**every3), Recorder(**every3), Recorder()
    run(bodies, c2, more=[b2, a2])  # the other order: the same numbers
    for x, y in ((a, a2), (b, b2), (a, b)):
        assert all(np.array_equal(u, v) for u, v in zip(x.U, y.U))
    assert all(np.array_equal(x, y) for x, y in zip(c.states, c2.states))


def test_time_cadence_of_whole_steps_changes_no_bit(bodies, plain):
    rec = Recorder(velocities=True, cadence=Cadence(time=2 * DT))
    every = Recorder()
    run(bodies, rec, more=[every])
    assert rec.steps == [0, 2, 4]
    assert all(np.array_equal(x, y) for x, y in zip(every.states, plain.states))


@pytest.mark.parametrize("integrator", ["rk2a", "ab2"])
def test_time_cadence_lands_on_its_multiples(bodies, integrator):
    tau = 1.5 * DT  # not a whole number of steps: the steps that would pass it are shortened
    rec, every = Recorder(velocities=True, cadence=Cadence(time=tau)), Recorder()
    run(bodies, rec, more=[every], max_steps=None, t_end=6 * DT, integrator=integrator)
    np.testing.assert_allclose(rec.times, tau * np.arange(5), rtol=1e-12, atol=1e-12 * DT)
    steps = np.diff(every.times)
    assert steps.max() <= DT * (1 + 1e-12)  # never a longer step than dt
    # the step after a shortened one is dt again: 0, dt, 1.5 dt, 2.5 dt, 3 dt, 4 dt, 4.5 dt, ...
    np.testing.assert_allclose(every.times, DT * np.array([0, 1, 1.5, 2.5, 3, 4, 4.5, 5.5, 6]), rtol=1e-12)


def test_wall_and_step_cadences():
    c = Cadence(steps=4, wall=60.0, start=False, end=True)
    c.reset(0.0, wall=1000.0)
    assert not c.due(0, 0.0, 1000.0, first=True, last=False)  # start=False
    assert not c.due(1, 0.1, 1030.0, first=False, last=False)
    assert c.due(2, 0.2, 1061.0, first=False, last=False)  # a minute of wall time
    c.fired(0.2, 1061.0)
    assert not c.due(3, 0.3, 1100.0, first=False, last=False)
    assert c.due(4, 0.4, 1100.0, first=False, last=False)  # step 4
    assert c.due(5, 0.5, 1100.0, first=False, last=True)  # the end
    with pytest.raises(ValueError, match="time"):
        Cadence(time=0.0)


def test_ts_prefix_is_its_own_and_old_names_refused(bodies):
    from pyrmb.dynamics.simulation import TS_PREFIX
    from pyrmb.errors import UserError

    _, _, q, theta = bodies
    sed = dynamics(bodies)
    sim = Simulation(sed, q, theta, DT, t_end=1.0)
    assert sim.ts.getOptionsPrefix() == TS_PREFIX == "dyn_"
    sim.destroy()
    sed.problem.destroy()
    with pytest.raises(UserError, match=r"-rmb_ts_rk_type: .*give -dyn_ts_rk_type"):
        read_config({"rmb_ts_rk_type": "3bs"})


def test_checkpoint_of_the_old_ts_names_restarts_unchanged():
    from pyrmb.dynamics.simulation import ts_options
    from pyrmb.io.run_folder import check_restart_options, run_options
    from pyrmb.option_text import format_options

    config = read_config({"rmb_integrator": "ab2"})
    now = run_options({"rmb_integrator": "ab2"}, config, ts_options("ab2"))
    old = format_options(now).replace("-dyn_ts_", "-rmb_ts_")
    assert "-rmb_ts_type python" in old
    assert check_restart_options({"options": old, "path": "x/checkpoint.h5"}, now) == {}
    changed = dict(now, dyn_ts_adapt_type="basic")
    assert check_restart_options({"options": old, "path": "x/checkpoint.h5"}, changed) == {
        "-dyn_ts_adapt_type": ["none", "basic"]
    }
