"""bench step: seconds per rk2a time step of periodic sedimentation, with its parts.

125 spheres and 125 cubes at phi = 0.1 and 0.4, Ewald tolerance 1e-4 and 1e-6, MC initial
states.  A step is two RHS evaluations (rk2a): configuration update (blobs, K, Ewald set-up),
forces (gravity + steric), mobility solve (warm-started), plus the I/O of one frame.
"""
import os
import tempfile
import time

import numpy as np

from ..dynamics import Sedimentation, pack_state
from ..system import external_loads
from .. import trajio
from .bench import PERIODIC_CASES, peak_memory_mb, periodic_case

TOLERANCES = (1e-4, 1e-6)
STEPS = 3
#: Time step in code units: about 0.05 t_s, since t_s = R/U0 is about 20 for f = 1, eta = 1.
DT_SIM = 1.0


def main(app):
    app.say(f"# bench step: periodic RPY, rk2a (2 solves/step), {STEPS} timed steps after one warm-up, "
            f"{app.size} rank(s), mobility KSP rtol from -mob_ksp_rtol (default 1e-6)")
    app.say(f"  {'bodies':<13s} {'phi':>4s} {'tol':>6s} {'s/step':>7s} {'update':>7s} {'forces':>7s} "
            f"{'solve':>7s} {'I/O':>7s} {'its/solve':>9s}")
    with tempfile.TemporaryDirectory(prefix="pyrmb_bench_") as scratch:
        for k, (shapes, phi) in enumerate(PERIODIC_CASES):
            for tol in TOLERANCES:
                path = os.path.join(scratch, f"case{k}_{tol:g}.h5")
                parts, its = _time_steps(app, shapes, phi, tol, path)
                app.say(f"  {shapes:<13s} {phi:4.2f} {tol:6.0e} {parts.sum():7.3f} {parts[0]:7.3f} "
                        f"{parts[1]:7.3f} {parts[2]:7.3f} {parts[3]:7.3f} {its:9.1f}")
    app.say(f"# peak memory (sum over ranks): {app.comm.allreduce(peak_memory_mb()):.0f} MB")
    return 0


def _time_steps(app, shapes, phi, tol, path):
    """Mean seconds per step (update, forces, solve, I/O) and GMRES iterations per solve."""
    c, conf, L, problem = periodic_case(app, shapes, phi, tol)
    lay = problem.layout
    sed = Sedimentation(problem, lay.local(external_loads(c, conf.n_bodies)), L, c.psi0, c.steric_b)
    writer = _frame_writer(app, path, conf.n_bodies)
    y = pack_state(lay.local(conf.q), lay.local(conf.theta))
    parts = np.zeros(4)
    its = 0
    for k in range(STEPS + 1):              # step 0 is the warm-up (numba, FFTW plans)
        tk = np.zeros(4)
        for stage in range(2):
            t0 = time.perf_counter()
            q, theta = y.reshape(-1, 7)[:, :3], y.reshape(-1, 7)[:, 3:]
            problem.update(q, theta)
            t1 = time.perf_counter()
            F = sed.forces(q)
            t2 = time.perf_counter()
            U = problem.solve(F)
            t3 = time.perf_counter()
            tk[:3] += (t1 - t0, t2 - t1, t3 - t2)
            if k > 0:
                its += problem.last["iterations"]
            y = y + 0.5 * DT_SIM * np.concatenate([U[:, :3], np.zeros((len(U), 4))], axis=1).ravel()
        t0 = time.perf_counter()
        state, Ug = lay.allgather_bodies(y.reshape(-1, 7)), lay.allgather_bodies(U)
        if writer is not None:
            writer.append(k, 0.0, state[:, :3], state[:, 3:], Ug[:, :3], Ug[:, 3:], 0, 0.0)
            writer.flush()
        tk[3] = time.perf_counter() - t0
        if k > 0:
            parts += tk
    if writer is not None:
        writer.close()
    problem.destroy()
    return parts / STEPS, its / (2 * STEPS)


def _frame_writer(app, path, n_bodies):
    """A trajectory writer on rank 0 (None elsewhere) with placeholder attributes."""
    if app.rank != 0:
        return None
    attrs = {k: 0 for k in trajio.REQUIRED_ATTRS}
    attrs.update(code_version="bench", options="", ts_type="rk", mobility="periodic", case="bench")
    shapes = [dict(name="body", a=1.0, volume=1.0, U0=1.0, U_St=1.0, r_ref=np.zeros((1, 3)))]
    return trajio.TrajectoryWriter(path, attrs, shapes, np.zeros(n_bodies, dtype=int))
