"""Peak memory per rank of a run, estimated before its set-up; the refusal of a run that cannot fit.

``estimate_items`` gives the named per-item costs of one rank: a fixed base, the transients of
the Ewald set-up, bytes per blob, per real-space pair, per Ewald grid point and per body;
``estimate_peak_bytes`` (``peak_of``) adds them up, the larger of the Ewald set-up's
transients and the sized items (blobs, pairs, grid) counting, since the latter reuse the
memory the former freed.  The constants were measured: peak RSS of short runs of sphere42 and
cube125 bodies on one rank, fitted by least squares (``studies/bench/memory_model.py``; the
table is in docs/performance.md#memory-per-rank-the-estimate-before-set-up).

``check_memory`` (in ``before_setup``, the run's call before anything large is allocated: before
the output folder, the Monte Carlo and the mobility problem) takes the counts and the box from
the options and the Ewald parameters as the backend will choose them
(``periodic.parameters.choose_parameters``, whose cut-off scans the backend then reuses), and
compares the estimate with the memory available per rank (MemAvailable of /proc/meminfo, or
``PYRMB_MEMORY_AVAILABLE_MB``, shared among the ranks of the node): a UserError naming both when
it cannot fit (docs/reliability.md#memory-before-set-up).
"""

import logging
import math
import os

import numpy as np

from pyrmb.errors import UserError
from pyrmb.log import LARGE_BODIES, LOGGER_NAME, PROGRESS

__all__ = [
    "estimate_items",
    "estimate_peak_bytes",
    "peak_of",
    "run_estimate",
    "available_bytes",
    "check_memory",
    "before_setup",
    "MEMORY_VARIABLE",
]

# Measured on the development machine (studies/bench/memory_model.py --fit; the table is in
# docs/performance.md#memory-per-rank-the-estimate-before-set-up), peak RSS of short runs:
#: Bytes per rank whatever the size: the interpreter with numpy, scipy, h5py and numba, the
#: compiled kernels, petsc4py/PETSc and MPI, the options and the reference-speed solves.
BASE_BYTES = 245e6
#: Bytes of the transients of the periodic backend's set-up (the quadrature of the real-space
#: kernel tables in chunks of 4e6 nodes, the cut-off scans): freed before the pair list and
#: the grid are made, which then reuse that memory, so the larger of the two counts.
EWALD_SETUP_BYTES = 150e6
#: Bytes per blob (of the rank's share): the Krylov vectors of FGMRES (3 doubles per blob per
#: vector, allocated as the iterations need them, up to twice the restart), the blob rows of K
#: and K^T, positions, forces and the spreading weights.
BLOB_BYTES = 2.0e3
#: Bytes per real-space pair within r_c (counted in both directions, as EwaldParameters.n_pairs):
#: the Verlet candidates within (1 + SKIN_OVER_RC) r_c, stored once per pair (30 bytes a slot),
#: and the transients of the list build.
PAIR_BYTES = 21.0
#: Bytes per Ewald grid point and blob radius: the spread grid (3 reals), its transform (3
#: complex on half the points), the FFTW buffers and the k-space scaling.
GRID_POINT_BYTES = 160.0
#: Bytes per body, on every rank (not shared out): the Monte Carlo state and cell lists, the
#: state and loads of all bodies, the trajectory frame (small: not fitted).
BODY_BYTES = 2.0e3

_log = logging.getLogger(__name__)

#: Environment variable overriding the memory available on this node (MB; the
#: MemAvailable of /proc/meminfo otherwise), shared among its ranks.
MEMORY_VARIABLE = "PYRMB_MEMORY_AVAILABLE_MB"
#: Where Linux reports the memory available for new allocations.
MEMINFO = "/proc/meminfo"
#: Bytes of an MB (the unit of MEMORY_VARIABLE) and of a GB (the unit of the messages).
MB, GB = 1e6, 1e9
#: The largest rank count a refusal suggests.
MOST_RANKS = 1 << 16


def estimate_items(*, n_blobs, n_bodies, L=0.0, grid=0, support=0, r_c=0.0, n_species=1, ranks=1):
    """The named per-item costs of one rank's peak memory.

    Parameters
    ----------
    n_blobs : int
        Blobs of all bodies.
    n_bodies : int
        Bodies.
    L : float, optional
        Periodic box side (units of R); 0 for free space (no grid, no pairs, no Ewald set-up).
    grid : int, optional
        Ewald grid points per axis M (0: none, free space).
    support : int, optional
        Nodes per axis of the spreading window P (P // 2 ghost planes on each side of a rank's
        slab of the grid).
    r_c : float, optional
        Real-space cut-off radius (units of R; 0: no pair list).
    n_species : int, optional
        Distinct blob radii (one grid each).
    ranks : int, optional
        MPI ranks sharing the blobs, the pairs and the grid planes.

    Returns
    -------
    dict
        {item: bytes}: ``base``, ``ewald_setup`` (0 without a grid), ``blobs``, ``pairs``,
        ``grid``, ``bodies``.  The peak is not their plain sum: see :func:`estimate_peak_bytes`.
    """
    ranks = max(int(ranks), 1)
    pairs = 0.0
    if L > 0 and r_c > 0:
        pairs = n_blobs * (n_blobs / L**3) * 4.0 / 3.0 * math.pi * r_c**3
    points = 0.0
    if grid:
        planes = min(grid / ranks + 2 * (support // 2), grid) if ranks > 1 else grid
        points = n_species * planes * grid * grid
    return {
        "base": BASE_BYTES,
        "ewald_setup": EWALD_SETUP_BYTES if grid else 0.0,
        "blobs": BLOB_BYTES * n_blobs / ranks,
        "pairs": PAIR_BYTES * pairs / ranks,
        "grid": GRID_POINT_BYTES * points,
        "bodies": BODY_BYTES * n_bodies,
    }


def peak_of(items):
    """The peak (bytes) of estimate_items' costs.

    base + bodies + the larger of the Ewald set-up's transients and the sized items (blobs,
    pairs, grid): the transients are freed before the sized items are made, and the sized items
    reuse that memory (measured: runs of up to ~10^4 blobs peak at base + ewald_setup).
    """
    sized = items["blobs"] + items["pairs"] + items["grid"]
    return items["base"] + items["bodies"] + max(items["ewald_setup"], sized)


def estimate_peak_bytes(*, n_blobs, n_bodies, L=0.0, grid=0, support=0, r_c=0.0, n_species=1, ranks=1):
    """The estimated peak memory of one rank (bytes), from the items of ``estimate_items``.

    Parameters
    ----------
    n_blobs, n_bodies, L, grid, support, r_c, n_species, ranks
        As for :func:`estimate_items`.

    Returns
    -------
    float
        Bytes per rank: :func:`peak_of` the items.
    """
    return peak_of(
        estimate_items(
            n_blobs=n_blobs,
            n_bodies=n_bodies,
            L=L,
            grid=grid,
            support=support,
            r_c=r_c,
            n_species=n_species,
            ranks=ranks,
        )
    )


def _bodies(config):
    """(shapes, counts, L) of the run's options, without the Monte Carlo.

    The counts of -rmb_shapes (or of the -rmb_config file) and the box side of -rmb_L or
    -rmb_phi (initial.initial_configuration and initial.box_side choose it the same way).
    """
    from pyrmb.dynamics.initial import box_side
    from pyrmb.bodies.packing import box_side as packing_box_side
    from pyrmb.bodies.shapes import parse_species

    if config.config:
        from pyrmb.bodies.configuration import read_configuration

        conf = read_configuration(config.config, config.blob_radius, config.eta, config.frame)
        counts = np.bincount(conf.species, minlength=len(conf.shapes))
        return list(conf.shapes), counts, box_side(config, conf.shapes, counts, conf.L)
    shapes, counts = parse_species(config.shapes, config.blob_radius, config.eta)
    if config.L <= 0 and config.phi <= 0:
        raise UserError("no box: neither -rmb_L nor -rmb_phi")  # initial_configuration says so
    if config.mobility == "free":
        L = 0.0
    else:
        L = config.L if config.L > 0 else packing_box_side(shapes, counts, config.phi)
    return shapes, counts, L


def run_estimate(config, ranks=1):
    """The estimate of a run of these options, before its set-up.

    Parameters
    ----------
    config : pyrmb.options.Config
        -rmb_shapes (or -rmb_config), -rmb_phi or -rmb_L, -rmb_mobility, -rmb_ewald_tol,
        -rmb_ewald_xi, -rmb_ewald_window.
    ranks : int, optional
        MPI ranks of the run.

    Returns
    -------
    dict
        ``bytes`` (per rank), ``items`` (estimate_items), ``kw`` (its arguments), ``n_blobs``,
        ``n_bodies``, ``L``, ``grid`` (points per axis, 0 for free space), ``n_pairs``
        (real-space pairs within r_c, both directions).

    Raises
    ------
    UserError
        The options give no system (bad shapes or file, no box): the run's own checks report
        the same later.
    """
    shapes, counts, L = _bodies(config)
    n_bodies = int(sum(counts))
    n_blobs = int(sum(int(c) * s.n_blobs for s, c in zip(shapes, counts)))
    radii = sorted({float(s.a) for s in shapes})
    grid = support = 0
    r_c = n_pairs = 0.0
    if config.mobility == "periodic" and L > 0:
        from pyrmb.mobility.periodic.parameters import (
            choose_parameters,
        )  # not for free space: its modules cost memory

        p = choose_parameters(
            L,
            radii,
            config.ewald_tol,
            n_blobs,
            config.eta,
            config.ewald_xi or None,
            nranks=ranks,
            memory_limit=math.inf,
            window=config.ewald_window,
        )
        grid, support, r_c, n_pairs = p.M, p.P, p.r_c, p.n_pairs
    kw = dict(
        n_blobs=n_blobs,
        n_bodies=n_bodies,
        L=L if grid else 0.0,
        grid=grid,
        support=support,
        r_c=r_c,
        n_species=len(radii),
        ranks=ranks,
    )
    items = estimate_items(**kw)
    return dict(
        kw=kw,
        bytes=peak_of(items),
        items=items,
        n_blobs=n_blobs,
        n_bodies=n_bodies,
        L=L,
        grid=grid,
        n_pairs=n_pairs,
    )


def available_bytes(environ=None, meminfo=MEMINFO):
    """The memory available on this node (bytes), or None when unknown.

    Parameters
    ----------
    environ : mapping, optional
        Default ``os.environ``: MEMORY_VARIABLE (MB) wins over the file.
    meminfo : str, optional
        The file with the ``MemAvailable:`` line (kB).

    Returns
    -------
    (float, str) or None
        The bytes and where they came from.

    Raises
    ------
    UserError
        MEMORY_VARIABLE is set but is not a positive number.
    """
    environ = os.environ if environ is None else environ
    given = environ.get(MEMORY_VARIABLE, "").strip()
    if given:
        try:
            mb = float(given)
        except ValueError:
            mb = math.nan
        if not (mb > 0 and math.isfinite(mb)):
            raise UserError(f"{MEMORY_VARIABLE}={given}: not a positive number of MB")
        return mb * MB, MEMORY_VARIABLE
    try:
        with open(meminfo) as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0, "MemAvailable"
    except (OSError, ValueError, IndexError):
        pass
    return None


def node_ranks(comm):
    """Ranks of `comm` on this node (its MPI shared-memory split)."""
    from mpi4py import MPI

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        return node.Get_size()
    finally:
        node.Free()


def ranks_needed(est, per_rank, most=MOST_RANKS):
    """The fewest ranks whose share of the estimate fits in `per_rank` bytes each, or None.

    Parameters
    ----------
    est : dict
        run_estimate's result (its ``kw``: the counts and Ewald parameters, which do not depend on
        the rank count).
    per_rank : float
        Bytes available to each rank.
    most : int, optional
        The largest rank count tried.

    Returns
    -------
    int or None
    """
    ranks = est["kw"]["ranks"]
    while ranks <= most:
        if estimate_peak_bytes(**{**est["kw"], "ranks": ranks}) <= per_rank:
            return ranks
        ranks *= 2
    return None


def bodies_that_fit(est, per_rank):
    """About how many bodies fit in `per_rank` bytes on the same ranks (0: not even the base).

    The sized items (blobs, pairs, grid) grow in proportion to the body count at a fixed volume
    fraction (the box grows with it); with a fixed box (-rmb_L) the pairs grow faster, so this
    is then an upper bound.
    """
    items = est["items"]
    sized = items["blobs"] + items["pairs"] + items["grid"]
    room = per_rank - items["base"] - items["bodies"]
    if room <= items["ewald_setup"] or sized <= 0:
        return 0
    return int(est["n_bodies"] * min(room / sized, 1.0))


def check_memory(comm, config):
    """Refuse a run whose estimated peak memory per rank exceeds the memory available per rank.

    Collective: every rank computes the same estimate and takes the smallest memory per rank
    over the ranks (each node's MemAvailable shared among its ranks), so all refuse together.

    Parameters
    ----------
    comm : mpi4py communicator
        The run's ranks.
    config : pyrmb.options.Config

    Returns
    -------
    dict or None
        run_estimate's result with ``available`` (bytes per rank), or None when the options give
        no system (the run's own checks report that later) or the memory is unknown.

    Raises
    ------
    UserError
        ``the set-up would need about X GB per rank (...), but Y GB are available per rank
        (...)``, with the body count and the rank count that would fit.
    """
    from mpi4py import MPI

    try:
        est = run_estimate(config, comm.size)
    except (UserError, ValueError, OSError):  # the run's own checks report these as before
        est = None
    found = available_bytes()
    shared = node_ranks(comm)
    mine = (math.inf, 0.0, shared, "") if found is None else (found[0] / shared, found[0], shared, found[1])
    per_rank, node, shared, source = comm.allreduce(mine, op=MPI.MIN)
    if est is None or not math.isfinite(per_rank):
        return None
    est["available"] = per_rank
    if est["bytes"] <= per_rank:
        return est
    items = est["items"]
    fixed = items["base"] + items["bodies"] + items["ewald_setup"]
    parts = [f"{est['n_blobs']} blobs {_size(items['blobs'])}"]
    if est["grid"]:
        parts.append(f"{est['n_pairs']:.3g} real-space pairs {_size(items['pairs'])}")
        parts.append(f"Ewald grid {est['grid']}^3 {_size(items['grid'])}")
    parts.append(f"base and body states {_size(items['base'] + items['bodies'])}")
    if per_rank < fixed:
        change = (
            f"even a rank's fixed part (the interpreter, PETSc, the kernels and their set-up: "
            f"{_size(fixed)}) does not fit: run fewer ranks on the node, or free memory"
        )
    else:
        fewer, more = bodies_that_fit(est, per_rank), ranks_needed(est, per_rank)
        change = (
            "use " + (f"fewer bodies (about {fewer} fit)" if fewer else "fewer bodies") + " or more ranks"
        )
        change += (
            f" on more nodes (about {more} ranks with {_size(per_rank)} each)" if more else " on more nodes"
        )
    raise UserError(
        f"the set-up would need about {_size(est['bytes'])} per rank for {est['n_bodies']} bodies on "
        f"{comm.size} rank(s) ({'; '.join(parts)}), but {_size(per_rank)} are available per rank "
        f"({source} {_size(node)} on the node, {shared} rank(s) there); nothing was started: {change} "
        "(docs/reliability.md#memory-before-set-up)"
    )


def _size(nbytes):
    """Bytes as text: ``12.3 GB``, or ``456 MB`` below a tenth of a GB."""
    return f"{nbytes / GB:.3g} GB" if nbytes >= 0.1 * GB else f"{nbytes / MB:.3g} MB"


def before_setup(comm, config):
    """The run's check before its set-up (collective): check_memory, then the progress lines.

    Unless -rmb_quiet, the set-up progress lines (log.PROGRESS: the Monte Carlo, the backend,
    the first solve) are switched on for this process, and for a large system (more than
    log.LARGE_BODIES bodies) the estimate is the first of them.

    Parameters
    ----------
    comm : mpi4py communicator
    config : pyrmb.options.Config

    Raises
    ------
    UserError
        As check_memory: the run cannot fit.
    """
    est = check_memory(comm, config)
    if config.quiet:
        return
    logging.getLogger(LOGGER_NAME).setLevel(PROGRESS)
    if est is not None and est["n_bodies"] > LARGE_BODIES:
        _log.log(
            PROGRESS,
            f"# set-up: estimated peak memory {_size(est['bytes'])} per rank, {_size(est['available'])} "
            f"available per rank ({est['n_bodies']} bodies, {est['n_blobs']} blobs)",
        )
