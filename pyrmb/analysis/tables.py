"""The tables of ``python -m pyrmb analyze``: the printed per-case table and the CSV files.

:func:`format_table` is the table ``analyze`` prints (per case and group: U_sed/U0, sigma_par,
sigma_perp, Gamma, N_Uz, with standard errors, and the Richardson-Zaki fits);
:func:`write_tables` writes summary.csv, sweep.csv, richardson_zaki.csv and the per-case series
(docs/formats.md).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from pyrmb.analysis.case_analysis import richardson_zaki_rows, sweep_table
from pyrmb.analysis.observables import STAT_NAMES

__all__ = ["format_table", "write_tables", "write_csv"]


def _pm(v, e, digits=4):
    """``value±error`` with `digits` significant digits ('-' for a non-finite value)."""
    if not np.isfinite(v):
        return "-"
    if not np.isfinite(e):
        return f"{v:.{digits}g}"
    return f"{v:.{digits}g}±{e:.2g}"


def format_table(results) -> str:
    """The per-case, per-group table that ``analyze`` prints.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult

    Returns
    -------
    str
        The table, its legend and the Richardson-Zaki fits of sweeps over two or more phi.
    """
    head = (
        "case",
        "runs",
        "t0/t_s",
        "t_end/t_s",
        "group",
        "U_sed/U0",
        "sigma_par",
        "sigma_perp",
        "Gamma",
        "N_Uz %",
    )
    lines = []
    for r in results:
        for g, name in enumerate(r.groups):
            s, e = r.stats, r.stats_se
            lines.append(
                (
                    r.case if g == 0 else "",
                    str(r.n_runs) if g == 0 else "",
                    f"{r.t0:.4g} {r.t0_source[0]}" if g == 0 else "",
                    f"{r.t_end:.4g}" if g == 0 else "",
                    name,
                    _pm(s["U_sed"][g], e["U_sed"][g]),
                    _pm(s["sigma_par"][g], e["sigma_par"][g]),
                    _pm(s["sigma_perp"][g], e["sigma_perp"][g]),
                    _pm(s["Gamma"][g], e["Gamma"][g]),
                    _pm(s["N_Uz"][g], e["N_Uz"][g], 3),
                )
            )
        if r.ratio is not None:
            (a, b), m, se = r.ratio
            lines.append(("", "", "", "", f"U_{a}/U_{b}", _pm(m, se), "", "", "", ""))
    width = [max(len(h), *(len(l[i]) for l in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in width)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in width))]
    out += [fmt.format(*l) for l in lines]
    out.append(
        "(t0: d = detected by MSER, g = given with --transient; ± one standard error over "
        "runs, or over time batches for a single run)"
    )
    for fam, g, n, se, k, lo, hi in richardson_zaki_rows(results):
        if k >= 2:
            out.append(
                f"Richardson-Zaki fit {fam} [{g}]: n = {_pm(n, se)} over {k} volume "
                f"fractions {lo:.4g}-{hi:.4g}"
            )
    return "\n".join(out)


def write_csv(path, header, rows):
    """Write a CSV file, floats with 8 significant digits.

    Parameters
    ----------
    path : str or os.PathLike
        The file (its folder must exist).
    header : sequence of str
        The column names.
    rows : iterable of sequence
        The rows; floats (numpy's too) are written with 8 significant digits, others as str.

    Returns
    -------
    str or os.PathLike
        ``path``.
    """
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{x:.8g}" if isinstance(x, (float, np.floating)) else x for x in r])
    return path


def write_tables(results, out_dir) -> list[Path]:
    """Write the CSV tables of ``analyze``.

    summary.csv, sweep.csv, richardson_zaki.csv and per case ``<tag>_used_t.csv``, ``_pdf.csv``
    and, with pair statistics, ``_rdf.csv`` and ``_gzr.csv``.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult
    out_dir : str or os.PathLike
        Created if missing.

    Returns
    -------
    list of pathlib.Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    head = [
        "case",
        "family",
        "phi",
        "L",
        "n_runs",
        "n_bodies",
        "group",
        "t0/t_s",
        "t0_source",
        "t_end/t_s",
    ] + [x for k in STAT_NAMES for x in (k, k + "_stderr")]
    rows = []
    for r in results:
        for g, name in enumerate(r.groups):
            rows.append(
                [r.case, r.family, r.phi, r.L, r.n_runs, r.n_bodies, name, r.t0, r.t0_source, r.t_end]
                + [x for k in STAT_NAMES for x in (r.stats[k][g], r.stats_se[k][g])]
            )
        if r.ratio is not None:
            (a, b), m, se = r.ratio
            rows.append(
                [
                    r.case,
                    r.family,
                    r.phi,
                    r.L,
                    r.n_runs,
                    r.n_bodies,
                    f"U_{a}/U_{b}",
                    r.t0,
                    r.t0_source,
                    r.t_end,
                    m,
                    se,
                ]
                + [""] * (2 * len(STAT_NAMES) - 2)
            )
    paths.append(write_csv(out / "summary.csv", head, rows))
    rows = []
    for g in sorted({g for r in results for g in r.groups}):
        for fam, d in sweep_table(results, g).items():
            for i in range(d["phi"].size):
                rows.append(
                    [fam, g, d["phi"][i], int(d["n_runs"][i])]
                    + [x for k in STAT_NAMES for x in (d[k][i], d[k + "_se"][i])]
                    + [d["n_RZ"], d["n_RZ_se"]]
                )
    paths.append(
        write_csv(
            out / "sweep.csv",
            ["family", "group", "phi", "n_runs"]
            + [x for k in STAT_NAMES for x in (k, k + "_stderr")]
            + ["n_RZ", "n_RZ_stderr"],
            rows,
        )
    )
    paths.append(
        write_csv(
            out / "richardson_zaki.csv",
            ["family", "group", "n_RZ", "n_RZ_stderr", "n_phi", "phi_min", "phi_max"],
            richardson_zaki_rows(results),
        )
    )
    for r in results:
        rows = [
            [t] + [x for g in range(len(r.groups)) for x in (r.used_t[i, g], r.used_t_se[i, g])]
            for i, t in enumerate(r.t)
        ]
        paths.append(
            write_csv(
                out / f"{r.tag}_used_t.csv",
                ["t/t_s"] + [x for g in r.groups for x in (f"U_sed/U0[{g}]", f"stderr[{g}]")],
                rows,
            )
        )
        c = 0.5 * (r.pdf_edges[1:] + r.pdf_edges[:-1])
        rows = [
            [x] + [v for g in range(len(r.groups)) for v in (r.pdf[g, i], r.pdf_se[g, i])]
            for i, x in enumerate(c)
        ]
        paths.append(
            write_csv(
                out / f"{r.tag}_pdf.csv",
                ["U_z/U_sed"] + [x for g in r.groups for x in (f"pdf[{g}]", f"stderr[{g}]")],
                rows,
            )
        )
        if r.rdf is not None:
            e = r.rdf["r_edges"]
            rows = [
                [0.5 * (e[i] + e[i + 1])]
                + [v for g in range(len(r.groups)) for v in (r.rdf["g"][g, i], r.rdf["g_se"][g, i])]
                for i in range(e.size - 1)
            ]
            paths.append(
                write_csv(
                    out / f"{r.tag}_rdf.csv",
                    ["r/R"] + [x for g in r.groups for x in (f"g[{g}]", f"stderr[{g}]")],
                    rows,
                )
            )
            re_, ze = r.rdf["gzr_r_edges"], r.rdf["gzr_z_edges"]
            rows = [
                [
                    0.5 * (ze[a] + ze[a + 1]),
                    0.5 * (re_[b] + re_[b + 1]),
                    r.rdf["gzr"][a, b],
                    r.rdf["gzr_se"][a, b],
                ]
                for a in range(ze.size - 1)
                for b in range(re_.size - 1)
            ]
            paths.append(write_csv(out / f"{r.tag}_gzr.csv", ["z/R", "r/R", "g", "stderr"], rows))
    return paths
