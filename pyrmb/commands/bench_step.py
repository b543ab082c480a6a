"""bench step: seconds per rk2a time step of periodic sedimentation, with its parts.

125 spheres and 125 cubes at phi = 0.1 and 0.4, Ewald tolerance 1e-4 and 1e-6, MC initial
states.  A step is two RHS evaluations (rk2a): configuration update (blobs, K, Ewald set-up),
forces (gravity + steric), mobility solve (warm-started), plus the I/O of one frame.
"""
import dataclasses
import os
import tempfile
import time

import numpy as np

from ..dynamics import Sedimentation, pack_state
from ..initial import initial_configuration
from ..system import external_loads, make_problem
from .. import trajio
from .bench_solve import peak_memory_mb

CASES = [("sphere42:125", 0.1), ("sphere42:125", 0.4), ("cube125:125", 0.1), ("cube125:125", 0.4)]
TOLERANCES = (1e-4, 1e-6)
STEPS = 3
#: Time step in code units: about 0.05 t_s, since t_s = R/U0 is about 20 for f = 1, eta = 1.
DT_SIM = 1.0


def main(app):
    app.say(f"# bench step: periodic RPY, rk2a (2 solves/step), {STEPS} timed steps after one warm-up, "
            f"{app.size} rank(s), mobility KSP rtol from -mob_ksp_rtol (default 1e-6)")
    app.say(f"  {'bodies':<13s} {'phi':>4s} {'tol':>6s} {'s/step':>7s} {'update':>7s} {'forces':>7s} "
            f"{'solve':>7s} {'I/O':>7s} {'its/solve':>9s}")
    for shapes, phi in CASES:
        for tol in TOLERANCES:
            c = dataclasses.replace(app.config, shapes=shapes, phi=phi, L=0.0, config="",
                                    mobility="periodic", ewald_tol=tol, seed=1)
            conf, L, _ = initial_configuration(c)
            problem = make_problem(app.comm, c, conf.shapes, conf.species, L)
            lay = problem.layout
            sed = Sedimentation(problem, lay.local(external_loads(c, conf.n_bodies)), L, c.psi0, c.steric_b)
            y = pack_state(lay.local(conf.q), lay.local(conf.theta))
            dt = DT_SIM
            parts = np.zeros(4)
            its = 0
            for k in range(STEPS + 1):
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
                    y = y + 0.5 * dt * np.concatenate([U[:, :3], np.zeros((len(U), 4))], axis=1).ravel()
                t0 = time.perf_counter()
                _write_frame(app, lay, y, U)
                tk[3] = time.perf_counter() - t0
                if k > 0:
                    parts += tk
            parts /= STEPS
            app.say(f"  {shapes:<13s} {phi:4.2f} {tol:6.0e} {parts.sum():7.3f} {parts[0]:7.3f} {parts[1]:7.3f} "
                    f"{parts[2]:7.3f} {parts[3]:7.3f} {its / (2 * STEPS):9.1f}")
            problem.destroy()
    app.say(f"# peak memory (sum over ranks): {app.comm.allreduce(peak_memory_mb()):.0f} MB")
    return 0


_tmp = {}


def _write_frame(app, lay, y, U):
    state = lay.allgather_bodies(y.reshape(-1, 7))
    Ug = lay.allgather_bodies(U)
    if app.rank != 0:
        return
    if "w" not in _tmp or _tmp["w"].n_bodies != lay.n_bodies:
        d = tempfile.mkdtemp(prefix="pyrmb_bench_")
        attrs = {k: 0 for k in trajio.REQUIRED_ATTRS}
        attrs.update(code_version="bench", options="", ts_type="rk", mobility="periodic", case="bench")
        shapes = [dict(name="body", a=1.0, volume=1.0, U0=1.0, U_St=1.0, r_ref=np.zeros((1, 3)))]
        _tmp["w"] = trajio.TrajectoryWriter(os.path.join(d, "trajectory.h5"), attrs, shapes,
                                            np.zeros(lay.n_bodies, dtype=int))
    _tmp["w"].append(0, 0.0, state[:, :3], state[:, 3:], Ug[:, :3], Ug[:, 3:], 0, 0.0)
    _tmp["w"].flush()
