"""The look of every figure and how it is written: style, labels, panel tags, PNG + PDF + CSV.

Importing this module selects matplotlib's Agg backend (no display) and applies ``STYLE``.  The
figure functions of :mod:`pyrmb.analysis.plots` and :mod:`pyrmb.analysis.snapshot` write every
figure through :func:`save`.
"""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pyrmb.errors import UserError  # noqa: E402

__all__ = [
    "NotApplicable",
    "FIG_DPI",
    "STYLE",
    "PANEL",
    "X_PHI",
    "Y_USED",
    "Y_GR",
    "plt",
    "legend",
    "panel_label",
    "save",
    "grid",
    "error_bars",
    "families",
    "case_label",
]

X_PHI = r"volume fraction $\phi$"
Y_USED = r"$U_\mathrm{sed} / U_0$"
Y_GR = r"$g(r)$ (relative to an ideal gas)"

#: Resolution of every PNG (dots per inch); the PDF is vector.
FIG_DPI = 200
#: One style for every figure: sizes in points at the figure's size in inches (panels are about
#: 4 x 3.2 in, so a figure is legible printed at that size or shown at 100 %).
STYLE = {
    "font.size": 10,
    "axes.labelsize": 10,
    "axes.titlesize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
    "lines.linewidth": 1.3,
    "lines.markersize": 4.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "figure.dpi": 100,
    "savefig.dpi": FIG_DPI,
    "font.family": "DejaVu Sans",
}
plt.rcParams.update(STYLE)
#: Size of one panel in inches.
PANEL = (4.0, 3.2)
#: Margin around the drawing in the saved files, inches.
PAD_INCHES = 0.05


class NotApplicable(UserError):
    """The figure has nothing to show for these runs."""


def legend(ax) -> None:
    """Draw a legend in ``ax``, only when something in it is labelled.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    """
    if ax.get_legend_handles_labels()[0]:
        ax.legend()


def panel_label(ax, tag, title=None) -> None:
    """Put the paper's panel tag ``(a)`` at the top left of ``ax``, with an optional title.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    tag : str
        The letter, without parentheses.
    title : str, optional
        The axes' title.
    """
    ax.text(
        -0.02,
        1.02,
        f"({tag})",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontweight="bold",
        fontsize=11,
    )
    if title:
        ax.set_title(title)


def save(fig, out_dir, stem, header, rows) -> list[Path]:
    """Write a figure as ``stem.png`` and ``stem.pdf`` (then close it) and its numbers as ``stem.csv``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    out_dir : str or Path
        The output folder (created if needed).
    stem : str
        The file name without suffix.
    header : sequence of str
        The CSV column names.
    rows : iterable of sequence
        The CSV rows; floats are written with 8 significant digits.

    Returns
    -------
    list of Path
        The PNG, PDF and CSV files.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.pdf", out / f"{stem}.csv"]
    fig.savefig(paths[0], dpi=FIG_DPI, bbox_inches="tight", pad_inches=PAD_INCHES)
    fig.savefig(paths[1], bbox_inches="tight", pad_inches=PAD_INCHES)
    plt.close(fig)
    with open(paths[2], "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        for r in rows:
            wr.writerow([f"{x:.8g}" if isinstance(x, (float, np.floating)) else x for x in r])
    return paths


def grid(n, ncols=4, size=PANEL):
    """A figure with n panels in rows of at most ``ncols``; the unused cells are hidden.

    Parameters
    ----------
    n : int
        Number of panels (>= 1).
    ncols : int
        Panels per row.
    size : (float, float)
        Size of one panel, inches.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (n,)
    """
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def error_bars(a) -> np.ndarray:
    """Standard errors as matplotlib draws them: NaN (unknown) becomes 0.

    Parameters
    ----------
    a : array_like
        The errors.

    Returns
    -------
    ndarray of float, shape of ``a``
    """
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, 0.0)


def families(results) -> dict:
    """Cases sorted into families, each by increasing phi.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult

    Returns
    -------
    dict
        family name -> list of CaseResult sorted by phi, in order of first appearance.
    """
    fam = {}
    for r in results:
        fam.setdefault(r.family, []).append(r)
    return {f: sorted(rs, key=lambda r: r.phi) for f, rs in fam.items()}


def case_label(r) -> str:
    """Legend label of a case: its family and volume fraction.

    Parameters
    ----------
    r : pyrmb.analysis.case_analysis.CaseResult

    Returns
    -------
    str
    """
    return f"{r.family}, $\\phi$ = {r.phi:.3g}"
