"""One function per figure of the paper's results section (matplotlib Agg, PNG + PDF + CSV).

Every function takes a list of :class:`pyrmb.analysis.ensemble.CaseResult` and an output folder,
writes ``<stem>.png``, ``<stem>.pdf`` and ``<stem>.csv`` (the plotted numbers) and returns the
paths.  A figure that has nothing to show for the given runs (no periodic box for g(r), no
mixture for the bidisperse figures) raises :class:`NotApplicable`.

=============  ==============================================================================
name           figure
=============  ==============================================================================
``pairs``      two bodies in free space: U/U0 vs r/R, vertical and horizontal (paper fig. 2b)
``domainsize`` U_sed/U0 vs M at fixed phi, extrapolated in M^(-1/3) (fig. 3)
``usedt``      U_sed(t)/U0 per case, per species for mixtures (paper figs. 4 and 10)
``usedphi``    U_sed/U0 vs phi with Batchelor, Richardson-Zaki (fitted n), Hayakawa-Ichiki (fig. 5)
``sigma``      sigma_par, sigma_perp with a phi^(1/2) guide, and Gamma vs phi (fig. 6)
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
"""
from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pyrmb.errors import UserError  # noqa: E402
from pyrmb.reference_values import TWO_SPHERES_EXACT  # noqa: E402
from pyrmb.analysis import observables as obs  # noqa: E402
from pyrmb.analysis.ensemble import sweep_table  # noqa: E402

__all__ = ["NotApplicable", "FIGURES", "FIG_DPI", "STYLE", "panel_label", "plot_overview", "plot_pairs", "plot_domain_size", "plot_used_t", "plot_used_phi", "plot_sigma", "plot_pdf",
           "plot_rdf", "plot_gzr", "plot_bidisperse", "save"]

X_PHI = r"volume fraction $\phi$"
Y_USED = r"$U_\mathrm{sed} / U_0$"
Y_GR = r"$g(r)$ (relative to an ideal gas)"

#: Resolution of every PNG (dots per inch); the PDF is vector.
FIG_DPI = 200
#: One style for every figure: sizes in points at the figure's size in inches (panels are about
#: 4 x 3.2 in, so a figure is legible printed at that size or shown at 100 %).
STYLE = {"font.size": 10, "axes.labelsize": 10, "axes.titlesize": 10, "xtick.labelsize": 9,
         "ytick.labelsize": 9, "legend.fontsize": 8, "legend.framealpha": 0.85,
         "lines.linewidth": 1.3, "lines.markersize": 4.5, "axes.grid": True, "grid.alpha": 0.3,
         "grid.linewidth": 0.6, "figure.dpi": 100, "savefig.dpi": FIG_DPI, "font.family": "DejaVu Sans"}
plt.rcParams.update(STYLE)
#: Size of one panel in inches.
PANEL = (4.0, 3.2)


class NotApplicable(UserError):
    """The figure has nothing to show for these runs."""


def _legend(ax):
    """A small legend, only when something in the axes is labelled."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend()


def panel_label(ax, tag, title=None):
    """The paper's panel tag ``(a)`` at the top left of ``ax``, with an optional title."""
    ax.text(-0.02, 1.02, f"({tag})", transform=ax.transAxes, ha="right", va="bottom",
            fontweight="bold", fontsize=11)
    if title:
        ax.set_title(title)


def save(fig, out_dir, stem, header, rows) -> list[Path]:
    """Write ``stem.png``, ``stem.pdf`` (then close the figure) and ``stem.csv``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.pdf", out / f"{stem}.csv"]
    fig.savefig(paths[0], dpi=FIG_DPI, bbox_inches="tight", pad_inches=0.05)
    fig.savefig(paths[1], bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    with open(paths[2], "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        for r in rows:
            wr.writerow([f"{x:.8g}" if isinstance(x, (float, np.floating)) else x for x in r])
    return paths


def _grid(n, ncols=4, size=PANEL):
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def _err(a):
    a = np.asarray(a, dtype=float)
    return np.where(np.isfinite(a), a, 0.0)


def _families(results):
    fam = {}
    for r in results:
        fam.setdefault(r.family, []).append(r)
    return {f: sorted(rs, key=lambda r: r.phi) for f, rs in fam.items()}


# ----------------------------------------------------------------------------------------------

def plot_used_t(results, out_dir, stem="usedt", max_points=4000):
    """U_sed(t)/U0 against t/t_s, one panel per case, one line per group, SE band over runs.

    At most ``max_points`` frames per case are drawn (and written to the CSV): every k-th one;
    the full series is in the ``<case>_used_t.csv`` table of ``analyze``."""
    fig, axes = _grid(len(results))
    rows = []
    for ax, r in zip(axes, results):
        k = max(1, -(-r.t.size // max_points))          # every k-th frame is drawn
        t = r.t[::k]
        for g, name in enumerate(r.groups):
            y, se = r.used_t[::k, g], r.used_t_se[::k, g]
            e = _err(se)
            line, = ax.plot(t, y, lw=1.0, label=r.group_label(g))
            ax.fill_between(t, y - e, y + e, color=line.get_color(), alpha=0.25, lw=0)
            ax.axhline(r.stats["U_sed"][g], color=line.get_color(), ls=":", lw=0.8)
            rows.extend((r.case, name, ti, v, s) for ti, v, s in zip(t, y, se))
        ax.axvline(r.t0, color="k", ls="--", lw=0.8, label=f"transient end ({r.t0_source})")
        ax.set_xlabel(r"$t / t_s$")
        ax.set_ylabel(Y_USED)
        ax.set_title(f"{r.family}, $\\phi$ = {r.phi:.3g} ({r.n_runs} runs)")
        _legend(ax)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["case", "group", "t/t_s", "U_sed/U0", "stderr"], rows)


def _used_phi_axes(ax, sw, rows):
    """U_sed/U0 vs phi per family with its Richardson-Zaki fit, Batchelor and Hayakawa-Ichiki."""
    pmax = max(d["phi"].max() for d in sw.values())
    p = np.linspace(0.0, max(pmax * 1.1, 0.05), 200)
    for fam, d in sw.items():
        eb = ax.errorbar(d["phi"], d["U_sed"], yerr=_err(d["U_sed_se"]), fmt="o-", ms=4, capsize=2,
                         label=f"{fam}")
        n, ne = d["n_RZ"], d["n_RZ_se"]
        ax.plot(p, obs.richardson_zaki(p, n), ls="--", color=eb[0].get_color(), lw=1,
                label=f"Richardson-Zaki, n = {n:.2f} $\\pm$ {ne:.2f}")
        for i in range(d["phi"].size):
            rows.append((fam, d["phi"][i], d["U_sed"][i], d["U_sed_se"][i], n, ne,
                         float(obs.richardson_zaki(d["phi"][i], n)), float(obs.batchelor(d["phi"][i])),
                         float(obs.hayakawa_ichiki(d["phi"][i]))))
    pb = p[obs.batchelor(p) > 0]
    ax.plot(pb, obs.batchelor(pb), "k:", lw=1, label=r"Batchelor $1 - 6.55\phi$")
    ax.plot(p, obs.hayakawa_ichiki(p), "k-.", lw=1, label="Hayakawa-Ichiki")
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(Y_USED)
    ax.set_ylim(bottom=0)
    _legend(ax)


def plot_used_phi(results, out_dir, stem="usedphi", group="all"):
    """U_sed/U0 vs phi per family with the Batchelor, Richardson-Zaki and Hayakawa-Ichiki curves."""
    sw = sweep_table(results, group)
    if not sw:
        raise NotApplicable("no periodic runs for a phi sweep")
    fig, ax = plt.subplots(figsize=(5.0, 4.0))
    rows = []
    _used_phi_axes(ax, sw, rows)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["family", "phi", "U_sed/U0", "stderr", "n_RZ", "n_RZ_stderr",
                                     "richardson_zaki", "batchelor", "hayakawa_ichiki"], rows)


def _sigma_axes(axes, sw, rows, label_suffix="", guide=True, fmt="o-"):
    for fam, d in sw.items():
        lab = f"{fam}{label_suffix}"
        for ax, k in zip(axes, ("sigma_par", "sigma_perp", "Gamma")):
            eb = ax.errorbar(d["phi"], d[k], yerr=_err(d[k + "_se"]), fmt=fmt, ms=4, capsize=2, label=lab)
            if k != "Gamma" and guide:
                c = obs.sqrt_phi_guide(d["phi"], d[k])
                pp = np.linspace(0, min(d["phi"].max(), max(0.1, 3 * d["phi"].min())), 100)
                ax.plot(pp, c * np.sqrt(pp), ls=":", color=eb[0].get_color(), lw=1,
                        label=f"{c:.2f} $\\phi^{{1/2}}$")
        for i in range(d["phi"].size):
            rows.append((lab, d["phi"][i], d["sigma_par"][i], d["sigma_par_se"][i], d["sigma_perp"][i],
                         d["sigma_perp_se"][i], d["Gamma"][i], d["Gamma_se"][i]))
    for ax, y in zip(axes, (r"$\sigma_\parallel = \Delta U_z / U_\mathrm{sed}$",
                            r"$\sigma_\perp = \Delta U_{xy} / U_\mathrm{sed}$",
                            r"$\Gamma = \sigma_\parallel / \sigma_\perp$")):
        ax.set_xlabel(X_PHI)
        ax.set_ylabel(y)
        _legend(ax)


SIGMA_HEADER = ["series", "phi", "sigma_par", "sigma_par_stderr", "sigma_perp", "sigma_perp_stderr",
                "Gamma", "Gamma_stderr"]


def plot_sigma(results, out_dir, stem="sigma", group="all"):
    """sigma_par and sigma_perp (with C phi^(1/2) guides) and Gamma against phi."""
    sw = sweep_table(results, group)
    if not sw:
        raise NotApplicable("no periodic runs for a phi sweep")
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    rows = []
    _sigma_axes(axes, sw, rows)
    fig.tight_layout()
    return save(fig, out_dir, stem, SIGMA_HEADER, rows)


def _pdf_panel(ax, rs, g_of, rows, fam, label=lambda r: f"$\\phi$ = {r.phi:.3g}"):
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
    _legend(ax)


def _nuz_panel(ax, sw, rows, suffix="", fmt="o-"):
    for fam, d in sw.items():
        ax.errorbar(d["phi"], d["N_Uz"], yerr=_err(d["N_Uz_se"]), fmt=fmt, ms=4, capsize=2,
                    label=f"{fam}{suffix}")
        rows.extend(("N_Uz", f"{fam}{suffix}", p, p, v, s) for p, v, s in zip(d["phi"], d["N_Uz"], d["N_Uz_se"]))
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(r"$N_{U_z}$ (% moving against gravity)")
    _legend(ax)


PDF_HEADER = ["quantity", "series", "phi", "x (-u_z/U_sed for pdf, phi for N_Uz)", "value", "stderr"]


def plot_pdf(results, out_dir, stem="pdf", group="all"):
    """PDF of U_z/U_sed (one panel per family, one curve per phi) and N_Uz against phi."""
    fams = _families([r for r in results if group in r.groups and r.L > 0])
    if not fams:
        raise NotApplicable("the PDF figure shows periodic runs only (none given)")
    fig, axes = _grid(len(fams) + 1, ncols=len(fams) + 1, size=(4.0, 3.4))
    rows = []
    for ax, (fam, rs) in zip(axes, fams.items()):
        _pdf_panel(ax, rs, lambda r: r.groups.index(group), rows, fam)
    _nuz_panel(axes[-1], sweep_table(results, group), rows)
    fig.tight_layout()
    return save(fig, out_dir, stem, PDF_HEADER, rows)


def _rdf_axes(ax, rs, rows, fam, label=lambda r: f"$\\phi$ = {r.phi:.3g}"):
    for r in rs:
        e = r.rdf["r_edges"]
        x = 0.5 * (e[1:] + e[:-1])
        ax.plot(x, r.rdf["g"][0], lw=1, label=label(r))
        rows.extend((fam, r.phi, xi, gi, si) for xi, gi, si in zip(x, r.rdf["g"][0], r.rdf["g_se"][0]))
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel(r"$r / R$")
    ax.set_ylabel(Y_GR)
    _legend(ax)


def plot_rdf(results, out_dir, stem="rdf"):
    """g(r) of all bodies, one panel per family, one curve per phi."""
    fams = _families([r for r in results if r.rdf is not None])
    if not fams:
        raise NotApplicable("g(r) needs runs in a periodic box (none given, or pair statistics off)")
    fig, axes = _grid(len(fams), ncols=len(fams), size=(4.4, 3.4))
    rows = []
    for ax, (fam, rs) in zip(axes, fams.items()):
        _rdf_axes(ax, rs, rows, fam)
        ax.set_title(fam)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["family", "phi", "r/R", "g", "stderr"], rows)


def plot_gzr(results, out_dir, stem="gzr"):
    """g(z, r) heat maps: rows are families, columns volume fractions."""
    fams = _families([r for r in results if r.rdf is not None])
    if not fams:
        raise NotApplicable("g(z, r) needs runs in a periodic box (none given, or pair statistics off)")
    ncols = max(len(rs) for rs in fams.values())
    fig, axes = plt.subplots(len(fams), ncols, figsize=(3.2 * ncols, 3.0 * len(fams)), squeeze=False)
    rows = []
    for i, (fam, rs) in enumerate(fams.items()):
        for j in range(ncols):
            ax = axes[i, j]
            if j >= len(rs):
                ax.set_visible(False)
                continue
            r = rs[j]
            re_, ze = r.rdf["gzr_r_edges"], r.rdf["gzr_z_edges"]
            vmax = max(2.0, float(np.nanpercentile(r.rdf["gzr"], 99.5)))
            ax.grid(False)
            im = ax.pcolormesh(re_, ze, r.rdf["gzr"], cmap="viridis", shading="flat", vmin=0.0, vmax=vmax,
                               rasterized=True)
            fig.colorbar(im, ax=ax, label=r"$g(z, r)$")
            ax.set_aspect("equal")
            ax.set_xlabel(r"$r / R$ (horizontal)")
            ax.set_ylabel(r"$z / R$ (vertical)")
            ax.set_title(f"{fam}, $\\phi$ = {r.phi:.3g}")
            rc, zc = 0.5 * (re_[1:] + re_[:-1]), 0.5 * (ze[1:] + ze[:-1])
            for a, z in enumerate(zc):
                rows.extend((fam, r.phi, z, x, r.rdf["gzr"][a, b], r.rdf["gzr_se"][a, b])
                            for b, x in enumerate(rc))
    fig.tight_layout()
    return save(fig, out_dir, stem, ["family", "phi", "z/R", "r/R", "g", "stderr"], rows)


def plot_bidisperse(results, out_dir, stem="bidisperse"):
    """Mixtures: per-species U_sed vs phi and the ratio, sigma/Gamma, PDF and N_Uz."""
    mix = [r for r in results if len(r.groups) > 2 and r.L > 0]
    if not mix:
        raise NotApplicable("no mixture (run with more than one species) among the runs")
    species = []
    for r in mix:
        species.extend(g for g in r.groups[1:] if g not in species)
    # monodisperse sweeps of the mixture's species, for comparison (paper: insets)
    mono = [r for r in results if len(r.groups) == 1 and r.L > 0 and r.species
            and r.species[0] in species]
    sw_mono = sweep_table(mono, "all")
    paths = []
    # (a) U_sed per species vs phi, (b) the ratio of the first two species,
    # (c) U_sed of the mixture minus that of the monodisperse first species at equal phi
    fig, (ax, axr, axd) = plt.subplots(1, 3, figsize=(13, 3.6))
    rows = []
    for g in ("all",) + tuple(species):
        for fam, d in sweep_table(mix, g).items():
            lab = "whole suspension" if g == "all" else g
            ax.errorbar(d["phi"], d["U_sed"], yerr=_err(d["U_sed_se"]), fmt="o-", ms=4, capsize=2,
                        label=f"{lab} ({fam})")
            rows.extend(("U_sed/U0", f"{lab} ({fam})", p, v, s) for p, v, s in zip(d["phi"], d["U_sed"], d["U_sed_se"]))
    ax.set_xlabel(X_PHI)
    ax.set_ylabel(Y_USED)
    _legend(ax)
    for fam, rs in _families([r for r in mix if r.ratio is not None]).items():
        (a, b) = rs[0].ratio[0]
        ph = [r.phi for r in rs]
        ax_y = [r.ratio[1] for r in rs]
        ax_e = [r.ratio[2] for r in rs]
        axr.errorbar(ph, ax_y, yerr=_err(ax_e), fmt="s-", ms=4, capsize=2, label=fam)
        rows.extend((f"U_{a}/U_{b}", fam, p, v, s) for p, v, s in zip(ph, ax_y, ax_e))
        axr.set_ylabel(f"$U_\\mathrm{{sed}}^\\mathrm{{{a}}} / U_\\mathrm{{sed}}^\\mathrm{{{b}}}$")
    axr.axhline(1.0, color="k", lw=0.6, ls=":")
    axr.set_xlabel(X_PHI)
    _legend(axr)
    for fam, d in sweep_table(mix, "all").items():
        first = fam.split("+")[0].split(":")[0]
        for mf, dm in sw_mono.items():
            if mf.split(":")[0] != first:
                continue
            ph, dv, de = [], [], []
            for i, p in enumerate(d["phi"]):
                j = np.flatnonzero(np.isclose(dm["phi"], p, rtol=0, atol=1e-4))
                if j.size:
                    ph.append(p)
                    dv.append(d["U_sed"][i] - dm["U_sed"][j[0]])
                    de.append(float(np.hypot(d["U_sed_se"][i], dm["U_sed_se"][j[0]])))
            if ph:
                axd.errorbar(ph, dv, yerr=_err(de), fmt="d-", ms=4, capsize=2, label=f"{fam} - {mf}")
                rows.extend(("U_mix - U_mono", f"{fam} - {mf}", p, v, e) for p, v, e in zip(ph, dv, de))
    axd.axhline(0.0, color="k", lw=0.6, ls=":")
    axd.set_xlabel(X_PHI)
    axd.set_ylabel(r"$(U_\mathrm{sed}^\mathrm{mixture} - U_\mathrm{sed}^\mathrm{mono}) / U_0$")
    if axd.has_data():
        _legend(axd)
    else:
        axd.text(0.5, 0.5, "no monodisperse run\nof the first species\nat the same $\\phi$",
                 ha="center", va="center", transform=axd.transAxes, fontsize=8)
    fig.tight_layout()
    paths += save(fig, out_dir, f"{stem}_used", ["quantity", "series", "phi", "value", "stderr"], rows)

    # sigma_par, sigma_perp, Gamma per species
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    rows = []
    for g in ("all",) + tuple(species):
        _sigma_axes(axes, sweep_table(mix, g), rows, label_suffix=f" [{g}]")
    _sigma_axes(axes, sw_mono, rows, label_suffix=" [monodisperse]", guide=False, fmt="x--")
    fig.tight_layout()
    paths += save(fig, out_dir, f"{stem}_sigma", SIGMA_HEADER, rows)

    # PDF per species (curves per phi) and N_Uz per species
    fig, axes = _grid(len(species) + 1, ncols=len(species) + 1, size=(4.0, 3.4))
    rows = []
    for ax, g in zip(axes, species):
        rs = sorted([r for r in mix if g in r.groups], key=lambda r: r.phi)
        _pdf_panel(ax, rs, lambda r, g=g: r.groups.index(g), rows, g)
    for g in ("all",) + tuple(species):
        _nuz_panel(axes[-1], sweep_table(mix, g), rows, suffix=f" [{g}]")
    _nuz_panel(axes[-1], sw_mono, rows, suffix=" [monodisperse]", fmt="x--")
    fig.tight_layout()
    paths += save(fig, out_dir, f"{stem}_pdf", PDF_HEADER, rows)

    # g(r) of all bodies and of the pairs within each species
    mr = sorted([r for r in mix if r.rdf is not None], key=lambda r: (r.family, r.phi))
    if mr:
        fig, axes = _grid(len(mr), ncols=min(4, len(mr)), size=(4.0, 3.2))
        rows = []
        for ax, r in zip(axes, mr):
            e = r.rdf["r_edges"]
            x = 0.5 * (e[1:] + e[:-1])
            for g, name in enumerate(r.groups):
                ax.plot(x, r.rdf["g"][g], lw=1, label=r.group_label(g) if g else "all pairs")
                rows.extend((r.family, r.phi, name, xi, gi, si)
                            for xi, gi, si in zip(x, r.rdf["g"][g], r.rdf["g_se"][g]))
            ax.axhline(1.0, color="k", lw=0.6, ls=":")
            ax.set_xlabel(r"$r / R$")
            ax.set_ylabel(Y_GR)
            ax.set_title(f"{r.family}, $\\phi$ = {r.phi:.3g}")
            _legend(ax)
        fig.tight_layout()
        paths += save(fig, out_dir, f"{stem}_rdf", ["family", "phi", "pairs within", "r/R", "g", "stderr"], rows)
    return paths


def plot_pairs(results, out_dir, stem="pairs"):
    """Two bodies settling in unbounded fluid: U/U0 against the centre distance r/R, vertical
    and horizontal lines of centres, with the far-field series of Batchelor (1972) and the exact
    rigid-sphere values of docs/validation.md#two-spheres."""
    pts = [p for r in results for p in r.pairs]
    if not pts:
        raise NotApplicable("no two-body run in free space (L = 0) among the runs")
    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    rows = []
    rr = np.linspace(2.0, max(10.0, max(p["r"] for p in pts)), 200)
    for label, sel, far, mk in (
            ("vertical", lambda c: c > 0.99, 1 + 1.5 / rr - 1 / rr ** 3, "o"),
            ("horizontal", lambda c: c < 0.01, 1 + 0.75 / rr + 0.5 / rr ** 3, "s"),
            ("oblique", lambda c: 0.01 <= c <= 0.99, None, "^")):
        ps = sorted([p for p in pts if sel(p["cos"])], key=lambda p: p["r"])
        if ps:
            eb = ax.errorbar([p["r"] for p in ps], [p["U"] for p in ps], yerr=_err([p["U_se"] for p in ps]),
                             fmt=mk, ms=5, capsize=2, label=f"{label} (pyrmb)")
            rows.extend((label, p["r"], p["cos"], p["U"], p["U_se"], p["run"]) for p in ps)
            color = eb[0].get_color()
        else:
            color = None
        if far is not None:
            ax.plot(rr, far, ls="--", lw=1, color=color, label=f"{label}, far field O(r$^{{-3}}$)")
            exact = TWO_SPHERES_EXACT[label]
            ax.plot(list(exact), list(exact.values()), "k" + mk, mfc="none", ms=6,
                    label=f"{label}, exact rigid spheres")
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xlabel(r"$r / R$")
    ax.set_ylabel(r"$U_\mathrm{sed} / U_0$")
    _legend(ax)
    fig.tight_layout()
    return save(fig, out_dir, stem, ["orientation", "r/R", "|cos(angle to vertical)|", "U_sed/U0",
                                     "stderr", "run"], rows)


def plot_domain_size(results, out_dir, stem="domainsize"):
    """U_sed/U0 against the number of bodies M at fixed phi (box side L grows with M), with the
    linear extrapolation in M^(-1/3) to the infinite system."""
    keys = {}
    for r in results:
        if r.L > 0:
            keys.setdefault((r.species, round(r.phi, 6)), []).append(r)
    keys = {k: sorted(v, key=lambda r: r.n_bodies) for k, v in keys.items()
            if len({r.n_bodies for r in v}) >= 2}
    if not keys:
        raise NotApplicable("no volume fraction with runs of at least two body numbers M")
    fig, axes = _grid(len(keys), ncols=min(3, len(keys)), size=(4.2, 3.4))
    rows = []
    for ax, ((species, phi), rs) in zip(axes, keys.items()):
        M = np.array([r.n_bodies for r in rs], dtype=float)
        U = np.array([r.stats["U_sed"][0] for r in rs])
        E = np.array([r.stats_se["U_sed"][0] for r in rs])
        ax.errorbar(M, U, yerr=_err(E), fmt="o-", ms=4, capsize=2, label="pyrmb")
        x = M ** (-1.0 / 3.0)
        slope, icpt = np.polyfit(x, U, 1)
        mm = np.geomspace(M.min(), M.max(), 50)
        ax.plot(mm, icpt + slope * mm ** (-1 / 3), "k--", lw=1,
                label=f"$U_\\infty$ + c $M^{{-1/3}}$, $U_\\infty$ = {icpt:.3f}")
        ax.set_xscale("log")
        ax.set_xlabel("number of bodies $M$")
        ax.set_ylabel(Y_USED)
        ax.set_title(f"{'+'.join(species)}, $\\phi$ = {phi:.3g}")
        _legend(ax)
        rows.extend(("+".join(species), phi, int(m), u, e, icpt) for m, u, e in zip(M, U, E))
    fig.tight_layout()
    return save(fig, out_dir, stem, ["species", "phi", "M", "U_sed/U0", "stderr",
                                     "U_inf (fit in M^-1/3)"], rows)


def _case_label(r):
    return f"{r.family}, $\\phi$ = {r.phi:.3g}"


def plot_overview(results, out_dir, stem="overview"):
    """One page of a run or campaign in the layout of the paper's figures 4-8, panels (a)-(h):
    U_sed(t)/U0, U_sed/U0 vs phi (with Richardson-Zaki, Batchelor, Hayakawa-Ichiki), the PDF of
    U_z/U_sed, g(r), sigma_par, sigma_perp, Gamma and N_Uz vs phi.  A panel without data for
    these runs (free space: no phi sweep, no g(r)) says so.  The CSV is the per-case table."""
    if not results:
        raise NotApplicable("no runs")
    fig, axes = plt.subplots(2, 4, figsize=(4 * PANEL[0], 2 * PANEL[1] + 0.5))
    ax = axes.ravel()
    for r in results:                                           # (a) U_sed(t), whole suspension
        line, = ax[0].plot(r.t, r.used_t[:, 0], lw=1.0, label=_case_label(r))
        ax[0].axhline(r.stats["U_sed"][0], color=line.get_color(), ls=":", lw=0.8)
    ax[0].set_xlabel(r"$t / t_s$")
    ax[0].set_ylabel(Y_USED)
    _legend(ax[0])
    sw = sweep_table(results, "all")
    periodic = [r for r in results if r.L > 0 and "all" in r.groups]
    rdf = [r for r in results if r.rdf is not None]
    scratch = []
    if sw:
        _used_phi_axes(ax[1], sw, scratch)                      # (b)
        _sigma_axes(ax[4:7], sw, scratch)                       # (e), (f), (g)
        _nuz_panel(ax[7], sw, scratch)                          # (h)
    for fam, rs in _families(periodic).items():                 # (c)
        _pdf_panel(ax[2], rs, lambda r: 0, scratch, fam, label=_case_label)
    ax[2].set_title("")
    for fam, rs in _families(rdf).items():                      # (d)
        _rdf_axes(ax[3], rs, scratch, fam, label=_case_label)
    for a, what, ok in ((ax[1], "a phi sweep", sw), (ax[2], "the PDF", periodic),
                        (ax[3], "g(r)", rdf), (ax[4], "a phi sweep", sw), (ax[5], "a phi sweep", sw),
                        (ax[6], "a phi sweep", sw), (ax[7], "a phi sweep", sw)):
        if not ok:
            a.set_axis_off()
            a.text(0.5, 0.5, f"{what} needs runs\nin a periodic box", ha="center", va="center",
                   transform=a.transAxes)
    titles = ("settling velocity", "hindered settling", "vertical velocity PDF", "microstructure",
              "fluctuations along gravity", "fluctuations across gravity", "anisotropy",
              "bodies moving up")
    for a, tag, title in zip(ax, "abcdefgh", titles):
        panel_label(a, tag, title)
    fig.tight_layout()
    names = obs.STAT_NAMES
    rows = [(r.case, r.family, r.phi, r.n_runs, *[x for k in names for x in (r.stats[k][0], r.stats_se[k][0])])
            for r in results]
    return save(fig, out_dir, stem, ["case", "family", "phi", "n_runs"]
                + [x for k in names for x in (k, k + "_stderr")], rows)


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
