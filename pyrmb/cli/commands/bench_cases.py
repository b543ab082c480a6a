"""The cases and helpers shared by the benchmarks.

The cases and helpers shared by the benchmarks (``bench``, ``bench_solve``, ``bench_mobility``,
``bench_step``).

The dispatcher :mod:`pyrmb.cli.commands.bench` and its sub-benchmarks all import from here, so no
sub-benchmark imports the dispatcher that imports it.
"""

import dataclasses
import resource

__all__ = ["PERIODIC_CASES", "peak_memory_mb", "periodic_case"]

#: The periodic benchmark cases (docs/architecture.md#benchmarks): (species, phi).
PERIODIC_CASES = [("sphere42:125", 0.1), ("sphere42:125", 0.4), ("cube125:125", 0.1), ("cube125:125", 0.4)]
#: ``ru_maxrss`` is in KiB on Linux; KiB per MiB.
_KIB_PER_MIB = 1024.0


def peak_memory_mb():
    """Peak resident memory of this process.

    Returns
    -------
    float
        The peak resident set size in MiB (``getrusage`` of this process).
    """
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / _KIB_PER_MIB


def periodic_case(app, shapes, phi, tol):
    """Build one periodic benchmark case: the Monte Carlo state of seed 1 in a periodic box.

    Parameters
    ----------
    app : pyrmb.cli.app.App
        The command's application (communicator and frozen config).
    shapes : str
        The species, as ``-rmb_shapes`` takes them (``"sphere42:125"``).
    phi : float
        Volume fraction of the bodies, in (0, ``pyrmb.bodies.packing.PHI_MAX``].
    tol : float
        Ewald tolerance of the periodic backend (``-rmb_ewald_tol``).

    Returns
    -------
    config : pyrmb.options.Config
        The app's config with the case's shapes, phi, seed 1 and the periodic backend.
    conf : pyrmb.bodies.configuration.Configuration
        The Monte Carlo configuration (M bodies).
    L : float
        Side of the periodic box, in units of R.
    problem : pyrmb.solve.saddle.MobilityProblem
        The mobility problem, already updated to ``conf``.
    """
    from pyrmb.dynamics.initial import initial_configuration
    from pyrmb.dynamics.system import make_problem

    c = dataclasses.replace(
        app.config, shapes=shapes, phi=phi, L=0.0, config="", mobility="periodic", ewald_tol=tol, seed=1
    )
    conf, L, _ = initial_configuration(c)
    problem = make_problem(app.comm, c, conf.shapes, conf.species, L)
    lay = problem.layout
    problem.update(lay.local(conf.q), lay.local(conf.theta))
    return c, conf, L, problem
