"""The Adams-Bashforth 2 TS (pyrmb.dynamics.multistep) and the ab2 runs (docs/numerics.md#time-stepping).

- Second order on an ODE with a known solution: the error falls by ~4 when dt halves.
- The variable-step formula: for a right-hand side linear in t the scheme is exact, also across
  the short last steps that ``matchstep`` makes (the constant-step formula would not be).
- One right-hand side per step (two for the first, a Heun step).
- ab2 runs: a run continued with -rmb_restart equals the uninterrupted run bit for bit from a
  checkpoint before the end of the first run (to round-off from its final one, whose time
  matchstep rounded differently, as for rk2a), since the checkpoint keeps the previous
  right-hand side; a checkpoint without that history still restarts (with a Heun step); 1 and
  2 ranks agree to solver tolerance.
"""

import os
import re
import shutil

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from conftest import run_pyrmb
from pyrmb.dynamics.multistep import AdamsBashforth2
from pyrmb.dynamics.simulation import Simulation
from helpers import BASE, assert_same_frames, frames
from test_simulation import DT, STEPS, bodies, dynamics  # noqa: F401 (bodies: a fixture)

#: Harmonic oscillator y'' = -y from (1, 0) to T: y = (cos t, -sin t).
T_OSC = 2.0


def make_ts(rhs, y0, dt, t_end, ctx=None):
    """A sequential TS with the AB2 context, fixed step, matchstep, from y0 at t = 0."""
    ctx = ctx or AdamsBashforth2()
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setType(PETSc.TS.Type.PYTHON)
    ts.setPythonContext(ctx)
    Y = PETSc.Vec().createSeq(len(y0))
    Y.getArray()[:] = y0
    ts.setRHSFunction(rhs, Y.duplicate())
    ts.setTimeStep(dt)
    ts.setMaxTime(t_end)
    ts.setMaxSteps(10**6)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setOptionsPrefix("ab2test_")
    ts.setFromOptions()  # the default adaptor of a python TS is none
    return ts, Y, ctx


def oscillator(ts, t, Y, F):
    y = Y.getArray(readonly=True)
    F.getArray()[:] = (y[1], -y[0])


def solve(rhs, y0, dt, t_end):
    ts, Y, ctx = make_ts(rhs, y0, dt, t_end)
    ts.solve(Y)
    out = (Y.getArray().copy(), ts.getTime(), ts.getStepNumber(), ctx.evaluations)
    ts.destroy()
    Y.destroy()
    return out


def test_second_order_on_the_oscillator():
    exact = np.array([np.cos(T_OSC), -np.sin(T_OSC)])
    errors = []
    for n in (40, 80, 160, 320):
        y, t, steps, evals = solve(oscillator, [1.0, 0.0], T_OSC / n, T_OSC)
        assert t == pytest.approx(T_OSC, rel=1e-14) and steps == n
        assert evals == n + 1  # one per step, two for the first (Heun)
        errors.append(np.linalg.norm(y - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios


@pytest.mark.parametrize("dt", [0.3, 0.23, 0.14])
def test_exact_for_a_linear_right_hand_side_with_short_last_steps(dt):
    """The right-hand side a + b t: y(1) = a + b/2 exactly; 1/dt is no integer (short last steps)."""
    a, b = 0.7, -1.9

    def linear(ts, t, Y, F):
        F.getArray()[:] = a + b * t

    ts, Y, ctx = make_ts(linear, [0.0], dt, 1.0)
    sizes = []
    ts.setMonitor(lambda ts, k, t, Y: sizes.append(ts.getTimeStep()))
    try:
        ts.solve(Y)
        assert ts.getTime() == pytest.approx(1.0, rel=1e-14)
        assert len(set(np.round(sizes, 12))) > 1  # matchstep changed the step
        assert Y.getArray()[0] == pytest.approx(a + b / 2, abs=1e-14)
    finally:
        ts.destroy()
        Y.destroy()


def test_the_step_is_the_variable_step_formula():
    """One step from a given history equals Y + h ((1 + r/2) F_n - r/2 F_{n-1})."""
    y0, h, h_prev = np.array([1.0, 0.0]), 0.1, 0.25
    F_prev = np.array([0.3, -0.2])
    ctx = AdamsBashforth2()
    ctx.set_history(F_prev, h_prev)
    ts, Y, _ = make_ts(oscillator, y0, h, 10.0, ctx)
    ts.setMaxSteps(1)
    try:
        ts.solve(Y)
        r = h / h_prev
        F_n = np.array([y0[1], -y0[0]])
        assert np.allclose(Y.getArray(), y0 + h * ((1 + r / 2) * F_n - r / 2 * F_prev), rtol=0, atol=1e-15)
        assert ctx.evaluations == 1 and ts.getTime() == pytest.approx(h, rel=1e-15)
        assert np.array_equal(ctx.history()[0], F_n) and ctx.history()[1] == h
    finally:
        ts.destroy()
        Y.destroy()


# ------------------------------------------------------------------------------ ab2 runs
AB2 = ["-rmb_integrator", "ab2"]


def run(folder, steps, n=1, extra=()):
    return run_pyrmb(
        BASE
        + AB2
        + ["-rmb_output", str(folder), "-rmb_steps", str(steps), "-rmb_checkpoint_every", "2", *extra],
        n=n,
        check=True,
    )


def solves(proc):
    """The number of solves of a run, from its final line."""
    return int(re.search(r"(\d+) solves", proc.stdout + proc.stderr).group(1))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ab2ref")
    run(folder, 6)
    return frames(folder)


def test_ab2_run_restart_equals_uninterrupted(reference, tmp_path):
    """From the final checkpoint of a shorter run and from one before its end.

    The final checkpoint's time is that of the short run's last step, which matchstep clipped
    to its end time (a different rounding of the same time), so that restart agrees to
    round-off, as rk2a's does (tests/cli/test_run.py); from a checkpoint before the end, bit for bit.
    """
    first = tmp_path / "a"
    run(first, 3)  # checkpoints at steps 2 (checkpoint.prev.h5) and 3
    with h5py.File(first / "checkpoint.h5", "r") as f:
        assert f["rhs_prev"].shape == (8, 7) and f.attrs["dt_prev"] > 0
        assert f.attrs["ts_type"] == "python"
    second, third = tmp_path / "b", tmp_path / "c"
    shutil.copytree(first, second)
    os.replace(second / "checkpoint.prev.h5", second / "checkpoint.h5")  # the one of step 2
    shutil.copytree(second, third)
    run(first, 6, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(first), rtol=1e-12)
    with_history = run(second, 6, extra=["-rmb_restart"])
    assert_same_frames(reference, frames(second), rtol=0.0)
    # a checkpoint without the history (an rk2a run's, or one written before ab2) restarts
    # with a Heun step
    with h5py.File(third / "checkpoint.h5", "r+") as f:
        del f["rhs_prev"]
        del f.attrs["dt_prev"]
        del f.attrs["checksum"]  # it covers the datasets; the loader checks it when present
    without = run(third, 6, extra=["-rmb_restart"])
    got = frames(third)
    assert np.array_equal(got["q"][:3], reference["q"][:3])
    # 4 steps, one solve each (the frames' velocities are those solves) and the last frame's;
    # without the history the first step is a Heun step, one solve more
    assert (solves(with_history), solves(without)) == (5, 6)
    # ... a different second-order step: the states differ, by less than a step's displacement
    # (dt U0 = 0.2 R)
    dq = np.abs(got["q"][3:] - reference["q"][3:]).max()
    assert 1e-12 < dq < 0.2, dq


@pytest.mark.mpi
def test_ab2_two_ranks_agree(reference, tmp_path):
    run(tmp_path, 6, n=2)
    assert_same_frames(reference, frames(tmp_path), rtol=1e-6)  # solver tolerance


# ------------------------------------------------------------------------------ the Simulation
def test_simulation_ab2_one_solve_per_step_and_options_win(bodies):  # noqa: F811 (the fixture)
    """-rmb_integrator ab2 sets a TS of type python; -<prefix>ts_type still overrides it."""
    _, _, q, theta = bodies
    sed = dynamics(bodies)
    try:
        sim = Simulation(sed, q, theta, DT, max_steps=STEPS, integrator="ab2", prefix="simab_")
        assert sim.ts_type == "python" and sim.history() is None
        sim.run()
        assert sim.step == STEPS and sed.n_solves == STEPS + 1  # the first step is a Heun step
        rhs, dt_prev = sim.history()
        assert rhs.shape == (3, 7) and dt_prev == DT
        sim.destroy()
        opts = PETSc.Options()
        opts.setValue("simab_ts_type", "rk")
        try:
            sim = Simulation(sed, q, theta, DT, max_steps=STEPS, integrator="ab2", prefix="simab_")
            assert sim.ts_type == "rk" and sim.multistep is None
            sim.destroy()
        finally:
            opts.delValue("simab_ts_type")
    finally:
        sed.problem.destroy()
