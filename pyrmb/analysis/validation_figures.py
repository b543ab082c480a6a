"""The figures that check the method: two bodies in free space and the domain size.

``plot --figure pairs`` (the paper's fig. 2b: U/U0 of two bodies against r/R, with Batchelor's
far field and the exact rigid-sphere values of docs/validation.md#two-spheres) and
``plot --figure domainsize`` (fig. 3: U_sed/U0 against M at fixed phi, extrapolated in
M^(-1/3)).  Each ``*_figure`` draws its figure and returns it with its CSV columns and rows;
:mod:`pyrmb.analysis.plots` writes it.
"""

from __future__ import annotations

import numpy as np

from pyrmb.analysis.figure_style import Y_USED, NotApplicable, error_bars, grid, legend, plt
from pyrmb.reference_values import TWO_SPHERES_EXACT

__all__ = [
    "PAIR_VERTICAL_COS",
    "PAIR_HORIZONTAL_COS",
    "PAIRS_HEADER",
    "DOMAIN_SIZE_HEADER",
    "pairs_axes",
    "domain_size_axes",
    "pairs_figure",
    "domain_size_figure",
]

#: CSV columns of the two-body figure (the rows of :func:`pairs_axes`).
PAIRS_HEADER = ["orientation", "r/R", "|cos(angle to vertical)|", "U_sed/U0", "stderr", "run"]
#: CSV columns of the domain-size figure (the rows of :func:`domain_size_axes`).
DOMAIN_SIZE_HEADER = ["species", "phi", "M", "U_sed/U0", "stderr", "U_inf (fit in M^-1/3)"]

#: |cos| of the angle between the line of centres and the vertical above which a pair counts as
#: vertical, and below which it counts as horizontal (between them: oblique).
PAIR_VERTICAL_COS = 0.99
PAIR_HORIZONTAL_COS = 0.01


def pairs_axes(ax, pts, rows) -> None:
    """U/U0 of two bodies in free space against r/R, with the far field and the exact values.

    The far field is Batchelor's (1972) series, the exact values those of rigid spheres
    (docs/validation.md#two-spheres, :data:`pyrmb.reference_values.TWO_SPHERES_EXACT`).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    pts : list of dict
        Per run: ``r`` (centre distance / R), ``cos`` (|cos| of its angle to the vertical),
        ``U`` (U/U0), ``U_se`` and ``run``.
    rows : list
        Receives (orientation, r/R, cos, U_sed/U0, stderr, run) per run.
    """
    rr = np.linspace(2.0, max(10.0, max(p["r"] for p in pts)), 200)
    hi, lo = PAIR_VERTICAL_COS, PAIR_HORIZONTAL_COS
    for label, sel, far, mk in (
        ("vertical", lambda c: c > hi, 1 + 1.5 / rr - 1 / rr**3, "o"),
        ("horizontal", lambda c: c < lo, 1 + 0.75 / rr + 0.5 / rr**3, "s"),
        ("oblique", lambda c: lo <= c <= hi, None, "^"),
    ):
        ps = sorted([p for p in pts if sel(p["cos"])], key=lambda p: p["r"])
        if ps:
            eb = ax.errorbar(
                [p["r"] for p in ps],
                [p["U"] for p in ps],
                yerr=error_bars([p["U_se"] for p in ps]),
                fmt=mk,
                ms=5,
                capsize=2,
                label=f"{label} (pyrmb)",
            )
            rows.extend((label, p["r"], p["cos"], p["U"], p["U_se"], p["run"]) for p in ps)
            color = eb[0].get_color()
        else:
            color = None
        if far is not None:
            ax.plot(rr, far, ls="--", lw=1, color=color, label=f"{label}, far field O(r$^{{-3}}$)")
            exact = TWO_SPHERES_EXACT[label]
            ax.plot(
                list(exact),
                list(exact.values()),
                "k" + mk,
                mfc="none",
                ms=6,
                label=f"{label}, exact rigid spheres",
            )
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel(r"$r / R$")
    ax.set_ylabel(r"$U_\mathrm{sed} / U_0$")
    legend(ax)


def domain_size_axes(ax, species, phi, rs, rows) -> None:
    """U_sed/U0 against the number of bodies M at one phi, extrapolated linearly in M^(-1/3).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    species : tuple of str
        The species of the cases.
    phi : float
        Their volume fraction.
    rs : list of CaseResult
        The cases, at least two values of M, sorted by M.
    rows : list
        Receives (species, phi, M, U_sed/U0, stderr, U_inf) per case.
    """
    M = np.array([r.n_bodies for r in rs], dtype=float)
    U = np.array([r.stats["U_sed"][0] for r in rs])
    E = np.array([r.stats_se["U_sed"][0] for r in rs])
    ax.errorbar(M, U, yerr=error_bars(E), fmt="o-", ms=4, capsize=2, label="pyrmb")
    x = M ** (-1.0 / 3.0)
    slope, icpt = np.polyfit(x, U, 1)
    mm = np.geomspace(M.min(), M.max(), 50)
    ax.plot(
        mm,
        icpt + slope * mm ** (-1 / 3),
        "k--",
        lw=1,
        label=f"$U_\\infty$ + c $M^{{-1/3}}$, $U_\\infty$ = {icpt:.3f}",
    )
    ax.set_xscale("log")
    ax.set_xlabel("number of bodies $M$")
    ax.set_ylabel(Y_USED)
    ax.set_title(f"{'+'.join(species)}, $\\phi$ = {phi:.3g}")
    legend(ax)
    rows.extend(("+".join(species), phi, int(m), u, e, icpt) for m, u, e in zip(M, U, E))


def pairs_figure(results):
    """The two-body figure of the free-space two-body cases.

    Parameters
    ----------
    results : list of CaseResult
        The analysed cases; their ``pairs`` points are drawn.

    Returns
    -------
    fig : matplotlib.figure.Figure
    header : list of str
        :data:`PAIRS_HEADER`.
    rows : list of tuple
        The plotted numbers.

    Raises
    ------
    NotApplicable
        No two-body case in free space.
    """
    pts = [p for r in results for p in r.pairs]
    if not pts:
        raise NotApplicable("no two-body run in free space (L = 0) among the runs")
    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    rows = []
    pairs_axes(ax, pts, rows)
    fig.tight_layout()
    return fig, PAIRS_HEADER, rows


def domain_size_figure(results):
    """The domain-size figure: one panel per species and phi with cases of two or more M.

    Parameters
    ----------
    results : list of CaseResult
        The analysed cases; periodic ones are grouped by species and phi.

    Returns
    -------
    fig : matplotlib.figure.Figure
    header : list of str
        :data:`DOMAIN_SIZE_HEADER`.
    rows : list of tuple
        The plotted numbers.

    Raises
    ------
    NotApplicable
        No volume fraction with cases of two or more body numbers M.
    """
    keys = {}
    for r in results:
        if r.L > 0:
            keys.setdefault((r.species, round(r.phi, 6)), []).append(r)
    keys = {
        k: sorted(v, key=lambda r: r.n_bodies) for k, v in keys.items() if len({r.n_bodies for r in v}) >= 2
    }
    if not keys:
        raise NotApplicable("no volume fraction with runs of at least two body numbers M")
    fig, axes = grid(len(keys), ncols=min(3, len(keys)), size=(4.2, 3.4))
    rows = []
    for ax, ((species, phi), rs) in zip(axes, keys.items()):
        domain_size_axes(ax, species, phi, rs, rows)
    fig.tight_layout()
    return fig, DOMAIN_SIZE_HEADER, rows
