"""The panels of the figures: each function draws one kind of axes and collects its numbers.

Every function draws into axes it is given and appends the plotted numbers to ``rows`` (the
CSV of the figure), so the paper's figures (:mod:`pyrmb.analysis.plots`) and the overview page
compose the same panels.  The panels of the two-body and domain-size figures are
:mod:`pyrmb.analysis.validation_figures`.  The quantities are defined in docs/numerics.md#analysis-definitions;
the curves beside them in docs/numerics.md#settling-laws and docs/validation.md#two-spheres.
"""

from __future__ import annotations

import numpy as np

from pyrmb.analysis import observables as obs
from pyrmb.analysis.figure_style import X_PHI, Y_GR, Y_USED, error_bars, legend

__all__ = [
    "SIGMA_HEADER",
    "PDF_HEADER",
    "used_t_axes",
    "paper_n",
    "used_phi_axes",
    "sqrt_phi_inset",
    "sigma_axes",
    "pdf_axes",
    "nuz_axes",
    "rdf_axes",
    "gzr_axes",
    "phi_label",
]

#: CSV columns of the rows of :func:`sigma_axes`.
SIGMA_HEADER = [
    "series",
    "phi",
    "sigma_par",
    "sigma_par_stderr",
    "sigma_perp",
    "sigma_perp_stderr",
    "Gamma",
    "Gamma_stderr",
]
#: Where the phi^(1/2) inset sits in its axes (x0, y0, width, height in axes fractions): upper
#: left, above the data (see INSET_HEADROOM).
INSET_BOUNDS = (0.13, 0.6, 0.3, 0.36)
#: The y range of axes with an inset is this many times the data's, so the data fill the lower
#: half and the inset and legend the upper.
INSET_HEADROOM = 2.0
#: Font size of the inset's tick labels, points (its axis labels keep the common size).
INSET_TICK_PT = 7.5
#: CSV columns of the rows of :func:`pdf_axes` and :func:`nuz_axes`.
PDF_HEADER = ["quantity", "series", "phi", "x (-u_z/U_sed for pdf, phi for N_Uz)", "value", "stderr"]


def phi_label(r) -> str:
    """Legend label of a case within its family: its volume fraction."""
    return f"$\\phi$ = {r.phi:.3g}"


def used_t_axes(ax, r, rows, max_points) -> None:
    """U_sed(t)/U0 of one case against t/t_s: one line per group with its SE band over runs.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    r : pyrmb.analysis.case_analysis.CaseResult
        The case.
    rows : list
        Receives (case, group, t/t_s, U_sed/U0, stderr) per drawn frame.
    max_points : int
        At most this many frames are drawn: every k-th one.
    """
    k = max(1, -(-r.t.size // max_points))  # every k-th frame is drawn
    t = r.t[::k]
    for g, name in enumerate(r.groups):
        y, se = r.used_t[::k, g], r.used_t_se[::k, g]
        e = error_bars(se)
        (line,) = ax.plot(t, y, lw=1.0, label=r.group_label(g))
        ax.fill_between(t, y - e, y + e, color=line.get_color(), alpha=0.25, lw=0)
        ax.axhline(r.stats["U_sed"][g], color=line.get_color(), ls=":", lw=0.8)
        rows.extend((r.case, name, ti, v, s) for ti, v, s in zip(t, y, se))
    ax.axvline(r.t0, color="k", ls="--", lw=0.8, label=f"transient end ({r.t0_source})")
    ax.set_xlabel(r"$t / t_s$")
    ax.set_ylabel(Y_USED)
    ax.set_title(f"{r.family}, $\\phi$ = {r.phi:.3g} ({r.n_runs} runs)")
    legend(ax)


def paper_n(family: str) -> float:
    """The paper's Richardson-Zaki exponent for a family, NaN if the paper fits none.

    Parameters
    ----------
    family : str
        A family label, ``sphere42:125`` or ``sphere42:125 (case)``; mixtures
        (``a:75+b:75``) have none.

    Returns
    -------
    float
        :data:`pyrmb.analysis.settling_laws.PAPER_RICHARDSON_ZAKI_N` of its body model.
    """
    comp = family.split(" ")[0]
    if "+" in comp:
        return float("nan")
    return float(obs.PAPER_RICHARDSON_ZAKI_N.get(comp.split(":")[0], float("nan")))


def used_phi_axes(ax, sw, rows, paper=False) -> None:
    """U_sed/U0 against phi per family with its Richardson-Zaki fit, Batchelor and Hayakawa-Ichiki.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    sw : dict
        family -> sweep table (:func:`pyrmb.analysis.case_analysis.sweep_table`): arrays over phi of
        ``phi``, ``U_sed``, ``U_sed_se`` and the fitted ``n_RZ``, ``n_RZ_se``.
    rows : list
        Receives (family, phi, U_sed/U0, stderr, n_RZ, n_RZ_stderr, richardson_zaki, batchelor,
        hayakawa_ichiki, n_RZ_paper, richardson_zaki_paper) per point.
    paper : bool
        Also draw Richardson-Zaki with the paper's n of each family's body model
        (:func:`paper_n`; the CSV columns are filled either way).
    """
    pmax = max(d["phi"].max() for d in sw.values())
    p = np.linspace(0.0, max(pmax * 1.1, 0.05), 200)
    for fam, d in sw.items():
        eb = ax.errorbar(
            d["phi"], d["U_sed"], yerr=error_bars(d["U_sed_se"]), fmt="o-", ms=4, capsize=2, label=f"{fam}"
        )
        n, ne = d["n_RZ"], d["n_RZ_se"]
        ax.plot(
            p,
            obs.richardson_zaki(p, n),
            ls="--",
            color=eb[0].get_color(),
            lw=1,
            label=f"Richardson-Zaki, n = {n:.2f} $\\pm$ {ne:.2f}",
        )
        n_paper = paper_n(fam)
        if paper and np.isfinite(n_paper):
            ax.plot(
                p,
                obs.richardson_zaki(p, n_paper),
                ls=(0, (1, 2)),
                color=eb[0].get_color(),
                lw=1.2,
                label=f"Richardson-Zaki, the paper's n = {n_paper:.1f}",
            )
        for i in range(d["phi"].size):
            rows.append(
                (
                    fam,
                    d["phi"][i],
                    d["U_sed"][i],
                    d["U_sed_se"][i],
                    n,
                    ne,
                    float(obs.richardson_zaki(d["phi"][i], n)),
                    float(obs.batchelor(d["phi"][i])),
                    float(obs.hayakawa_ichiki(d["phi"][i])),
                    n_paper,
                    float(obs.richardson_zaki(d["phi"][i], n_paper)),
                )
            )
    pb = p[obs.batchelor(p) > 0]
    ax.plot(pb, obs.batchelor(pb), "k:", lw=1, label=r"Batchelor $1 - 6.55\phi$")
    ax.plot(p, obs.hayakawa_ichiki(p), "k-.", lw=1, label="Hayakawa-Ichiki")
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(Y_USED)
    ax.set_ylim(bottom=0)
    legend(ax)


def sigma_axes(axes, sw, rows, label_suffix="", guide=True, fmt="o-") -> None:
    """sigma_par and sigma_perp (with C phi^(1/2) guides) and Gamma against phi, per family.

    Parameters
    ----------
    axes : sequence of 3 matplotlib.axes.Axes
        For sigma_par, sigma_perp and Gamma.
    sw : dict
        family -> sweep table with ``phi`` and each of the three with its ``_se``.
    rows : list
        Receives (series, phi, sigma_par, stderr, sigma_perp, stderr, Gamma, stderr) per point.
    label_suffix : str
        Appended to the family in the legend and the CSV.
    guide : bool
        Draw the C phi^(1/2) guides (:func:`pyrmb.analysis.settling_laws.sqrt_phi_guide`).
    fmt : str
        matplotlib format of the points.
    """
    for fam, d in sw.items():
        lab = f"{fam}{label_suffix}"
        for ax, k in zip(axes, ("sigma_par", "sigma_perp", "Gamma")):
            eb = ax.errorbar(
                d["phi"], d[k], yerr=error_bars(d[k + "_se"]), fmt=fmt, ms=4, capsize=2, label=lab
            )
            if k != "Gamma" and guide:
                c = obs.sqrt_phi_guide(d["phi"], d[k])
                pp = np.linspace(0, min(d["phi"].max(), max(0.1, 3 * d["phi"].min())), 100)
                ax.plot(
                    pp,
                    c * np.sqrt(pp),
                    ls=":",
                    color=eb[0].get_color(),
                    lw=1,
                    label=f"{c:.2f} $\\phi^{{1/2}}$",
                )
        for i in range(d["phi"].size):
            rows.append(
                (
                    lab,
                    d["phi"][i],
                    d["sigma_par"][i],
                    d["sigma_par_se"][i],
                    d["sigma_perp"][i],
                    d["sigma_perp_se"][i],
                    d["Gamma"][i],
                    d["Gamma_se"][i],
                )
            )
    for ax, y in zip(
        axes,
        (
            r"$\sigma_\parallel = \Delta U_z / U_\mathrm{sed}$",
            r"$\sigma_\perp = \Delta U_{xy} / U_\mathrm{sed}$",
            r"$\Gamma = \sigma_\parallel / \sigma_\perp$",
        ),
    ):
        ax.set_xlabel(X_PHI)
        ax.set_ylabel(y)
        legend(ax)


def sqrt_phi_inset(ax, sw, key, phi_max=obs.SQRT_PHI_INSET_PHI_MAX) -> object:
    """An inset of sigma against phi^(1/2) for phi <= phi_max, with the C phi^(1/2) guides.

    On these axes the phi^(1/2) law is a straight line through the origin (the paper's fig. 6
    insets); C is :func:`pyrmb.analysis.settling_laws.sqrt_phi_guide` of each family, as on the
    main axes.  The main axes' y range is raised by ``INSET_HEADROOM`` so that the inset (upper
    left) and the legend (upper right) sit above the data.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The main axes (sigma against phi, drawn by :func:`sigma_axes`: each family's colour is
        taken from its points there).
    sw : dict
        family -> sweep table with ``phi``, ``key`` and ``key + "_se"``.
    key : str
        ``"sigma_par"`` or ``"sigma_perp"``.
    phi_max : float
        The largest phi shown.

    Returns
    -------
    matplotlib.axes.Axes or None
        The inset (labelled ``"sqrt_phi_inset"``), None when no family has a point with
        0 < phi <= phi_max.
    """
    sel = {f: (d["phi"] > 0) & (d["phi"] <= phi_max) & np.isfinite(d[key]) for f, d in sw.items()}
    if not any(np.any(m) for m in sel.values()):
        return None
    colour = {c.get_label(): c.lines[0].get_color() for c in ax.containers}
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, lo + INSET_HEADROOM * (hi - lo))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right")
    ins = ax.inset_axes(INSET_BOUNDS, label="sqrt_phi_inset")
    x_max = np.sqrt(phi_max)
    for fam, d in sw.items():
        m = sel[fam]
        if not np.any(m):
            continue
        col = colour.get(fam)
        x = np.sqrt(d["phi"][m])
        ins.errorbar(x, d[key][m], yerr=error_bars(d[key + "_se"][m]), fmt="o", ms=3, capsize=1.5, color=col)
        c = obs.sqrt_phi_guide(d["phi"], d[key])
        ins.plot([0.0, x_max], [0.0, c * x_max], ls=":", lw=1, color=col)
    ins.set_xlim(0.0, x_max * 1.05)
    ins.set_ylim(bottom=0.0)
    ins.set_xlabel(r"$\phi^{1/2}$", labelpad=1)
    ins.set_ylabel(r"$\sigma$ (relative)", labelpad=1)
    ins.tick_params(labelsize=INSET_TICK_PT, pad=1.5)
    ins.text(
        0.04,
        0.96,
        f"$\\phi \\leq$ {phi_max:g}",
        transform=ins.transAxes,
        ha="left",
        va="top",
        fontsize=INSET_TICK_PT,
    )
    return ins


def pdf_axes(ax, rs, g_of, rows, fam, label=phi_label) -> None:
    """PDF of U_z/U_sed, one curve per case.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    rs : list of CaseResult
        The cases (periodic).
    g_of : callable
        CaseResult -> index of the group to draw.
    rows : list
        Receives ("pdf", fam, phi, x, value, stderr) per bin.
    fam : str
        The series name (title and CSV).
    label : callable
        CaseResult -> legend label.
    """
    for r in rs:
        g = g_of(r)
        e = r.pdf_edges
        x = 0.5 * (e[1:] + e[:-1])
        ax.plot(x, r.pdf[g], lw=1, label=label(r))
        rows.extend(("pdf", fam, r.phi, xi, yi, si) for xi, yi, si in zip(x, r.pdf[g], r.pdf_se[g]))
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel(r"$U_i / U_\mathrm{sed}$ (along gravity; < 0: moving up)")
    ax.set_ylabel(r"PDF (per unit of $U_i / U_\mathrm{sed}$)")
    ax.set_title(fam)
    legend(ax)


def nuz_axes(ax, sw, rows, suffix="", fmt="o-") -> None:
    """N_Uz, the percentage of bodies moving against gravity, against phi per family.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    sw : dict
        family -> sweep table with ``phi``, ``N_Uz``, ``N_Uz_se``.
    rows : list
        Receives ("N_Uz", series, phi, phi, value (%), stderr) per point.
    suffix : str
        Appended to the family in the legend and the CSV.
    fmt : str
        matplotlib format of the points.
    """
    for fam, d in sw.items():
        ax.errorbar(
            d["phi"],
            d["N_Uz"],
            yerr=error_bars(d["N_Uz_se"]),
            fmt=fmt,
            ms=4,
            capsize=2,
            label=f"{fam}{suffix}",
        )
        rows.extend(
            ("N_Uz", f"{fam}{suffix}", p, p, v, s) for p, v, s in zip(d["phi"], d["N_Uz"], d["N_Uz_se"])
        )
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(r"$N_{U_z}$ (% moving against gravity)")
    legend(ax)


def rdf_axes(ax, rs, rows, fam, label=phi_label) -> None:
    """g(r) of all bodies, one curve per case.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    rs : list of CaseResult
        Cases with pair statistics (``r.rdf`` not None).
    rows : list
        Receives (fam, phi, r/R, g, stderr) per bin.
    fam : str
        The family (CSV).
    label : callable
        CaseResult -> legend label.
    """
    for r in rs:
        e = r.rdf["r_edges"]
        x = 0.5 * (e[1:] + e[:-1])
        ax.plot(x, r.rdf["g"][0], lw=1, label=label(r))
        rows.extend((fam, r.phi, xi, gi, si) for xi, gi, si in zip(x, r.rdf["g"][0], r.rdf["g_se"][0]))
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel(r"$r / R$")
    ax.set_ylabel(Y_GR)
    legend(ax)


#: The colour scale of g(z, r) reaches at least 2 and at most this percentile of the map.
GZR_VMAX_PERCENTILE = 99.5


def gzr_axes(fig, ax, r, fam, rows) -> None:
    """g(z, r) of one case as a heat map with its colour bar.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure of ``ax`` (for the colour bar).
    ax : matplotlib.axes.Axes
    r : CaseResult
        A case with pair statistics.
    fam : str
        The family (title and CSV).
    rows : list
        Receives (fam, phi, z/R, r/R, g, stderr) per cell.
    """
    re_, ze = r.rdf["gzr_r_edges"], r.rdf["gzr_z_edges"]
    vmax = max(2.0, float(np.nanpercentile(r.rdf["gzr"], GZR_VMAX_PERCENTILE)))
    ax.grid(False)
    im = ax.pcolormesh(
        re_, ze, r.rdf["gzr"], cmap="viridis", shading="flat", vmin=0.0, vmax=vmax, rasterized=True
    )
    fig.colorbar(im, ax=ax, label=r"$g(z, r)$")
    ax.set_aspect("equal")
    ax.set_xlabel(r"$r / R$ (horizontal)")
    ax.set_ylabel(r"$z / R$ (vertical)")
    ax.set_title(f"{fam}, $\\phi$ = {r.phi:.3g}")
    rc, zc = 0.5 * (re_[1:] + re_[:-1]), 0.5 * (ze[1:] + ze[:-1])
    for a, z in enumerate(zc):
        rows.extend((fam, r.phi, z, x, r.rdf["gzr"][a, b], r.rdf["gzr_se"][a, b]) for b, x in enumerate(rc))
