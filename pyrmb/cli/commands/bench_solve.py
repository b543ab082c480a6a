"""bench solve: free-space mobility products and solves for 125 spheres and 125 cubes.

For a random non-overlapping cluster at local phi = 0.1: ms per mobility product, GMRES
iterations to rtol 1e-6 and seconds per solve under every solvers/*.opts preset, peak memory.
"""

import dataclasses
import logging
import os
import time

from pyrmb.bodies.clusters import random_cluster
from pyrmb.bodies.configuration import Configuration
from pyrmb.solve.presets import list_presets
from pyrmb.bodies.shapes import load_shape
from pyrmb.dynamics.system import System
from pyrmb.cli.commands.bench_cases import peak_memory_mb

_log = logging.getLogger(__name__)

CASES = (("sphere42", 125), ("cube125", 125))
CLUSTER_PHI = 0.1
#: The mobility tolerance of every preset's solve (the preset's own is replaced).
RTOL = 1e-6
#: Presets skipped by the benchmark (tolerance variants measure nothing new here).
SKIP = ("loose.opts", "tight.opts")


def main(app):
    """Print the free-space products and solves of the clusters under every preset."""
    config = dataclasses.replace(app.config, mobility="free")
    _log.info(
        f"# bench solve: free-space RPY, random cluster at local phi = {CLUSTER_PHI}, "
        f"{app.size} rank(s), NUMBA threads {os.environ.get('NUMBA_NUM_THREADS', 'default')}"
    )
    for name, count in CASES:
        shape = load_shape(name)
        q, theta, species = random_cluster([shape], [count], CLUSTER_PHI, seed=1)
        system = System(app.comm, config, Configuration([shape], species, q, theta), 0.0)
        lay = system.layout
        problem = system.update()
        x, y = problem.M.createVecs()
        x.setRandom()
        problem.M.mult(x, y)  # warm-up (numba compile)
        reps = 3
        t0 = time.perf_counter()
        for _ in range(reps):
            problem.M.mult(x, y)
        ms = 1e3 * (time.perf_counter() - t0) / reps
        _log.info(f"\n## {count} x {name} = {lay.n_blobs} blobs: {ms:.1f} ms per mobility product")
        _log.info(f"  {'preset':<22s} {'its':>5s} {'s/solve':>9s} {'ms/it':>8s}")
        F = lay.local(system.loads)
        for k, path in enumerate(p for p in list_presets() if os.path.basename(p) not in SKIP):
            prob = system.new_problem(prefix=f"bench{k}_", preset=path, petsc_options={"ksp_rtol": RTOL})
            system.update(prob)
            t0 = time.perf_counter()
            prob.solve(F, zero_guess=True)
            dt = time.perf_counter() - t0
            its = prob.last["iterations"]
            _log.info(f"  {os.path.basename(path):<22s} {its:5d} {dt:9.3f} {1e3 * dt / max(its, 1):8.1f}")
            prob.destroy()
        system.destroy()
    mem = app.comm.allreduce(peak_memory_mb())
    _log.info(f"\n# peak memory (sum over ranks): {mem:.0f} MB")
    return 0
