"""Every figure ``plot`` writes is legible.

Every figure ``plot`` writes is legible: >= 150 dpi, a readable size, labelled axes (quantity
and unit, or the scale it is divided by), one style; and the overview page has panels (a)-(h).
"""

import math
import re

import matplotlib.image as mpimg
import numpy as np
import pytest

from bodies_run import random_mixture_run
from pyrmb.analysis import plots, snapshot
from pyrmb.analysis.cli import main_plot
from pyrmb.analysis.synthetic import write_synthetic_run
from test_snapshot import png_dpi

V = 4 * math.pi / 3
MIN_DPI = 150
MIN_FONT_PT = 7.0
#: An axis label names a quantity and its unit: a scale it is divided by ("r / R"), a unit or
#: meaning in parentheses, or a pure number named as such (fraction, number of, %).
UNIT = re.compile(r"/|\(.+\)|fraction|number|%")


@pytest.fixture(scope="module")
def every_figure(tmp_path_factory):
    """Every matplotlib figure that ``plot`` makes.

    Run ``plot --figure all --figure snapshot`` on runs for which no figure is skipped, and
    keep every matplotlib figure handed to ``save`` (before it is closed).
    """
    d = tmp_path_factory.mktemp("runs")
    for phi in (0.05, 0.2):
        L = (8 * V / phi) ** (1 / 3)
        u = (1 - phi) ** 5.9
        write_synthetic_run(d / f"s{phi}", M=8, T=30, L=L, seed=1, mean=u, sd_par=0.3 * u, sd_perp=0.15 * u)
        write_synthetic_run(
            d / f"m{phi}",
            M=8,
            T=30,
            L=L,
            seed=2,
            species=np.repeat([0, 1], 4),
            mean=[1.1 * u, u],
            sd_par=0.3 * u,
        )
    write_synthetic_run(d / "s27", M=27, T=30, L=(27 * V / 0.05) ** (1 / 3), seed=3, mean=0.74)
    write_synthetic_run(
        d / "pair",
        M=2,
        T=20,
        L=0.0,
        phi=0.0,
        mean=1.4,
        sd_par=0.001,
        sd_perp=0.001,
        positions=[[0, 0, 0], [0, 0, 3.0]],
        case="pair vertical",
    )
    random_mixture_run(d / "bodies", M=8, T=3, L=6.0)
    figs = {}
    mp = pytest.MonkeyPatch()
    original = plots.save

    def keep(fig, out_dir, stem, header, rows):
        figs[stem] = fig
        return original(fig, out_dir, stem, header, rows)

    mp.setattr(plots, "save", keep)
    mp.setattr(snapshot, "save", keep)
    out = tmp_path_factory.mktemp("fig")
    try:
        assert (
            main_plot(
                [str(d), "-o", str(out), "--rdf-frames", "8", "--figure", "all", "--figure", "snapshot"]
            )
            == 0
        )
    finally:
        mp.undo()
    return out, figs


def _label_texts(fig):
    """(what, text, fontsize) of every axis label of every visible axes with axes drawn."""
    out = []
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison:
            continue
        if hasattr(ax, "_colorbar"):  # a colour bar: its long axis is labelled
            lab = ax.yaxis.label if ax.yaxis.label.get_text() else ax.xaxis.label
            out.append(("colorbar", lab.get_text(), lab.get_fontsize()))
            continue
        for axis in (ax.xaxis, ax.yaxis):
            out.append((ax.get_title() or "axes", axis.label.get_text(), axis.label.get_fontsize()))
    return out


def test_every_figure_is_produced(every_figure):
    out, figs = every_figure
    stems = set(figs)
    expected = {s for s in plots.FIGURES if s != "bidisperse"} | {
        "bidisperse_used",
        "bidisperse_sigma",
        "bidisperse_pdf",
        "bidisperse_rdf",
    }
    assert expected <= stems
    assert any(s.startswith("snapshot_") for s in stems)
    for s in stems:
        assert (out / f"{s}.png").exists() and (out / f"{s}.pdf").exists()


def test_every_png_is_at_least_150_dpi_and_readable_size(every_figure):
    out, figs = every_figure
    for stem, fig in figs.items():
        png = out / f"{stem}.png"
        dpi = png_dpi(png)
        assert dpi >= MIN_DPI, (stem, dpi)
        h, w = mpimg.imread(png).shape[:2]
        # at least 4 x 3 inches at that resolution, so 8-10 pt text is 20+ pixels tall
        assert w >= 4 * MIN_DPI and h >= 3 * MIN_DPI, (stem, w, h)
        w_in, h_in = fig.get_size_inches()
        assert w_in <= 17 and h_in <= 12, (stem, w_in, h_in)  # fits a page or a screen


def test_every_axis_is_labelled_with_quantity_and_unit(every_figure):
    _, figs = every_figure
    for stem, fig in figs.items():
        labels = _label_texts(fig)
        assert labels, stem
        for where, text, _ in labels:
            assert text.strip(), f"{stem}: unlabelled axis in {where!r}"
            assert UNIT.search(text), f"{stem}: axis label {text!r} gives no unit or scale"


def test_one_style_and_legible_text(every_figure):
    _, figs = every_figure
    label_sizes = {size for fig in figs.values() for _, _, size in _label_texts(fig)}
    assert label_sizes == {plots.STYLE["axes.labelsize"]}
    for stem, fig in figs.items():
        for t in fig.findobj(lambda a: hasattr(a, "get_fontsize") and hasattr(a, "get_text")):
            if t.get_text().strip() and t.get_visible():
                assert t.get_fontsize() >= MIN_FONT_PT, (stem, t.get_text(), t.get_fontsize())


def test_overview_has_the_paper_panels(every_figure):
    _, figs = every_figure
    fig = figs["overview"]
    tags = sorted(
        t.get_text() for ax in fig.axes for t in ax.texts if re.fullmatch(r"\([a-h]\)", t.get_text())
    )
    assert tags == [f"({c})" for c in "abcdefgh"]
    titled = {ax.get_title() for ax in fig.axes}
    assert {"settling velocity", "hindered settling", "anisotropy", "microstructure"} <= titled
    for ax in fig.axes:  # every panel has data for these periodic runs
        assert ax.axison and ax.has_data(), ax.get_title()


def test_mixture_alone_says_why_its_difference_panel_is_empty(tmp_path, monkeypatch):
    """Panel (c) of bidisperse_used needs a monodisperse run at the mixture's phi; without one it says so."""
    random_mixture_run(tmp_path / "mix", M=8, T=3, L=6.0)
    figs = {}
    original = plots.save

    def keep(fig, out_dir, stem, header, rows):
        figs[stem] = fig
        return original(fig, out_dir, stem, header, rows)

    monkeypatch.setattr(plots, "save", keep)
    assert main_plot([str(tmp_path / "mix"), "-o", str(tmp_path / "fig"), "--rdf-frames", "2"]) == 0
    axd = figs["bidisperse_used"].axes[2]
    assert not axd.containers
    assert any("no monodisperse" in t.get_text() for t in axd.texts), [t.get_text() for t in axd.texts]
