"""The figures of the paper's results, all at once: ``python -m pyrmb plot DIR... --paper -o OUT``.

Each entry of :data:`PAPER_FIGURES` draws one figure of the paper (numbered as in the paper) from
the analysed cases through the figures of :mod:`pyrmb.analysis.plots` (so every file is written
by ``plots.save``: PNG, PDF and the CSV of the plotted numbers).  The monodisperse figures
(4-9) show the monodisperse cases only, one family (shape and campaign case) per curve, panel or
row; the mixture has its own (10-13, supplementary 2), with the monodisperse cases of its
species beside it where the paper compares them.

==================  ===========================  ===================================================
name                files                        content
==================  ===========================  ===================================================
``pairs``           ``fig02_pairs``              two bodies in free space, U/U0 against r/R
``domainsize``      ``fig03_domainsize``         U_sed/U0 against M at fixed phi
``usedt``           ``fig04_usedt_<family>``     U_sed(t)/U0, one panel per phi, one file per family
``usedphi``         ``fig05_usedphi``            U_sed/U0 against phi; Batchelor 1 - 6.55 phi,
                                                 Hayakawa-Ichiki, Richardson-Zaki with our fitted n
                                                 (and its error) and with the paper's n
``sigma``           ``fig06_sigma``              sigma_par, sigma_perp (insets: against phi^(1/2)
                                                 for phi <= 0.1) and Gamma against phi
``pdf``             ``fig07_pdf``                PDF of U_z/U_sed per family, N_Uz against phi
``rdf``             ``fig08_rdf``                g(r) per family
``gzr``             ``fig09_gzr_<family>``       g(z, r) for |z|, r <= 6 R, one panel per phi
``mixture_usedt``   ``fig10_mixture_usedt_<f>``  the mixture's U_sed(t)/U0 per species, per phi
``mixture``         ``fig11_mixture_usedphi``,   per species U_sed against phi, U_sphere/U_cube and
                    ``fig12_mixture_sigma``,     the mixture minus the monodisperse spheres;
                    ``fig13_mixture_pdf``,       sigma and Gamma; PDFs and N_Uz; g(r) within
                    ``supp2_mixture_rdf``        each species
==================  ===========================  ===================================================

A figure with nothing to show for the runs (no cubes, no mixture, no free-space pair) raises
:class:`pyrmb.analysis.figure_style.NotApplicable`; ``plot --paper`` then skips it.
"""

from __future__ import annotations

import re

from pyrmb.analysis import plots
from pyrmb.analysis.figure_style import NotApplicable, families, grid
from pyrmb.analysis.mixture_figures import mixture_figures
from pyrmb.analysis.panels import gzr_axes

__all__ = ["PAPER_FIGURES", "MIXTURE_STEMS", "GZR_VIEW_R", "monodisperse", "mixtures", "family_tag"]

#: Half-width of the g(z, r) panels, in units of R: the first two neighbour shells.
GZR_VIEW_R = 6.0
#: Panels per row of the g(z, r) figures, and the size of one panel (inches).
GZR_COLUMNS = 4
GZR_PANEL = (3.2, 3.8)
#: CSV columns of the g(z, r) figures (the rows of :func:`pyrmb.analysis.panels.gzr_axes`).
GZR_HEADER = ["family", "phi", "z/R", "r/R", "g", "stderr"]
#: The file stem of each figure that :func:`pyrmb.analysis.mixture_figures.mixture_figures` yields.
MIXTURE_STEMS = {
    "used": "fig11_mixture_usedphi",
    "sigma": "fig12_mixture_sigma",
    "pdf": "fig13_mixture_pdf",
    "rdf": "supp2_mixture_rdf",
}


def monodisperse(results) -> list:
    """The periodic cases of one species (the paper's figures 4-9)."""
    return [r for r in results if len(r.groups) == 1 and r.L > 0]


def mixtures(results) -> list:
    """The periodic cases of several species (the paper's figures 10-13)."""
    return [r for r in results if len(r.groups) > 1 and r.L > 0]


def family_tag(family: str) -> str:
    """A file-name-safe form of a family label (``sphere42:125 (spheres)`` -> ``sphere42_125_spheres``)."""
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", family).strip("_") or "family"


def _need(rs, what):
    """`rs`, or NotApplicable when it is empty."""
    if not rs:
        raise NotApplicable(f"no {what} among the runs")
    return rs


def _mono(results):
    """The monodisperse periodic cases, or NotApplicable when there are none."""
    return _need(monodisperse(results), "monodisperse periodic case")


def _used_t_per_family(rs, out_dir, prefix):
    """One U_sed(t) figure per family of `rs`, one panel per phi -> the files written."""
    paths = []
    for fam, cases in families(rs).items():
        paths += plots.plot_used_t(cases, out_dir, stem=f"{prefix}_{family_tag(fam)}")
    return paths


def fig02_pairs(results, out_dir):
    """Fig. 2b: two bodies in free space (:func:`pyrmb.analysis.plots.plot_pairs`)."""
    return plots.plot_pairs(results, out_dir, stem="fig02_pairs")


def fig03_domain_size(results, out_dir):
    """Fig. 3: U_sed/U0 against M at fixed phi (:func:`pyrmb.analysis.plots.plot_domain_size`)."""
    return plots.plot_domain_size(results, out_dir, stem="fig03_domainsize")


def fig04_used_t(results, out_dir):
    """Fig. 4: U_sed(t)/U0 of the monodisperse cases, one file per family, one panel per phi."""
    return _used_t_per_family(_mono(results), out_dir, "fig04_usedt")


def fig05_used_phi(results, out_dir):
    """Fig. 5: U_sed/U0 against phi with the settling laws (:func:`pyrmb.analysis.plots.plot_used_phi`)."""
    return plots.plot_used_phi(_mono(results), out_dir, stem="fig05_usedphi")


def fig06_sigma(results, out_dir):
    """Fig. 6: sigma_par, sigma_perp with the phi^(1/2) insets, Gamma (:func:`pyrmb.analysis.plots.plot_sigma`)."""
    return plots.plot_sigma(_mono(results), out_dir, stem="fig06_sigma")


def fig07_pdf(results, out_dir):
    """Fig. 7: PDF of U_z/U_sed per family and N_Uz against phi (:func:`pyrmb.analysis.plots.plot_pdf`)."""
    return plots.plot_pdf(_mono(results), out_dir, stem="fig07_pdf")


def fig08_rdf(results, out_dir):
    """Fig. 8: g(r) per family (:func:`pyrmb.analysis.plots.plot_rdf`)."""
    return plots.plot_rdf(_mono(results), out_dir, stem="fig08_rdf")


def fig09_gzr(results, out_dir):
    """Fig. 9: g(z, r) near a body, one file per family, one panel per phi.

    Each panel shows |z|, r <= ``GZR_VIEW_R`` (or L/2 if smaller), where the paper's structure
    is; the CSV holds the whole map (:func:`pyrmb.analysis.panels.gzr_axes`).
    """
    fams = families([r for r in _mono(results) if r.rdf is not None])
    if not fams:
        raise NotApplicable("g(z, r) needs pair statistics (none computed, or --no-pair)")
    paths = []
    for fam, rs in fams.items():
        fig, axes = grid(len(rs), ncols=GZR_COLUMNS, size=GZR_PANEL)
        rows = []
        for ax, r in zip(axes, rs):
            gzr_axes(fig, ax, r, fam, rows)
            view = min(GZR_VIEW_R, float(r.rdf["gzr_r_edges"][-1]))
            ax.set_xlim(0.0, view)
            ax.set_ylim(-view, view)
        fig.tight_layout()
        paths += plots.save(fig, out_dir, f"fig09_gzr_{family_tag(fam)}", GZR_HEADER, rows)
    return paths


def fig10_mixture_used_t(results, out_dir):
    """Fig. 10: U_sed(t)/U0 of the mixture and of each species, one file per family, one panel per phi."""
    return _used_t_per_family(_need(mixtures(results), "mixture"), out_dir, "fig10_mixture_usedt")


def fig11_13_mixture(results, out_dir):
    """Figs. 11-13 and supplementary fig. 2: the mixture against phi (:data:`MIXTURE_STEMS`)."""
    paths = []
    for suffix, fig, header, rows in mixture_figures(results):
        paths += plots.save(fig, out_dir, MIXTURE_STEMS[suffix], header, rows)
    return paths


#: Figure name (``plot --paper --figure NAME``) -> function(results, out_dir) -> files written.
PAPER_FIGURES = {
    "pairs": fig02_pairs,
    "domainsize": fig03_domain_size,
    "usedt": fig04_used_t,
    "usedphi": fig05_used_phi,
    "sigma": fig06_sigma,
    "pdf": fig07_pdf,
    "rdf": fig08_rdf,
    "gzr": fig09_gzr,
    "mixture_usedt": fig10_mixture_used_t,
    "mixture": fig11_13_mixture,
}
