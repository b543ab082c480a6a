"""The figures of mixtures (the paper's figs. 11-13 and supplementary fig. 2), one at a time.

:func:`mixture_figures` yields the four figures of ``plot --figure bidisperse``: per-species
U_sed and the ratio of the species, sigma and Gamma, the PDF and N_Uz, and g(r) within each
species; :func:`pyrmb.analysis.plots.plot_bidisperse` writes each one before the next is drawn.
"""

from __future__ import annotations

import numpy as np

from pyrmb.analysis.case_analysis import sweep_table
from pyrmb.analysis.figure_style import (
    X_PHI,
    Y_GR,
    Y_USED,
    NotApplicable,
    error_bars,
    families,
    grid,
    legend,
    plt,
)
from pyrmb.analysis.panels import PDF_HEADER, SIGMA_HEADER, nuz_axes, pdf_axes, sigma_axes

__all__ = ["mixture_figures", "USED_HEADER", "RDF_HEADER", "SAME_PHI_ATOL"]

#: CSV columns of the U_sed figure.
USED_HEADER = ["quantity", "series", "phi", "value", "stderr"]
#: CSV columns of the g(r) figure.
RDF_HEADER = ["family", "phi", "pairs within", "r/R", "g", "stderr"]
#: A mixture and a monodisperse run are at the same phi when the values differ by less than this.
SAME_PHI_ATOL = 1e-4


def _used_figure(mix, species, sw_mono):
    """The U_sed figure of a mixture, with its table rows.

    (a) U_sed per species vs phi, (b) the ratio of the first two species, (c) U_sed of the
    mixture minus that of the monodisperse first species at equal phi -> (fig, rows).
    """
    fig, (ax, axr, axd) = plt.subplots(1, 3, figsize=(13, 3.6))
    rows = []
    for g in ("all",) + tuple(species):
        for fam, d in sweep_table(mix, g).items():
            lab = "whole suspension" if g == "all" else g
            ax.errorbar(
                d["phi"],
                d["U_sed"],
                yerr=error_bars(d["U_sed_se"]),
                fmt="o-",
                ms=4,
                capsize=2,
                label=f"{lab} ({fam})",
            )
            rows.extend(
                ("U_sed/U0", f"{lab} ({fam})", p, v, s)
                for p, v, s in zip(d["phi"], d["U_sed"], d["U_sed_se"])
            )
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(Y_USED)
    legend(ax)
    for fam, rs in families([r for r in mix if r.ratio is not None]).items():
        (a, b) = rs[0].ratio[0]
        ph = [r.phi for r in rs]
        ax_y = [r.ratio[1] for r in rs]
        ax_e = [r.ratio[2] for r in rs]
        axr.errorbar(ph, ax_y, yerr=error_bars(ax_e), fmt="s-", ms=4, capsize=2, label=fam)
        rows.extend((f"U_{a}/U_{b}", fam, p, v, s) for p, v, s in zip(ph, ax_y, ax_e))
        axr.set_ylabel(f"$U_\\mathrm{{sed}}^\\mathrm{{{a}}} / U_\\mathrm{{sed}}^\\mathrm{{{b}}}$")
    axr.axhline(1.0, color="k", lw=0.6, ls=":")
    axr.set_xlabel(X_PHI)
    legend(axr)
    for fam, d in sweep_table(mix, "all").items():
        first = fam.split("+")[0].split(":")[0]
        for mf, dm in sw_mono.items():
            if mf.split(":")[0] != first:
                continue
            ph, dv, de = [], [], []
            for i, p in enumerate(d["phi"]):
                j = np.flatnonzero(np.isclose(dm["phi"], p, rtol=0, atol=SAME_PHI_ATOL))
                if j.size:
                    ph.append(p)
                    dv.append(d["U_sed"][i] - dm["U_sed"][j[0]])
                    de.append(float(np.hypot(d["U_sed_se"][i], dm["U_sed_se"][j[0]])))
            if ph:
                axd.errorbar(ph, dv, yerr=error_bars(de), fmt="d-", ms=4, capsize=2, label=f"{fam} - {mf}")
                rows.extend(("U_mix - U_mono", f"{fam} - {mf}", p, v, e) for p, v, e in zip(ph, dv, de))
    paired = axd.has_data()  # before the zero line, which counts as data
    axd.axhline(0.0, color="k", lw=0.6, ls=":")
    axd.set_xlabel(X_PHI)
    axd.set_ylabel(r"$(U_\mathrm{sed}^\mathrm{mixture} - U_\mathrm{sed}^\mathrm{mono}) / U_0$")
    if paired:
        legend(axd)
    else:
        axd.text(
            0.5,
            0.5,
            "no monodisperse run\nof the first species\nat the same $\\phi$",
            ha="center",
            va="center",
            transform=axd.transAxes,
            fontsize=8,
        )
    fig.tight_layout()
    return fig, rows


def _sigma_figure(mix, species, sw_mono):
    """sigma_par, sigma_perp, Gamma per species and of the monodisperse runs -> (fig, rows)."""
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    rows = []
    for g in ("all",) + tuple(species):
        sigma_axes(axes, sweep_table(mix, g), rows, label_suffix=f" [{g}]")
    sigma_axes(axes, sw_mono, rows, label_suffix=" [monodisperse]", guide=False, fmt="x--")
    fig.tight_layout()
    return fig, rows


def _pdf_figure(mix, species, sw_mono):
    """The PDF per species (curves per phi) and N_Uz per species -> (fig, rows)."""
    fig, axes = grid(len(species) + 1, ncols=len(species) + 1, size=(4.0, 3.4))
    rows = []
    for ax, g in zip(axes, species):
        rs = sorted([r for r in mix if g in r.groups], key=lambda r: r.phi)
        pdf_axes(ax, rs, lambda r, g=g: r.groups.index(g), rows, g)
    for g in ("all",) + tuple(species):
        nuz_axes(axes[-1], sweep_table(mix, g), rows, suffix=f" [{g}]")
    nuz_axes(axes[-1], sw_mono, rows, suffix=" [monodisperse]", fmt="x--")
    fig.tight_layout()
    return fig, rows


def _rdf_figure(mr):
    """g(r) of all bodies and of the pairs within each species, one panel per case -> (fig, rows)."""
    fig, axes = grid(len(mr), ncols=min(4, len(mr)), size=(4.0, 3.2))
    rows = []
    for ax, r in zip(axes, mr):
        e = r.rdf["r_edges"]
        x = 0.5 * (e[1:] + e[:-1])
        for g, name in enumerate(r.groups):
            ax.plot(x, r.rdf["g"][g], lw=1, label=r.group_label(g) if g else "all pairs")
            rows.extend(
                (r.family, r.phi, name, xi, gi, si) for xi, gi, si in zip(x, r.rdf["g"][g], r.rdf["g_se"][g])
            )
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.set_xlabel(r"$r / R$")
        ax.set_ylabel(Y_GR)
        ax.set_title(f"{r.family}, $\\phi$ = {r.phi:.3g}")
        legend(ax)
    fig.tight_layout()
    return fig, rows


def mixture_figures(results):
    """The figures of the mixtures among the cases, drawn one at a time.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult
        The cases; mixtures (more than one species, periodic box) are drawn, monodisperse
        periodic cases of their species are drawn beside them for comparison (the paper's
        insets).

    Yields
    ------
    suffix : str
        ``"used"``, ``"sigma"``, ``"pdf"``, then ``"rdf"`` when a mixture has pair statistics.
    fig : matplotlib.figure.Figure
    header : list of str
        The CSV columns.
    rows : list
        The plotted numbers.

    Raises
    ------
    NotApplicable
        No mixture among the cases (raised by the first ``next``).
    """
    mix = [r for r in results if len(r.groups) > 2 and r.L > 0]
    if not mix:
        raise NotApplicable("no mixture (run with more than one species) among the runs")
    species = []
    for r in mix:
        species.extend(g for g in r.groups[1:] if g not in species)
    mono = [r for r in results if len(r.groups) == 1 and r.L > 0 and r.species and r.species[0] in species]
    sw_mono = sweep_table(mono, "all")
    fig, rows = _used_figure(mix, species, sw_mono)
    yield "used", fig, USED_HEADER, rows
    fig, rows = _sigma_figure(mix, species, sw_mono)
    yield "sigma", fig, SIGMA_HEADER, rows
    fig, rows = _pdf_figure(mix, species, sw_mono)
    yield "pdf", fig, PDF_HEADER, rows
    mr = sorted([r for r in mix if r.rdf is not None], key=lambda r: (r.family, r.phi))
    if mr:
        fig, rows = _rdf_figure(mr)
        yield "rdf", fig, RDF_HEADER, rows
