"""One function per figure of the paper's results section (matplotlib Agg, PNG + PDF + CSV).

Every function takes a list of :class:`pyrmb.analysis.case_analysis.CaseResult` and an output folder,
writes ``<stem>.png``, ``<stem>.pdf`` and ``<stem>.csv`` (the plotted numbers) and returns the
paths.  A figure that has nothing to show for the given runs (no periodic box for g(r), no
mixture for the bidisperse figures) raises :class:`NotApplicable`.

=============  ==============================================================================
name           figure
=============  ==============================================================================
``pairs``      two bodies in free space: U/U0 vs r/R, vertical and horizontal (paper fig. 2b)
``domainsize`` U_sed/U0 vs M at fixed phi, extrapolated in M^(-1/3) (fig. 3)
``usedt``      U_sed(t)/U0 per case, per species for mixtures (paper figs. 4 and 10)
``usedphi``    U_sed/U0 vs phi with Batchelor, Richardson-Zaki (fitted n and the paper's n),
               Hayakawa-Ichiki (fig. 5)
``sigma``      sigma_par, sigma_perp with a phi^(1/2) guide and an inset against phi^(1/2) for
               phi <= 0.1, and Gamma vs phi (fig. 6)
``pdf``        PDF of U_z/U_sed per family and N_Uz vs phi (fig. 7)
``rdf``        g(r) per family (fig. 8)
``gzr``        g(z, r) heat maps, families x phi (fig. 9)
``bidisperse`` per-species U_sed vs phi and U_sphere/U_cube, sigma and Gamma, PDF and N_Uz
               (figs. 11-13), g(r) within each species (supplementary fig. 2)
``overview``   one page (a)-(h) of a run or campaign: U_sed(t), U_sed(phi), PDF, g(r), sigma_par,
               sigma_perp, Gamma, N_Uz (the layout of figs. 4-8)
=============  ==============================================================================

``plot --figure snapshot`` (pictures of the bodies) is :mod:`pyrmb.analysis.snapshot`.  Every PNG
is written at ``FIG_DPI`` with the common ``STYLE``; axis labels give quantity and unit (or the
scale it is divided by).

This module is the catalogue: what each figure shows, its files and its CSV columns.  The look
and the writing of the files are :mod:`pyrmb.analysis.figure_style` (re-exported here), the
panels :mod:`pyrmb.analysis.panels`, the mixture figures :mod:`pyrmb.analysis.mixture_figures`,
the two-body and domain-size figures :mod:`pyrmb.analysis.validation_figures`.
Every figure is written through this module's ``save``.
"""

from __future__ import annotations

from pyrmb.analysis.case_analysis import sweep_table
from pyrmb.analysis.figure_style import FIG_DPI, STYLE, NotApplicable, families, grid, panel_label, plt, save
from pyrmb.analysis.mixture_figures import mixture_figures
from pyrmb.analysis.overview import overview_figure
from pyrmb.analysis.panels import (
    PDF_HEADER,
    SIGMA_HEADER,
    gzr_axes,
    nuz_axes,
    pdf_axes,
    rdf_axes,
    sigma_axes,
    sqrt_phi_inset,
    used_phi_axes,
    used_t_axes,
)
from pyrmb.analysis.validation_figures import domain_size_figure, pairs_figure

#: CSV columns of the ``usedphi`` figure (the rows of :func:`pyrmb.analysis.panels.used_phi_axes`).
USED_PHI_HEADER = [
    "family",
    "phi",
    "U_sed/U0",
    "stderr",
    "n_RZ",
    "n_RZ_stderr",
    "richardson_zaki",
    "batchelor",
    "hayakawa_ichiki",
    "n_RZ_paper",
    "richardson_zaki_paper",
]

__all__ = [
    "NotApplicable",
    "USED_PHI_HEADER",
    "FIGURES",
    "FIG_DPI",
    "STYLE",
    "panel_label",
    "plot_overview",
    "plot_pairs",
    "plot_domain_size",
    "plot_used_t",
    "plot_used_phi",
    "plot_sigma",
    "plot_pdf",
    "plot_rdf",
    "plot_gzr",
    "plot_bidisperse",
    "save",
    "plt",
]


def plot_used_t(results, out_dir, stem="usedt", max_points=4000):
    """U_sed(t)/U0 against t/t_s, one panel per case, one line per group, SE band over runs.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.
    max_points : int
        At most this many frames per case are drawn (and written to the CSV): every k-th one;
        the full series is in the ``<case>_used_t.csv`` table of ``analyze``.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).
    """
    fig, axes = grid(len(results))
    rows = []
    for ax, r in zip(axes, results):
        used_t_axes(ax, r, rows, max_points)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["case", "group", "t/t_s", "U_sed/U0", "stderr"], rows)


def _sweep(results, group):
    """The phi sweep of ``group`` per family; NotApplicable without periodic runs."""
    sw = sweep_table(results, group)
    if not sw:
        raise NotApplicable("no periodic runs for a phi sweep")
    return sw


def plot_used_phi(results, out_dir, stem="usedphi", group="all"):
    """U_sed/U0 vs phi per family with the Batchelor, Richardson-Zaki and Hayakawa-Ichiki curves.

    Richardson-Zaki is drawn with our fitted n (and its error) and, for the paper's body models,
    with the paper's n (:data:`pyrmb.analysis.settling_laws.PAPER_RICHARDSON_ZAKI_N`).

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.
    group : str
        The group drawn: ``"all"`` or a species name.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No periodic case for a phi sweep of ``group``.
    """
    sw = _sweep(results, group)
    fig, ax = plt.subplots(figsize=(5.0, 4.0))
    rows = []
    used_phi_axes(ax, sw, rows, paper=True)
    fig.tight_layout()
    return save(fig, out_dir, stem, USED_PHI_HEADER, rows)


def plot_sigma(results, out_dir, stem="sigma", group="all"):
    """sigma_par and sigma_perp (with C phi^(1/2) guides) and Gamma against phi.

    sigma_par and sigma_perp get an inset against phi^(1/2) for phi <= 0.1, where the law is a
    straight line (:func:`pyrmb.analysis.panels.sqrt_phi_inset`; none without such a point).

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.
    group : str
        The group drawn: ``"all"`` or a species name.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No periodic case for a phi sweep of ``group``.
    """
    sw = _sweep(results, group)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6))
    rows = []
    sigma_axes(axes, sw, rows)
    for ax, key in zip(axes, ("sigma_par", "sigma_perp")):
        sqrt_phi_inset(ax, sw, key)
    fig.tight_layout()
    return save(fig, out_dir, stem, SIGMA_HEADER, rows)


def plot_pdf(results, out_dir, stem="pdf", group="all"):
    """PDF of U_z/U_sed (one panel per family, one curve per phi) and N_Uz against phi.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.
    group : str
        The group drawn: ``"all"`` or a species name.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No periodic case with ``group``.
    """
    fams = families([r for r in results if group in r.groups and r.L > 0])
    if not fams:
        raise NotApplicable("the PDF figure shows periodic runs only (none given)")
    fig, axes = grid(len(fams) + 1, ncols=len(fams) + 1, size=(4.0, 3.4))
    rows = []
    for ax, (fam, rs) in zip(axes, fams.items()):
        pdf_axes(ax, rs, lambda r: r.groups.index(group), rows, fam)
    nuz_axes(axes[-1], sweep_table(results, group), rows)
    fig.tight_layout()
    return save(fig, out_dir, stem, PDF_HEADER, rows)


def _rdf_families(results, what):
    """The families of the cases with pair statistics; NotApplicable without any."""
    fams = families([r for r in results if r.rdf is not None])
    if not fams:
        raise NotApplicable(f"{what} needs runs in a periodic box (none given, or pair statistics off)")
    return fams


def plot_rdf(results, out_dir, stem="rdf"):
    """g(r) of all bodies, one panel per family, one curve per phi.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No case with pair statistics (periodic box).
    """
    fams = _rdf_families(results, "g(r)")
    fig, axes = grid(len(fams), ncols=len(fams), size=(4.4, 3.4))
    rows = []
    for ax, (fam, rs) in zip(axes, fams.items()):
        rdf_axes(ax, rs, rows, fam)
        ax.set_title(fam)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["family", "phi", "r/R", "g", "stderr"], rows)


def plot_gzr(results, out_dir, stem="gzr"):
    """g(z, r) heat maps: rows are families, columns volume fractions.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No case with pair statistics (periodic box).
    """
    fams = _rdf_families(results, "g(z, r)")
    ncols = max(len(rs) for rs in fams.values())
    fig, axes = plt.subplots(len(fams), ncols, figsize=(3.2 * ncols, 3.0 * len(fams)), squeeze=False)
    rows = []
    for i, (fam, rs) in enumerate(fams.items()):
        for j in range(ncols):
            if j >= len(rs):
                axes[i, j].set_visible(False)
                continue
            gzr_axes(fig, axes[i, j], rs[j], fam, rows)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["family", "phi", "z/R", "r/R", "g", "stderr"], rows)


def plot_bidisperse(results, out_dir, stem="bidisperse"):
    """Write the figures of bidisperse mixtures.

    Mixtures: per-species U_sed vs phi and the ratio, sigma/Gamma, PDF and N_Uz, g(r) within
    each species, as ``<stem>_used``, ``_sigma``, ``_pdf`` and ``_rdf``
    (:func:`pyrmb.analysis.mixture_figures.mixture_figures`).

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No mixture among the cases.
    """
    paths = []
    for suffix, fig, header, rows in mixture_figures(results):
        paths += save(fig, out_dir, f"{stem}_{suffix}", header, rows)
    return paths


def plot_pairs(results, out_dir, stem="pairs"):
    """Write the two-body figure: U/U0 against r/R with its references.

    Two bodies settling in unbounded fluid: U/U0 against the centre distance r/R, vertical
    and horizontal lines of centres, with the far-field series of Batchelor (1972) and the exact
    rigid-sphere values of docs/validation.md#two-spheres.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No two-body case in free space.
    """
    fig, header, rows = pairs_figure(results)
    return save(fig, out_dir, stem, header, rows)


def plot_domain_size(results, out_dir, stem="domainsize"):
    """Write the domain-size figure: U_sed/U0 against M at fixed phi.

    U_sed/U0 against the number of bodies M at fixed phi (box side L grows with M), with the
    linear extrapolation in M^(-1/3) to the infinite system.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No volume fraction with cases of two or more body numbers M.
    """
    fig, header, rows = domain_size_figure(results)
    return save(fig, out_dir, stem, header, rows)


def plot_overview(results, out_dir, stem="overview"):
    """Write the overview page of a run or campaign and its CSV table.

    One page of a run or campaign in the layout of the paper's figures 4-8, panels (a)-(h):
    U_sed(t)/U0, U_sed/U0 vs phi (with Richardson-Zaki, Batchelor, Hayakawa-Ichiki), the PDF of
    U_z/U_sed, g(r), sigma_par, sigma_perp, Gamma and N_Uz vs phi.  A panel without data for
    these runs (free space: no phi sweep, no g(r)) says so.  The CSV is the per-case table.

    Parameters
    ----------
    results, out_dir, stem : list of CaseResult, str or Path, str
        The analysed cases, the output folder, the file name without suffix.

    Returns
    -------
    list of Path
        The files written (PNG, PDF, CSV).

    Raises
    ------
    NotApplicable
        No case.
    """
    if not results:
        raise NotApplicable("no runs")
    fig, header, rows = overview_figure(results)
    return save(fig, out_dir, stem, header, rows)


#: Figure name (``plot --figure NAME``) -> function.
FIGURES = {
    "overview": plot_overview,
    "pairs": plot_pairs,
    "domainsize": plot_domain_size,
    "usedt": plot_used_t,
    "usedphi": plot_used_phi,
    "sigma": plot_sigma,
    "pdf": plot_pdf,
    "rdf": plot_rdf,
    "gzr": plot_gzr,
    "bidisperse": plot_bidisperse,
}
