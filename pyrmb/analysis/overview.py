"""The overview page of a run or campaign: panels (a)-(h) in the layout of the paper's figs. 4-8.

:func:`overview_figure` composes the panels of :mod:`pyrmb.analysis.panels`;
:func:`pyrmb.analysis.plots.plot_overview` writes it.
"""

from __future__ import annotations

from pyrmb.analysis import observables as obs
from pyrmb.analysis.case_analysis import sweep_table
from pyrmb.analysis.figure_style import PANEL, Y_USED, case_label, families, legend, panel_label, plt
from pyrmb.analysis.panels import nuz_axes, pdf_axes, rdf_axes, sigma_axes, used_phi_axes

__all__ = ["overview_figure", "PANEL_TITLES"]

#: Titles of the panels (a)-(h).
PANEL_TITLES = (
    "settling velocity",
    "hindered settling",
    "vertical velocity PDF",
    "microstructure",
    "fluctuations along gravity",
    "fluctuations across gravity",
    "anisotropy",
    "bodies moving up",
)


def overview_figure(results):
    """The overview page of the paper's figures 4-8, panels (a)-(h).

    Draw the overview page: U_sed(t)/U0, U_sed/U0 vs phi (with Richardson-Zaki, Batchelor,
    Hayakawa-Ichiki), the PDF of U_z/U_sed, g(r), sigma_par, sigma_perp, Gamma and N_Uz vs phi.

    A panel without data for these cases (free space: no phi sweep, no g(r)) says so.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult
        The analysed cases (at least one).

    Returns
    -------
    fig : matplotlib.figure.Figure
    header : list of str
        The CSV columns: case, family, phi, n_runs, then each statistic and its stderr.
    rows : list of tuple
        The per-case table (whole suspension).
    """
    fig, axes = plt.subplots(2, 4, figsize=(4 * PANEL[0], 2 * PANEL[1] + 0.5))
    ax = axes.ravel()
    for r in results:  # (a) U_sed(t), whole suspension
        (line,) = ax[0].plot(r.t, r.used_t[:, 0], lw=1.0, label=case_label(r))
        ax[0].axhline(r.stats["U_sed"][0], color=line.get_color(), ls=":", lw=0.8)
    ax[0].set_xlabel(r"$t / t_s$")
    ax[0].set_ylabel(Y_USED)
    legend(ax[0])
    sw = sweep_table(results, "all")
    periodic = [r for r in results if r.L > 0 and "all" in r.groups]
    rdf = [r for r in results if r.rdf is not None]
    scratch = []
    if sw:
        used_phi_axes(ax[1], sw, scratch)  # (b)
        sigma_axes(ax[4:7], sw, scratch)  # (e), (f), (g)
        nuz_axes(ax[7], sw, scratch)  # (h)
    for fam, rs in families(periodic).items():  # (c)
        pdf_axes(ax[2], rs, lambda r: 0, scratch, fam, label=case_label)
    ax[2].set_title("")
    for fam, rs in families(rdf).items():  # (d)
        rdf_axes(ax[3], rs, scratch, fam, label=case_label)
    for a, what, ok in (
        (ax[1], "a phi sweep", sw),
        (ax[2], "the PDF", periodic),
        (ax[3], "g(r)", rdf),
        (ax[4], "a phi sweep", sw),
        (ax[5], "a phi sweep", sw),
        (ax[6], "a phi sweep", sw),
        (ax[7], "a phi sweep", sw),
    ):
        if not ok:
            a.set_axis_off()
            a.text(
                0.5,
                0.5,
                f"{what} needs runs\nin a periodic box",
                ha="center",
                va="center",
                transform=a.transAxes,
            )
    for a, tag, title in zip(ax, "abcdefgh", PANEL_TITLES):
        panel_label(a, tag, title)
    fig.tight_layout()
    names = obs.STAT_NAMES
    rows = [
        (r.case, r.family, r.phi, r.n_runs, *[x for k in names for x in (r.stats[k][0], r.stats_se[k][0])])
        for r in results
    ]
    header = ["case", "family", "phi", "n_runs"] + [x for k in names for x in (k, k + "_stderr")]
    return fig, header, rows
