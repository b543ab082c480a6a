"""Initial configurations of a run: from -rmb_config, or equilibrium hard particles by MC."""
import warnings

import numpy as np

from .configuration import Configuration, read_configuration
from .errors import UserError
from .packing import PackingError, HardShape, equilibrium_configuration, overlap_depths
from .shapes import parse_species

__all__ = ["hard_shape", "initial_configuration", "check_overlaps"]


def hard_shape(shape):
    """The hard-particle geometry of a body model for the Monte Carlo
    (docs/numerics.md#monte-carlo-initial-states)."""
    if shape.kind == "cube":
        return HardShape.cube(shape.size)
    return HardShape.sphere(shape.size)


def initial_configuration(config):
    """(Configuration, L, report) from -rmb_config or -rmb_shapes/-rmb_phi/-rmb_L/-rmb_seed."""
    if config.config:
        conf = read_configuration(config.config, config.blob_radius, config.eta, config.frame)
        counts = np.bincount(conf.species, minlength=len(conf.shapes))
        vol = sum(s.volume * c for s, c in zip(conf.shapes, counts))
        if config.mobility == "free":
            L = 0.0
        elif config.L > 0:
            L = config.L
        elif config.phi > 0:
            L = (vol / config.phi) ** (1 / 3)
        elif conf.L > 0:
            L = conf.L
        else:
            raise UserError("give the box with -rmb_L or -rmb_phi")
        check_overlaps(conf, L, config.allow_overlaps)
        return conf, L, f"read {conf.n_bodies} bodies from {config.config}"
    shapes, counts = parse_species(config.shapes, config.blob_radius, config.eta)
    if config.L <= 0 and config.phi <= 0:
        raise UserError("give the volume fraction -rmb_phi (or the box side -rmb_L)")
    vol = sum(s.volume * c for s, c in zip(shapes, counts))
    L = config.L if config.L > 0 else (vol / config.phi) ** (1 / 3)
    option = "-rmb_L" if config.L > 0 else "-rmb_phi"
    try:
        packing = equilibrium_configuration([hard_shape(s) for s in shapes], counts, L, config.seed,
                                            sweeps=config.mc_sweeps)
    except PackingError as exc:
        raise UserError(f"{option} {exc}") from None
    conf = Configuration(shapes, packing.species, packing.q, packing.theta)
    return conf, L, "Monte Carlo: " + packing.summary()


def check_overlaps(conf, L, allow=False):
    """UserError naming the first pair of overlapping bodies (their file lines and the overlap
    depth) judged with the Monte Carlo's hard-particle geometry (hard_shape, pyrmb.packing),
    with the minimum image in a periodic box of side L > 0; with `allow`, a warning instead."""
    hard = [hard_shape(s) for s in conf.shapes]
    found = overlap_depths(conf.q, conf.theta, conf.species, hard, L)
    if not found:
        return
    where = conf.where or tuple(f"body {i}" for i in range(conf.n_bodies))
    i, j, depth = found[0]
    names = [conf.shapes[conf.species[k]].name for k in (i, j)]
    text = (f"{where[i]} and {where[j]}: the bodies ({names[0]}, {names[1]}) overlap by "
            f"{depth:.4g} R (hard-particle geometry of the Monte Carlo"
            f"{', minimum image' if L > 0 else ''})"
            + (f"; {len(found)} overlapping pairs in all" if len(found) > 1 else ""))
    if not allow:
        raise UserError(text + "; -rmb_allow_overlaps accepts them")
    warnings.warn(f"{text}; accepted (-rmb_allow_overlaps)", UserWarning, stacklevel=2)
