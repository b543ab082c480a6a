"""The analysis of cases: an ensemble of runs (seeds) turned into a :class:`CaseResult`, and sweeps.

The ensembles themselves (finding runs, grouping them by case, campaign folders) are in
:mod:`pyrmb.analysis.ensemble`; :func:`analyze_folders` analyses every case of some folders,
:func:`sweep_table` and :func:`richardson_zaki_rows` the phi sweeps of the results.
"""

from __future__ import annotations

import dataclasses
import re
import numpy as np

from pyrmb.analysis import observables as obs
from pyrmb.analysis.ensemble import (
    PHI_DIGITS,
    Ensemble,
    campaign_ensembles,
    group_by_case,
    is_campaign,
    pool_ensembles,
)
from pyrmb.errors import UserError

__all__ = ["CaseResult", "analyze_ensemble", "analyze_folders", "sweep_table", "richardson_zaki_rows"]


@dataclasses.dataclass
class CaseResult:
    """Everything computed for one case (ensemble), ready for tables and plots.

    Arrays over groups have the group axis first (``groups[0] == "all"``).  ``*_se`` are
    standard errors (over runs, or over time batches for a single run).  Times are in units of
    t_s.  The fields are described where they are declared.
    """

    case: str
    family: str
    phi: float
    L: float
    n_runs: int
    n_bodies: int
    groups: tuple
    t0: float  # end of the discarded transient, t_s
    t0_source: str  # "detected" or "given"
    t_end: float  # end of the shortest run, t_s
    t: np.ndarray  # (T,)
    used_t: np.ndarray  # (T, G) ensemble mean U_sed(t)/U0
    used_t_se: np.ndarray
    stats: dict  # name -> (G,) ensemble mean
    stats_se: dict  # name -> (G,) standard error
    pdf_edges: np.ndarray  # (B+1,) of U_z / U_sed
    pdf: np.ndarray  # (G, B) probability density
    pdf_se: np.ndarray
    rdf: dict | None = None  # r_edges, g (G, Nr), g_se, gzr_r_edges, gzr_z_edges, gzr, gzr_se
    ratio: tuple | None = None  # (names (a, b), mean U_a/U_b, se) for two species
    run_paths: tuple = ()
    species: tuple = ()  # names of the species present
    pairs: tuple = ()  # two bodies in free space: per run dict(r, cos, U, U_se, run)

    @property
    def tag(self) -> str:
        """File-name-safe case label."""
        return re.sub(r"[^A-Za-z0-9.+-]+", "_", self.case).strip("_") or "case"

    def group_label(self, g: int) -> str:
        """The label of group g in plots ('whole suspension' for 'all')."""
        return "whole suspension" if self.groups[g] == "all" else self.groups[g]


def _rdf_frames(n_after: int, max_frames: int) -> np.ndarray:
    """Indices of at most max_frames evenly spaced frames among n_after."""
    if n_after <= max_frames:
        return np.arange(n_after)
    return np.unique(np.linspace(0, n_after - 1, max_frames).round().astype(np.int64))


def analyze_ensemble(
    ens: Ensemble,
    transient: float | None = None,
    bins: int = 80,
    dr: float = 0.05,
    rdf_frames: int = 400,
    gzr_bins=(40, 80),
    pair: bool = True,
) -> CaseResult:
    """All observables of one case.

    Parameters
    ----------
    ens : Ensemble
    transient : float, optional
        Discard t < transient (units of t_s); None detects it (MSER on the ensemble-mean U_sed(t)
        of the whole suspension).
    bins : int
        Bins of the PDF of U_z / U_sed.
    dr : float
        Bin width of g(r), in units of R.
    rdf_frames : int
        At most this many evenly spaced frames per run after the transient for the pair
        statistics.
    gzr_bins : tuple of int
        Bins (z, r) of g(z, r).
    pair : bool
        Compute the pair statistics (g(r), g(z, r)).

    Returns
    -------
    CaseResult

    Raises
    ------
    UserError
        For a transient < 0 or beyond the end of the shortest run.
    """
    trajs = ens.runs
    # one mask per run: the Monte Carlo start orders the species differently in every seed
    groups, _ = obs.group_masks(trajs[0].species, trajs[0].species_names)
    masks = [obs.group_masks(tr.species, tr.species_names)[1] for tr in trajs]
    moms = [obs.frame_moments(tr, groups, mask) for tr, mask in zip(trajs, masks)]
    t_end = min(float(m.t[-1]) for m in moms)
    t, used_t, used_t_se = obs.ensemble_series([m.t for m in moms], [m.used for m in moms])
    if transient is not None:
        if transient < 0:
            raise UserError(f"--transient {transient}: must be >= 0")
        if transient >= t_end:
            short = min(trajs, key=lambda tr: tr.time[-1]).path
            raise UserError(
                f"--transient {transient:g} t_s is not shorter than the run ({t_end:g} t_s in {short})"
            )
        t0, src = float(transient), "given"
    else:
        t0, src = obs.detect_transient(t, used_t[:, 0]), "detected"
    idx0 = [obs.transient_index(m.t, t0) for m in moms]
    for tr, m, i0 in zip(trajs, moms, idx0):
        if m.t.shape[0] - i0 < 2:
            raise UserError(f"{tr.path}: fewer than two frames after the transient t0 = {t0:g} t_s")

    per_run, batch = [], []
    for tr, m, i0 in zip(trajs, moms, idx0):
        v, b = obs.steady_statistics(m, i0)
        bad = [groups[g] for g in range(len(groups)) if not v["U_sed"][g] > 0]
        if bad:
            raise UserError(
                f"{tr.path}: mean settling speed <= 0 for {', '.join(bad)} after t0 = "
                f"{t0:g} t_s; U_sed-normalised statistics are undefined"
            )
        per_run.append(v)
        batch.append(b)
    stats, stats_se = {}, {}
    for k in obs.STAT_NAMES:
        vals = np.stack([v[k] for v in per_run])
        stats[k], stats_se[k] = obs.ensemble_mean(vals, obs.batch_error(batch[0][k]))

    # PDF of U_z / U_sed with common edges (width from the largest sigma_par)
    sig = np.nanmax(stats["sigma_par"]) if np.any(np.isfinite(stats["sigma_par"])) else 1.0
    edges = obs.pdf_edges(sig, bins)
    width = edges[1] - edges[0]
    dens = []
    for tr, m, i0, v, mask in zip(trajs, moms, idx0, per_run, masks):
        if len(trajs) == 1:  # single run: time batches give the error bar
            cuts = np.linspace(i0, tr.n_frames, min(5, tr.n_frames - i0) + 1).round().astype(int)
            parts = [
                obs.velocity_histogram(tr, a, mask, v["U_sed"] * m.U0, edges, i1=b)
                for a, b in zip(cuts[:-1], cuts[1:])
            ]
            counts, n = sum(p[0] for p in parts), sum(p[1] for p in parts)
            dens.append(counts / (n[:, None] * width))
            batch_dens = np.stack([c / (k[:, None] * width) for c, k in parts])
        else:
            counts, n = obs.velocity_histogram(tr, i0, mask, v["U_sed"] * m.U0, edges)
            dens.append(counts / (n[:, None] * width))
    pdf, pdf_se = obs.ensemble_mean(np.stack(dens), obs.batch_error(batch_dens) if len(trajs) == 1 else None)

    rdf = None
    if pair and ens.L > 0:
        res = []
        for tr, i0, mask in zip(trajs, idx0, masks):
            pg = [mask[:, g] for g in range(mask.shape[1])]
            sel = _rdf_frames(tr.n_frames - i0, rdf_frames) + i0
            q = tr.read_frames("q", sel)
            if len(trajs) == 1:  # single run: time batches for an error estimate
                for part in np.array_split(np.arange(q.shape[0]), min(5, q.shape[0])):
                    res.append(
                        obs.pair_distribution(q[part], ens.L, dr=dr, gzr_bins=gzr_bins, pair_groups=pg)
                    )
            else:
                res.append(obs.pair_distribution(q, ens.L, dr=dr, gzr_bins=gzr_bins, pair_groups=pg))
        g_mean, g_se = obs.ensemble_mean(np.stack([r["g"] for r in res]))
        z_mean, z_se = obs.ensemble_mean(np.stack([r["gzr"] for r in res]))
        rdf = {
            "r_edges": res[0]["r_edges"],
            "g": g_mean,
            "g_se": g_se,
            "gzr_r_edges": res[0]["gzr_r_edges"],
            "gzr_z_edges": res[0]["gzr_z_edges"],
            "gzr": z_mean,
            "gzr_se": z_se,
            "n_bodies": res[0]["n_bodies"],
            "V": ens.L**3,
        }

    ratio = None
    if len(groups) == 3:
        r = np.array([v["U_sed"][1] / v["U_sed"][2] for v in per_run])
        rb = batch[0]["U_sed"][:, 1] / batch[0]["U_sed"][:, 2]
        rm, rse = obs.ensemble_mean(r[:, None], obs.batch_error(rb[:, None]))
        ratio = ((groups[1], groups[2]), float(rm[0]), float(rse[0]))

    pairs = []
    if trajs[0].n_bodies == 2 and not ens.L > 0:
        for tr, m in zip(trajs, moms):
            d = tr.read("q", 0, 1)[0]
            d = d[1] - d[0]
            r = float(np.linalg.norm(d))
            u = m.used[:, 0]
            pairs.append(
                {
                    "r": r,
                    "cos": abs(float(d[2])) / r if r > 0 else float("nan"),
                    "U": float(u.mean()),
                    "U_se": float(
                        obs.batch_error(
                            np.array([c.mean() for c in np.array_split(u, min(10, u.size))])[:, None]
                        )[0]
                    ),
                    "run": str(tr.path),
                }
            )

    return CaseResult(
        case=ens.case,
        family=ens.family,
        phi=ens.phi,
        L=ens.L,
        n_runs=ens.n_runs,
        n_bodies=trajs[0].n_bodies,
        groups=tuple(groups),
        t0=t0,
        t0_source=src,
        t_end=t_end,
        t=t,
        used_t=used_t,
        used_t_se=used_t_se,
        stats=stats,
        stats_se=stats_se,
        pdf_edges=edges,
        pdf=pdf,
        pdf_se=pdf_se,
        rdf=rdf,
        ratio=ratio,
        run_paths=tuple(str(tr.path) for tr in trajs),
        species=tuple(trajs[0].species_names[i] for i in np.unique(trajs[0].species)),
        pairs=tuple(pairs),
    )


def analyze_folders(
    paths, include_unfinished: bool = False, notes: list | None = None, **kw
) -> list[CaseResult]:
    """Analyse every case of the given paths.

    Campaign folders (:func:`is_campaign`) give one result per campaign case and phi, labelled
    ``<composition> (<case>)``: the runs of a campaign case at one phi in several campaign
    folders are pooled (:func:`pool_ensembles`).  Other paths are grouped by their ``case``
    attribute.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
    include_unfinished : bool
        Campaign folders: also the runs that are not done but have a trajectory.
    notes : list, optional
        The summary line of each campaign is appended to it.
    **kw
        Keywords of :func:`analyze_ensemble`.

    Returns
    -------
    list of CaseResult
    """
    results, plain = [], []
    pooled: dict[tuple, list] = {}  # (campaign case, phi) -> its ensembles, one per folder
    for p in paths:
        if not is_campaign(p):
            plain.append(p)
            continue
        ens, note = campaign_ensembles(p, include_unfinished)
        if notes is not None:
            notes.append(note)
        for name, e in ens:
            pooled.setdefault((name, round(e.phi, PHI_DIGITS)), []).append(e)
    for (name, _), es in pooled.items():
        r = analyze_ensemble(pool_ensembles(name, es), **kw)
        results.append(dataclasses.replace(r, family=f"{r.family} ({name})", case=f"{name}: {r.case}"))
    if plain:
        results += [analyze_ensemble(e, **kw) for e in group_by_case(plain)]
    return sorted(results, key=lambda r: (r.family, r.phi, r.L))


def sweep_table(results: list, group: str = "all") -> dict:
    """The phi sweeps of one group, per family.

    For each family (periodic runs only) with results of `group` the arrays are sorted by phi,
    and the Richardson-Zaki exponent (fitted to U_sed/U0 against phi) is included with its error.

    Parameters
    ----------
    results : list of CaseResult
    group : str
        A group name ('all' or a species).

    Returns
    -------
    dict
        {family: dict of arrays (phi, U_sed, U_sed_se, ..., n_RZ, n_RZ_se)}.
    """
    fam: dict[str, list] = {}
    for r in results:
        if group in r.groups and r.L > 0:  # free-space runs are not part of a sweep
            fam.setdefault(r.family, []).append(r)
    out = {}
    for f, rs in fam.items():
        rs = sorted(rs, key=lambda r: r.phi)
        gi = [r.groups.index(group) for r in rs]
        d = {"phi": np.array([r.phi for r in rs]), "n_runs": np.array([r.n_runs for r in rs])}
        for k in obs.STAT_NAMES:
            d[k] = np.array([r.stats[k][g] for r, g in zip(rs, gi)])
            d[k + "_se"] = np.array([r.stats_se[k][g] for r, g in zip(rs, gi)])
        err = d["U_sed_se"] if np.all(np.isfinite(d["U_sed_se"]) & (d["U_sed_se"] > 0)) else None
        if np.any((d["phi"] > 0) & (d["phi"] < 1) & (d["U_sed"] > 0)):
            d["n_RZ"], d["n_RZ_se"] = obs.fit_richardson_zaki(d["phi"], d["U_sed"], err)
        else:  # free space (phi = 0) or no settling: nothing to fit
            d["n_RZ"], d["n_RZ_se"] = float("nan"), float("nan")
        out[f] = d
    return out


def richardson_zaki_rows(results) -> list[tuple]:
    """The Richardson-Zaki exponent of every phi sweep, U_sed/U0 = (1 - phi)^n.

    Per shape (family) and per species.

    Parameters
    ----------
    results : list of CaseResult

    Returns
    -------
    list of tuple
        (family, group, n, n_se, number of phi, phi_min, phi_max).
    """
    rows = []
    for g in sorted({g for r in results for g in r.groups}, key=lambda g: (g != "all", g)):
        for fam, d in sweep_table(results, g).items():
            rows.append(
                (
                    fam,
                    g,
                    d["n_RZ"],
                    d["n_RZ_se"],
                    int(d["phi"].size),
                    float(d["phi"].min()),
                    float(d["phi"].max()),
                )
            )
    return rows
