"""Initial configurations of a run and their box: from -rmb_config, or equilibrium hard particles by MC.

:func:`box_side` is the periodic box side the options give a configuration (-rmb_L, -rmb_phi or
the L a file recorded); :func:`initial_configuration` the run's start; :func:`check_overlaps`
the test of a file's bodies with the Monte Carlo's hard-particle geometry (:func:`hard_shape`).
Plain values only (no PETSc, no MPI): ``init`` and the memory estimate use it without the solver
stack.
"""

import logging
import time
import warnings

import numpy as np

from pyrmb.bodies.configuration import Configuration, read_configuration
from pyrmb.errors import UserError
from pyrmb.log import LARGE_BODIES, PROGRESS, SLOW_STAGE_SECONDS
from pyrmb.bodies.packing import PackingError, HardShape, equilibrium_configuration, overlap_depths
from pyrmb.bodies.packing import box_side as packing_box_side
from pyrmb.bodies.shapes import parse_species

__all__ = ["box_side", "hard_shape", "initial_configuration", "check_overlaps"]

_log = logging.getLogger(__name__)


def box_side(config, shapes, counts, recorded=0.0):
    """The periodic box side of a configuration from the options.

    Parameters
    ----------
    config : pyrmb.options.Config
        ``mobility``, ``L`` and ``phi`` are used.
    shapes : list of pyrmb.bodies.shapes.Shape
    counts : sequence of int, (S,)
        Bodies per species.
    recorded : float, optional
        The L recorded in an .h5 configuration (0: none).

    Returns
    -------
    float
        -rmb_L, else (sum_s N_s V_s / phi)^(1/3) from -rmb_phi (docs/numerics.md#units),
        else `recorded`; 0 for free space.

    Raises
    ------
    UserError
        A periodic box with none of the three.
    """
    if config.mobility == "free":
        return 0.0
    if config.L > 0:
        return config.L
    if config.phi > 0:
        return packing_box_side(shapes, counts, config.phi)
    if recorded > 0:
        return recorded
    raise UserError("-rmb_mobility periodic needs the box: give -rmb_L or -rmb_phi")


def hard_shape(shape):
    """The hard-particle geometry of a body model for the Monte Carlo.

    The hard-particle geometry of a body model for the Monte Carlo
    (docs/numerics.md#monte-carlo-initial-states).
    """
    if shape.kind == "cube":
        return HardShape.cube(shape.size)
    return HardShape.sphere(shape.size)


def initial_configuration(config):
    """The run's initial configuration from the options.

    Parameters
    ----------
    config : pyrmb.options.Config
        -rmb_config (a file), else -rmb_shapes at -rmb_phi or -rmb_L with -rmb_seed and
        -rmb_mc_sweeps (the Monte Carlo).

    Returns
    -------
    conf : pyrmb.bodies.configuration.Configuration
    L : float
        Box side: of a file, :func:`box_side` (0 for free space); of the Monte Carlo, -rmb_L or
        (sum_s N_s V_s / phi)^(1/3) (packing.box_side), also in free space (the box the bodies
        were made in).
    report : str
        Where the configuration came from.

    Raises
    ------
    UserError
        A bad file, a missing box or volume fraction, a state the Monte Carlo cannot make
        (naming the flag that set the box), overlapping bodies in a file.
    """
    if config.config:
        conf = read_configuration(config.config, config.blob_radius, config.eta, config.frame)
        counts = np.bincount(conf.species, minlength=len(conf.shapes))
        L = box_side(config, conf.shapes, counts, conf.L)
        check_overlaps(conf, L, config.allow_overlaps)
        return conf, L, f"read {conf.n_bodies} bodies from {config.config}"
    shapes, counts = parse_species(config.shapes, config.blob_radius, config.eta)
    if config.L <= 0 and config.phi <= 0:
        raise UserError("give the volume fraction -rmb_phi (or the box side -rmb_L)")
    L = config.L if config.L > 0 else packing_box_side(shapes, counts, config.phi)
    option = "-rmb_L" if config.L > 0 else "-rmb_phi"
    large, t0 = sum(counts) > LARGE_BODIES, time.time()
    if large:
        _log.log(
            PROGRESS,
            f"# set-up: Monte Carlo of {sum(counts)} bodies in L = {L:.6g}, {config.mc_sweeps} sweeps",
        )
    try:
        packing = equilibrium_configuration(
            [hard_shape(s) for s in shapes], counts, L, config.seed, sweeps=config.mc_sweeps
        )
    except PackingError as exc:
        raise UserError(f"{option} {exc}") from None
    if large or time.time() - t0 > SLOW_STAGE_SECONDS:
        _log.log(PROGRESS, f"# set-up: Monte Carlo done in {time.time() - t0:.1f} s")
    conf = Configuration(shapes, packing.species, packing.q, packing.theta)
    return conf, L, "Monte Carlo: " + packing.summary()


def check_overlaps(conf, L, allow=False):
    """Check a configuration for overlapping bodies.

    UserError naming the first pair of overlapping bodies (their file lines and the overlap
    depth) judged with the Monte Carlo's hard-particle geometry (hard_shape, pyrmb.bodies.packing),
    with the minimum image in a periodic box of side L > 0; with `allow`, a warning instead.
    """
    hard = [hard_shape(s) for s in conf.shapes]
    found = overlap_depths(conf.q, conf.theta, conf.species, hard, L)
    if not found:
        return
    where = conf.where or tuple(f"body {i}" for i in range(conf.n_bodies))
    i, j, depth = found[0]
    names = [conf.shapes[conf.species[k]].name for k in (i, j)]
    text = (
        f"{where[i]} and {where[j]}: the bodies ({names[0]}, {names[1]}) overlap by "
        f"{depth:.4g} R (hard-particle geometry of the Monte Carlo"
        f"{', minimum image' if L > 0 else ''})"
        + (f"; {len(found)} overlapping pairs in all" if len(found) > 1 else "")
    )
    if not allow:
        raise UserError(text + "; -rmb_allow_overlaps accepts them")
    warnings.warn(f"{text}; accepted (-rmb_allow_overlaps)", UserWarning, stacklevel=2)
