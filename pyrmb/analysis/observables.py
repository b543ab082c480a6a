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

Long trajectories are read in blocks of frames (``BLOCK_FRAMES``), so memory stays bounded:
one pass collects per-frame moments (from which U_sed(t), sigma and N_Uz follow for any
transient), a second pass histograms U_z / U_sed for the PDF.  Pair statistics use at most
``max_frames`` evenly spaced frames after the transient.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from pyrmb.errors import UserError

__all__ = [
    "BLOCK_FRAMES", "N_BATCHES", "FrameMoments", "group_masks", "frame_moments",
    "moments_from_velocities", "steady_statistics", "ensemble_mean", "batch_error",
    "common_time_grid", "ensemble_series", "detect_transient", "transient_index",
    "velocity_histogram", "pdf_edges", "pair_distribution", "coordination_number",
    "batchelor", "hayakawa_ichiki", "richardson_zaki", "fit_richardson_zaki", "sqrt_phi_guide",
    "upward_fraction_gaussian",
]

BLOCK_FRAMES = 8192
N_BATCHES = 10


def group_masks(species, species_names) -> tuple[list[str], np.ndarray]:
    """Group names and the (M, G) boolean membership matrix: ``"all"`` first, then each species
    that has bodies (only when more than one species has bodies)."""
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
    """Per-frame body averages of one run, shapes (T, G) (G groups).

    m1 = <w>, m2c = <(w - c)^2> about a reference speed c (against round-off), p2 = <u_x^2+u_y^2>,
    up = <[u_z > 0]>, with w = -u_z.  ``t`` is the time in units of t_s, ``U0`` the normaliser.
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
    """Per-frame moments of a block of velocities u (T, M, 3) -> (m1, m2c, c, p2, up), each (T, G)."""
    u = np.asarray(u, dtype=np.float64)
    weights = mask / mask.sum(axis=0)                # (M, G), columns sum to 1
    w = -u[..., 2]
    m1 = w @ weights
    if c is None:   # one reference speed for all groups, so (w - c)^2 needs no (T, M, G) array
        c = float(w.mean()) if w.size else 0.0
    wc = w - c
    m2c = (wc * wc) @ weights
    p2 = (u[..., 0] ** 2 + u[..., 1] ** 2) @ weights
    up = (u[..., 2] > 0).astype(np.float64) @ weights
    return m1, m2c, c, p2, up


def frame_moments(traj, groups=None, mask=None, block=BLOCK_FRAMES) -> FrameMoments:
    """First pass over ``traj`` (a :class:`pyrmb.trajio.Trajectory`): per-frame moments."""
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
    t = np.asarray(traj.time, dtype=np.float64) * U0   # t / t_s with R = 1
    return FrameMoments(t=t, c=float(c), U0=U0, groups=tuple(groups), **out)


def _stats(m1, m2c, c, p2, up, U0):
    """Statistics from frame moments over axis 0 -> dict of (G,) arrays."""
    ubar = m1.mean(axis=0)
    var = np.maximum(m2c.mean(axis=0) - (ubar - c) ** 2, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        sp = np.sqrt(var) / ubar
        sq = np.sqrt(p2.mean(axis=0)) / ubar
        gamma = sp / sq
    return {"U_sed": ubar / U0, "sigma_par": sp, "sigma_perp": sq, "Gamma": gamma,
            "N_Uz": 100.0 * up.mean(axis=0)}


STAT_NAMES = ("U_sed", "sigma_par", "sigma_perp", "Gamma", "N_Uz")


def steady_statistics(mom: FrameMoments, i0: int, n_batches: int = N_BATCHES):
    """Statistics of one run over frames ``i0:`` -> (values, batch_values).

    values: dict name -> (G,) array; batch_values: dict name -> (n_batches, G) array from
    consecutive time batches (used for the error bar when the ensemble has one run).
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


def batch_error(batch_values) -> np.ndarray:
    """Standard error of the mean from batch values (axis 0 = batches); NaN for one batch."""
    b = np.asarray(batch_values, dtype=np.float64)
    if b.shape[0] < 2:
        return np.full(b.shape[1:], np.nan)
    return b.std(axis=0, ddof=1) / math.sqrt(b.shape[0])


def ensemble_mean(values, single_run_error=None):
    """Mean over runs (axis 0) and its standard error std(ddof=1)/sqrt(runs).

    With one run the error is ``single_run_error`` (e.g. from time batches) or NaN.
    """
    v = np.asarray(values, dtype=np.float64)
    mean = v.mean(axis=0)
    if v.shape[0] >= 2:
        se = v.std(axis=0, ddof=1) / math.sqrt(v.shape[0])
    elif single_run_error is not None:
        se = np.asarray(single_run_error, dtype=np.float64)
    else:
        se = np.full(mean.shape, np.nan)
    return mean, se


def common_time_grid(times: list) -> np.ndarray:
    """The time grid of the run that ends first (all runs are interpolated onto it)."""
    k = int(np.argmin([t[-1] for t in times]))
    return np.asarray(times[k])


def ensemble_series(times: list, series: list):
    """Ensemble mean and standard error of time series (each (T_r, G)) on a common time grid.

    Runs with identical frame times are averaged frame by frame; otherwise each run is linearly
    interpolated onto the grid of the shortest run.  Returns (t, mean (T, G), se (T, G)).
    """
    t = common_time_grid(times)
    cols = []
    for tr, s in zip(times, series):
        s = np.asarray(s)
        if tr.shape[0] >= t.shape[0] and np.allclose(tr[: t.shape[0]], t, rtol=1e-9, atol=1e-12):
            cols.append(s[: t.shape[0]])
        else:
            cols.append(np.stack([np.interp(t, tr, s[:, g]) for g in range(s.shape[1])], axis=1))
    stack = np.stack(cols)                       # (R, T, G)
    mean = stack.mean(axis=0)
    if stack.shape[0] >= 2:
        se = stack.std(axis=0, ddof=1) / math.sqrt(stack.shape[0])
    else:
        se = np.full(mean.shape, np.nan)
    return t, mean, se


def detect_transient(t, x, max_fraction: float = 0.5, n_batches: int = 200) -> float:
    """Start of the steady state of the series x(t) by the MSER rule (White 1997).

    The series is cut into about ``n_batches`` batch means y_j; the truncation point d minimises
    MSER(d) = sum_{j>=d} (y_j - mean(y_d:))^2 / (n - d)^2 (the squared standard error of the
    remaining mean), over d up to ``max_fraction`` of the run.  Deleting the transient lowers it
    (the remaining data sit closer to their mean), deleting steady data raises it (fewer samples).
    Returns the time t[d * batch] (in the units of t).
    """
    x = np.asarray(x, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    n = x.shape[0]
    if n < 4:
        return float(t[0])
    b = max(1, n // n_batches)
    nb = n // b
    y = x[: nb * b].reshape(nb, b).mean(axis=1)
    s1 = np.cumsum(y[::-1])[::-1]                 # sum_{j>=d} y_j
    s2 = np.cumsum((y * y)[::-1])[::-1]
    cnt = nb - np.arange(nb)
    sse = s2 - s1 * s1 / cnt
    mser = sse / cnt ** 2
    dmax = max(1, int(max_fraction * nb))
    d = int(np.argmin(mser[:dmax]))
    return float(t[d * b])


def transient_index(t, t0: float) -> int:
    """First frame index with t >= t0."""
    return int(np.searchsorted(np.asarray(t), t0 - 1e-12 * max(1.0, abs(t0)), side="left"))


def pdf_edges(sigma_par: float, bins: int, width_sigmas: float = 8.0) -> np.ndarray:
    """Bin edges of U_z / U_sed: centred on 1, half-width ``width_sigmas`` sigma_par (at least 0.05)."""
    half = max(width_sigmas * float(sigma_par) if np.isfinite(sigma_par) else 1.0, 0.05)
    return np.linspace(1.0 - half, 1.0 + half, int(bins) + 1)


def velocity_histogram(traj, i0: int, mask, u_sed, edges, block=BLOCK_FRAMES, i1=None):
    """Counts of w / U_sed_g (w = -u_z) for frames i0:i1 and every group -> (counts (G, B), n (G,)).

    ``u_sed`` (G,) are the dimensional mean settling speeds of the groups in this run.  Values
    outside the edges are counted in n but not in counts.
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


# ----------------------------------------------------------------------------------------------
# Pair statistics
# ----------------------------------------------------------------------------------------------

def pair_distribution(q, L, dr=0.05, rmax=None, gzr_bins=(40, 80), pair_groups=None,
                      chunk_pairs=2_000_000):
    """Radial g(r) and cylindrical g(z, r) of positions q (F, M, 3) in a periodic box of side L.

    Minimum-image displacements of all pairs i < j; g(r) = 2 n_pairs(r) / (F N(N-1)/V * V_shell)
    with the exact shell volume 4 pi (r2^3 - r1^3)/3, so an ideal gas gives 1 at every r
    (the N(N-1) instead of N^2 removes the finite-N bias).  g(z, r): z = z_j - z_i along gravity,
    r the horizontal distance, both orders of each pair counted, normalised by
    F N(N-1)/V * pi (r2^2 - r1^2) dz.

    ``pair_groups`` is an optional list of (M,) boolean masks; g(r) is computed for pairs within
    each (the first row being all bodies when None).  Returns a dict with ``r_edges``, ``g``
    (G, Nr), ``counts`` (G, Nr), ``gzr_r_edges``, ``gzr_z_edges``, ``gzr`` (Nz, Nr) (all bodies).
    """
    q = np.asarray(q, dtype=np.float64)
    F, M, _ = q.shape
    if not L > 0:
        raise UserError("g(r) needs a periodic box (L = 0 means free space)")
    if M < 2 or F < 1:
        raise UserError("g(r) needs at least two bodies and one frame")
    half = 0.5 * L
    rmax = half if rmax is None else min(float(rmax), half)
    nr = max(1, int(math.floor(rmax / dr + 1e-9)))
    r_edges = np.arange(nr + 1) * dr
    nrc, nzc = gzr_bins
    gr_edges = np.linspace(0.0, rmax, nrc + 1)
    gz_edges = np.linspace(-rmax, rmax, nzc + 1)
    if pair_groups is None:
        pair_groups = [np.ones(M, dtype=bool)]
    iu, ju = np.triu_indices(M, 1)
    P = iu.size
    pg = np.stack([m[iu] & m[ju] for m in pair_groups])        # (G, P)
    G = pg.shape[0]
    counts = np.zeros((G, nr))
    gzr_counts = np.zeros(nzc * nrc)
    fchunk = max(1, chunk_pairs // P)
    for a in range(0, F, fchunk):
        qa = q[a: a + fchunk]
        d = qa[:, ju] - qa[:, iu]                                # (f, P, 3)
        d -= L * np.round(d / L)
        rh2 = d[..., 0] ** 2 + d[..., 1] ** 2
        r = np.sqrt(rh2 + d[..., 2] ** 2)
        k = np.floor(r / dr).astype(np.int64)
        for g in range(G):
            kg = k[:, pg[g]].ravel()
            kg = kg[kg < nr]
            counts[g] += np.bincount(kg, minlength=nr)
        # cylindrical, both orders (z and -z)
        rh = np.sqrt(rh2).ravel()
        dz = d[..., 2].ravel()
        ir = np.floor(rh / (rmax / nrc)).astype(np.int64)
        ok = ir < nrc
        for zz in (dz, -dz):
            iz = np.floor((zz + rmax) / (2 * rmax / nzc)).astype(np.int64)
            sel = ok & (iz >= 0) & (iz < nzc)
            gzr_counts += np.bincount(iz[sel] * nrc + ir[sel], minlength=nzc * nrc)
    V = L ** 3
    shell = 4.0 * np.pi / 3.0 * (r_edges[1:] ** 3 - r_edges[:-1] ** 3)
    ng = np.array([m.sum() for m in pair_groups], dtype=np.float64)
    dens = F * ng * (ng - 1.0) / V                               # F N(N-1)/V per group
    with np.errstate(divide="ignore", invalid="ignore"):
        g = 2.0 * counts / (dens[:, None] * shell[None, :])
    ann = np.pi * (gr_edges[1:] ** 2 - gr_edges[:-1] ** 2)
    dz_w = gz_edges[1] - gz_edges[0]
    gzr = gzr_counts.reshape(nzc, nrc) / (F * M * (M - 1.0) / V * ann[None, :] * dz_w)
    return {"r_edges": r_edges, "g": g, "counts": counts, "gzr_r_edges": gr_edges,
            "gzr_z_edges": gz_edges, "gzr": gzr, "n_frames": F, "n_bodies": ng}


def coordination_number(r_edges, g, n_bodies, V, r_lo, r_hi) -> float:
    """Mean number of neighbours with r_lo <= r < r_hi: (N-1)/V * sum g V_shell over those bins."""
    r_edges = np.asarray(r_edges)
    shell = 4.0 * np.pi / 3.0 * (r_edges[1:] ** 3 - r_edges[:-1] ** 3)
    mid = 0.5 * (r_edges[1:] + r_edges[:-1])
    sel = (mid >= r_lo) & (mid < r_hi)
    return float((n_bodies - 1.0) / V * np.sum(np.asarray(g)[sel] * shell[sel]))


# ----------------------------------------------------------------------------------------------
# Hindered settling laws and phi sweeps
# ----------------------------------------------------------------------------------------------

def batchelor(phi):
    """Batchelor (1972): U/U0 = 1 - 6.55 phi (dilute random spheres)."""
    return 1.0 - 6.55 * np.asarray(phi, dtype=np.float64)


def hayakawa_ichiki(phi):
    """Hayakawa & Ichiki (1995): U/U0 = (1-phi)^3 / (1 + 2 phi + 1.492 phi (1-phi)^3)."""
    p = np.asarray(phi, dtype=np.float64)
    return (1 - p) ** 3 / (1 + 2 * p + 1.492 * p * (1 - p) ** 3)


def richardson_zaki(phi, n):
    """Richardson & Zaki: U/U0 = (1 - phi)^n."""
    return (1.0 - np.asarray(phi, dtype=np.float64)) ** n


def fit_richardson_zaki(phi, U, U_err=None) -> tuple[float, float]:
    """Least-squares fit of log U = n log(1 - phi) (through the origin) -> (n, standard error).

    With errors of U the points are weighted by 1/sigma_log^2 (sigma_log = U_err / U) and the
    error of n is 1/sqrt(sum w x^2) times max(1, sqrt(chi^2/dof)); without errors it comes from
    the scatter of the residuals.  One point gives n and a NaN error.
    """
    phi = np.asarray(phi, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    ok = (phi > 0) & (phi < 1) & (U > 0)
    if not np.any(ok):
        raise UserError("Richardson-Zaki fit needs points with 0 < phi < 1 and U_sed > 0")
    x = np.log1p(-phi[ok])
    y = np.log(U[ok])
    weighted = U_err is not None and np.all(np.isfinite(np.asarray(U_err)[ok])) \
        and np.all(np.asarray(U_err)[ok] > 0)
    w = (U[ok] / np.asarray(U_err)[ok]) ** 2 if weighted else np.ones_like(x)
    sxx = np.sum(w * x * x)
    n = float(np.sum(w * x * y) / sxx)
    m = x.size
    if m < 2:
        return n, float("nan")
    chi2 = float(np.sum(w * (y - n * x) ** 2))
    if weighted:
        err = math.sqrt(1.0 / sxx) * max(1.0, math.sqrt(chi2 / (m - 1)))
    else:
        err = math.sqrt(chi2 / (m - 1) / sxx)
    return n, float(err)


def sqrt_phi_guide(phi, sigma, phi_max: float = 0.04) -> float:
    """Prefactor C of the guide C phi^(1/2): mean of sigma/phi^(1/2) over points with
    phi <= phi_max (the most dilute point if there is none)."""
    phi = np.asarray(phi, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    ok = np.isfinite(sigma) & (phi > 0)
    if not np.any(ok):
        return float("nan")
    sel = ok & (phi <= phi_max)
    if not np.any(sel):
        sel = ok & (phi == phi[ok].min())
    return float(np.mean(sigma[sel] / np.sqrt(phi[sel])))


def upward_fraction_gaussian(mean_w, sd_w) -> float:
    """Per cent of a Gaussian settling speed w ~ N(mean, sd) below zero: 100 Phi(-mean/sd)."""
    return 50.0 * math.erfc(mean_w / (sd_w * math.sqrt(2.0)))
