"""The paper's observables, computed with numpy from trajectory arrays.

Conventions (see ``docs/formats.md`` and ``docs/numerics.md#analysis-definitions``):

- Gravity points along -z, so the settling velocity of body i is ``w_i = -u_iz`` (positive when
  falling) and a body moves *against* gravity when ``u_iz > 0``.
- Velocities are normalised by ``U0`` (the isolated first species in the same periodic box),
  times by ``t_s = R / U0`` with R = 1.
- A *group* is the whole suspension (``"all"``) or one species; the statistics are computed for
  every group.  ``U_sed`` of a group is the mean of ``w`` over its bodies and over the frames after
  the transient; ``sigma_par = <(w - U_sed)^2>^1/2 / U_sed`` and
  ``sigma_perp = <u_x^2 + u_y^2>^1/2 / U_sed`` (averages over bodies and frames of that run),
  ``Gamma = sigma_par / sigma_perp`` and ``N_Uz = 100 <[u_z > 0]>`` (per cent).
- Ensemble values are the mean over runs with the standard error ``std(ddof=1)/sqrt(runs)``;
  with a single run the error comes from ``N_BATCHES`` consecutive time batches instead.

The means over runs and batches and the transient are in :mod:`pyrmb.analysis.averaging`, the
pair statistics (g(r), g(z, r)) in :mod:`pyrmb.analysis.pair_statistics`, the settling laws and
guides in :mod:`pyrmb.analysis.settling_laws`; all are re-exported here, so ``observables.X``
reaches every statistic of the analysis.

Long trajectories are read in blocks of frames (``BLOCK_FRAMES``), so memory stays bounded:
one pass collects per-frame moments (from which U_sed(t), sigma and N_Uz follow for any
transient), a second pass histograms U_z / U_sed for the PDF.  Pair statistics use at most
``max_frames`` evenly spaced frames after the transient.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pyrmb.analysis.averaging import (
    MSER_BATCHES,
    batch_error,
    common_time_grid,
    detect_transient,
    ensemble_mean,
    ensemble_series,
    transient_index,
)
from pyrmb.analysis.pair_statistics import coordination_number, pair_distribution, rdf_peak
from pyrmb.analysis.settling_laws import (
    batchelor,
    PAPER_RICHARDSON_ZAKI_N,
    SQRT_PHI_GUIDE_PHI_MAX,
    SQRT_PHI_INSET_PHI_MAX,
    fit_richardson_zaki,
    hayakawa_ichiki,
    richardson_zaki,
    sqrt_phi_guide,
    upward_fraction_gaussian,
)
from pyrmb.errors import UserError

__all__ = [
    "BLOCK_FRAMES",
    "N_BATCHES",
    "MSER_BATCHES",
    "PDF_HALF_WIDTH_SIGMAS",
    "STAT_NAMES",
    "FrameMoments",
    "group_masks",
    "frame_moments",
    "moments_from_velocities",
    "steady_statistics",
    "ensemble_mean",
    "batch_error",
    "common_time_grid",
    "ensemble_series",
    "detect_transient",
    "transient_index",
    "velocity_histogram",
    "pdf_edges",
    "pair_distribution",
    "coordination_number",
    "rdf_peak",
    "batchelor",
    "PAPER_RICHARDSON_ZAKI_N",
    "SQRT_PHI_GUIDE_PHI_MAX",
    "SQRT_PHI_INSET_PHI_MAX",
    "hayakawa_ichiki",
    "richardson_zaki",
    "fit_richardson_zaki",
    "sqrt_phi_guide",
    "upward_fraction_gaussian",
]

#: Frames read from the file at once (bounds the memory of a pass over a long trajectory).
BLOCK_FRAMES = 8192
#: Time batches of a single run's error bar (docs/numerics.md#errors).
N_BATCHES = 10
#: Half-width of the PDF's range of w/U_sed, in units of sigma_par (docs/numerics.md#settling-speed-and-fluctuations).
PDF_HALF_WIDTH_SIGMAS = 8.0
#: Smallest half-width of the PDF's range of w/U_sed.
PDF_MIN_HALF_WIDTH = 0.05


def group_masks(species, species_names) -> tuple[list[str], np.ndarray]:
    """The groups of a run: the whole suspension, then each species (for mixtures).

    Parameters
    ----------
    species : array_like of int, shape (M,)
        Species index of every body.
    species_names : sequence of str
        Names of the species, in species order.

    Returns
    -------
    names : list of str
        ``"all"`` first, then the name of each species that has bodies (only when more than
        one species has bodies).
    mask : ndarray of bool, shape (M, G)
        Membership of every body in every group.

    Raises
    ------
    UserError
        No bodies.
    """
    species = np.asarray(species)
    if species.size == 0:
        raise UserError("no bodies")
    names = ["all"]
    cols = [np.ones(species.shape[0], dtype=bool)]
    present = [i for i in range(len(species_names)) if np.any(species == i)]
    if len(present) > 1:
        for i in present:
            names.append(str(species_names[i]))
            cols.append(species == i)
    return names, np.stack(cols, axis=1)


@dataclasses.dataclass(frozen=True)
class FrameMoments:
    """Per-frame body averages of one run over each of its G groups.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Frame times, in units of t_s.
    m1 : ndarray, shape (T, G)
        <w>, w = -u_z the settling speed (code units).
    m2c : ndarray, shape (T, G)
        <(w - c)^2> about the reference speed c (against round-off).
    c : float
        The reference speed (code units), one for all groups.
    p2 : ndarray, shape (T, G)
        <u_x^2 + u_y^2>.
    up : ndarray, shape (T, G)
        <[u_z > 0]>, the fraction of bodies moving against gravity.
    U0 : float
        The normalising speed (code units).
    groups : tuple of str
        The group names.
    """

    t: np.ndarray
    m1: np.ndarray
    m2c: np.ndarray
    c: float
    p2: np.ndarray
    up: np.ndarray
    U0: float
    groups: tuple

    @property
    def used(self) -> np.ndarray:
        """U_sed(t) / U0, shape (T, G)."""
        return self.m1 / self.U0


def moments_from_velocities(u, mask, c=None):
    """Per-frame moments of a block of velocities over each group.

    Parameters
    ----------
    u : array_like, shape (T, M, 3)
        Body velocities of T frames (code units).
    mask : ndarray of bool, shape (M, G)
        Group membership (:func:`group_masks`).
    c : float, optional
        Reference speed of m2c; None: the mean of w over the block.

    Returns
    -------
    m1, m2c : ndarray, shape (T, G)
        <w> and <(w - c)^2>, w = -u_z.
    c : float
        The reference speed used.
    p2, up : ndarray, shape (T, G)
        <u_x^2 + u_y^2> and <[u_z > 0]>.
    """
    u = np.asarray(u, dtype=np.float64)
    weights = mask / mask.sum(axis=0)  # (M, G), columns sum to 1
    w = -u[..., 2]
    m1 = w @ weights
    if c is None:  # one reference speed for all groups, so (w - c)^2 needs no (T, M, G) array
        c = float(w.mean()) if w.size else 0.0
    wc = w - c
    m2c = (wc * wc) @ weights
    p2 = (u[..., 0] ** 2 + u[..., 1] ** 2) @ weights
    up = (u[..., 2] > 0).astype(np.float64) @ weights
    return m1, m2c, c, p2, up


def frame_moments(traj, groups=None, mask=None, block=BLOCK_FRAMES) -> FrameMoments:
    """First pass over a trajectory: the per-frame moments of every group.

    Parameters
    ----------
    traj : pyrmb.io.RecordedTrajectory
        The run.
    groups : list of str, optional
        Group names (with ``mask``); None: :func:`group_masks` of the run.
    mask : ndarray of bool, shape (M, G), optional
        Group membership.
    block : int
        Frames read at once.

    Returns
    -------
    FrameMoments

    Raises
    ------
    UserError
        No frames, or a U0 attribute that is not positive.
    """
    if mask is None:
        groups, mask = group_masks(traj.species, traj.species_names)
    T = traj.n_frames
    if T == 0:
        raise UserError(f"{traj.path}: the trajectory has no frames")
    U0 = float(traj.attrs["U0"])
    if not U0 > 0:
        raise UserError(f"{traj.path}: attribute U0 = {U0} must be positive")
    G = mask.shape[1]
    out = {k: np.empty((T, G)) for k in ("m1", "m2c", "p2", "up")}
    c = None
    for a in range(0, T, block):
        b = min(T, a + block)
        m1, m2c, c, p2, up = moments_from_velocities(traj.read("u", a, b), mask, c)
        out["m1"][a:b], out["m2c"][a:b], out["p2"][a:b], out["up"][a:b] = m1, m2c, p2, up
    t = np.asarray(traj.time, dtype=np.float64) * U0  # t / t_s with R = 1
    return FrameMoments(t=t, c=float(c), U0=U0, groups=tuple(groups), **out)


def _stats(m1, m2c, c, p2, up, U0):
    """Statistics from frame moments (each (T, G)) averaged over the frames.

    Returns
    -------
    dict
        name of ``STAT_NAMES`` -> (G,) array: U_sed/U0, sigma_par, sigma_perp, Gamma, N_Uz (%).
    """
    ubar = m1.mean(axis=0)
    var = np.maximum(m2c.mean(axis=0) - (ubar - c) ** 2, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        sp = np.sqrt(var) / ubar
        sq = np.sqrt(p2.mean(axis=0)) / ubar
        gamma = sp / sq
    return {
        "U_sed": ubar / U0,
        "sigma_par": sp,
        "sigma_perp": sq,
        "Gamma": gamma,
        "N_Uz": 100.0 * up.mean(axis=0),
    }


STAT_NAMES = ("U_sed", "sigma_par", "sigma_perp", "Gamma", "N_Uz")


def steady_statistics(mom: FrameMoments, i0: int, n_batches: int = N_BATCHES):
    """Statistics of one run over its steady frames.

    Parameters
    ----------
    mom : FrameMoments
        The run's frame moments.
    i0 : int
        First steady frame.
    n_batches : int
        Consecutive time batches (at most the number of steady frames).

    Returns
    -------
    values : dict
        name of ``STAT_NAMES`` -> (G,) array over frames ``i0:``.
    batch_values : dict
        name -> (n_batches, G) array, the same per time batch (the error bar of an ensemble of
        one run).

    Raises
    ------
    UserError
        No frame after ``i0``.
    """
    sl = slice(i0, None)
    arrs = (mom.m1[sl], mom.m2c[sl], mom.p2[sl], mom.up[sl])
    n = arrs[0].shape[0]
    if n < 1:
        raise UserError("no frames after the transient")
    vals = _stats(arrs[0], arrs[1], mom.c, arrs[2], arrs[3], mom.U0)
    nb = min(n_batches, n)
    batches = {k: np.empty((nb, len(mom.groups))) for k in STAT_NAMES}
    for j, idx in enumerate(np.array_split(np.arange(n), nb)):
        s = _stats(arrs[0][idx], arrs[1][idx], mom.c, arrs[2][idx], arrs[3][idx], mom.U0)
        for k in STAT_NAMES:
            batches[k][j] = s[k]
    return vals, batches


def pdf_edges(sigma_par: float, bins: int, width_sigmas: float = PDF_HALF_WIDTH_SIGMAS) -> np.ndarray:
    """Bin edges of the PDF of w / U_sed (docs/numerics.md#settling-speed-and-fluctuations).

    Parameters
    ----------
    sigma_par : float
        sigma_par of the group (NaN: half-width 1).
    bins : int
        Number of bins.
    width_sigmas : float
        Half-width of the range in units of sigma_par.

    Returns
    -------
    ndarray, shape (bins + 1,)
        Edges centred on 1, half-width ``width_sigmas`` sigma_par, at least ``PDF_MIN_HALF_WIDTH``.
    """
    half = max(width_sigmas * float(sigma_par) if np.isfinite(sigma_par) else 1.0, PDF_MIN_HALF_WIDTH)
    return np.linspace(1.0 - half, 1.0 + half, int(bins) + 1)


def velocity_histogram(traj, i0: int, mask, u_sed, edges, block=BLOCK_FRAMES, i1=None):
    """Second pass over a trajectory: histograms of w / U_sed per group, w = -u_z.

    Parameters
    ----------
    traj : pyrmb.io.RecordedTrajectory
        The run.
    i0 : int
        First frame.
    mask : ndarray of bool, shape (M, G)
        Group membership.
    u_sed : array_like, shape (G,)
        Mean settling speed of each group in this run (code units).
    edges : array_like, shape (B + 1,)
        Equal-width bin edges (:func:`pdf_edges`).
    block : int
        Frames read at once.
    i1 : int, optional
        End frame (exclusive); None: the last frame.

    Returns
    -------
    counts : ndarray, shape (G, B)
        Values per bin.
    n : ndarray, shape (G,)
        All values of each group, those outside the edges included.
    """
    G = mask.shape[1]
    B = len(edges) - 1
    counts = np.zeros((G, B))
    n = np.zeros(G)
    lo, hi = edges[0], edges[-1]
    width = (hi - lo) / B
    i1 = traj.n_frames if i1 is None else min(int(i1), traj.n_frames)
    for a in range(i0, i1, block):
        b = min(i1, a + block)
        w = -traj.read("u", a, b)[..., 2]
        for g in range(G):
            z = (w[:, mask[:, g]] / u_sed[g]).ravel()
            n[g] += z.size
            k = np.floor((z - lo) / width).astype(np.int64)
            k = k[(k >= 0) & (k < B)]
            counts[g] += np.bincount(k, minlength=B)
    return counts, n
