"""``python -m pyrmb analyze`` and ``python -m pyrmb plot`` (argparse; not PETSc commands).

    python -m pyrmb analyze RUN_DIR... [-o OUT] [--transient T] [--bins N] [--dr DR]
                                       [--rdf-frames F] [--no-pair]
    python -m pyrmb plot    RUN_DIR... [-o OUT] [--figure NAME|snapshot|all] [--frame K]
                                       (same analysis options)

RUN_DIR is a run folder (with trajectory.h5), a trajectory file, a folder of run folders, or a
campaign folder (with campaign.json, from ``python -m pyrmb campaign``).  Runs are grouped by
their ``case`` attribute (in a campaign: by campaign case and phi): runs of one case form an
ensemble (seeds), several cases form phi sweeps.  A campaign contributes its finished runs
(``--include-unfinished``: also the others that have a trajectory).  ``analyze`` prints a table
and writes CSV files into OUT (default ``analysis``, or ``DIR/analysis`` for one campaign
folder); ``plot`` draws the figures into OUT (default ``figures``, or ``DIR/figures``).
"""

from __future__ import annotations

import argparse
import csv
import logging
from pathlib import Path

import numpy as np

from pyrmb.errors import UserError
from pyrmb.log import configure

__all__ = ["main_analyze", "main_plot", "write_tables", "format_table"]

_log = logging.getLogger(__name__)


def _parser(prog, out_default):
    """The argparse parser shared by ``analyze`` and ``plot``."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument(
        "runs",
        nargs="+",
        metavar="RUN_DIR",
        help="run folders, trajectory files, folders of run folders, or campaign folders",
    )
    p.add_argument(
        "-o",
        "--output",
        default=None,
        metavar="OUT",
        help=f"output folder (default {out_default}, or DIR/{out_default} for one campaign folder DIR)",
    )
    p.set_defaults(out_default=out_default)
    p.add_argument(
        "--include-unfinished",
        action="store_true",
        help="campaign folders: also analyse runs that are not done but have a trajectory",
    )
    p.add_argument(
        "--transient",
        type=float,
        default=None,
        metavar="T",
        help="discard t < T (units of t_s = R/U0); default: detected (MSER)",
    )
    p.add_argument("--bins", type=int, default=80, metavar="N", help="bins of the PDF of U_z/U_sed")
    p.add_argument("--dr", type=float, default=0.05, metavar="DR", help="g(r) bin width in R")
    p.add_argument(
        "--rdf-frames",
        type=int,
        default=400,
        metavar="F",
        help="at most F evenly spaced frames per run for g(r), g(z,r)",
    )
    p.add_argument("--no-pair", action="store_true", help="skip g(r) and g(z,r)")
    return p


def _run_analysis(a):
    """Check the analysis options and analyse the runs; the campaign notes are logged."""
    from pyrmb.analysis.ensemble import analyze_folders

    if a.bins < 2:
        raise UserError(f"--bins {a.bins}: need at least 2")
    if not a.dr > 0:
        raise UserError(f"--dr {a.dr}: must be positive")
    if a.rdf_frames < 1:
        raise UserError(f"--rdf-frames {a.rdf_frames}: must be at least 1")
    if a.output is None:
        from pyrmb.analysis.ensemble import is_campaign

        one = len(a.runs) == 1 and is_campaign(a.runs[0])
        a.output = str(Path(a.runs[0]) / a.out_default) if one else a.out_default
    notes = []
    results = analyze_folders(
        a.runs,
        transient=a.transient,
        bins=a.bins,
        dr=a.dr,
        rdf_frames=a.rdf_frames,
        pair=not a.no_pair,
        include_unfinished=a.include_unfinished,
        notes=notes,
    )
    for n in notes:
        _log.info(n)
    return results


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
    results : list of pyrmb.analysis.ensemble.CaseResult

    Returns
    -------
    str
        The table, its legend and the Richardson-Zaki fits of sweeps over two or more phi.
    """
    from pyrmb.analysis.ensemble import richardson_zaki_rows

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


def _write_csv(path, header, rows):
    """Write a CSV file (floats with 8 significant digits); returns its path."""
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
    results : list of pyrmb.analysis.ensemble.CaseResult
    out_dir : str or os.PathLike
        Created if missing.

    Returns
    -------
    list of pathlib.Path
    """
    from pyrmb.analysis.ensemble import richardson_zaki_rows, sweep_table
    from pyrmb.analysis.observables import STAT_NAMES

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
    paths.append(_write_csv(out / "summary.csv", head, rows))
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
        _write_csv(
            out / "sweep.csv",
            ["family", "group", "phi", "n_runs"]
            + [x for k in STAT_NAMES for x in (k, k + "_stderr")]
            + ["n_RZ", "n_RZ_stderr"],
            rows,
        )
    )
    paths.append(
        _write_csv(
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
            _write_csv(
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
            _write_csv(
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
                _write_csv(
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
            paths.append(_write_csv(out / f"{r.tag}_gzr.csv", ["z/R", "r/R", "g", "stderr"], rows))
    return paths


def _fail(prog, e):
    """Log ``PROG: error: E`` on stderr; returns the exit status 2."""
    _log.error(f"{prog}: error: {e}")
    return 2


def main_analyze(argv=None) -> int:
    """``python -m pyrmb analyze``.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``analyze`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (0, or 2 on a user error).
    """
    prog = "python -m pyrmb analyze"
    configure("analyze", replace=False)  # main runs analyze and plot itself
    a = _parser(prog, "analysis").parse_args(argv)
    try:
        results = _run_analysis(a)
        paths = write_tables(results, a.output)
    except UserError as e:
        return _fail(prog, e)
    _log.info(format_table(results))
    _log.info(
        f"wrote {len(paths)} tables to {a.output}/ (summary.csv, sweep.csv, "
        "richardson_zaki.csv, per case _used_t, _pdf, _rdf, _gzr)"
    )
    return 0


def main_plot(argv=None) -> int:
    """``python -m pyrmb plot``.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``plot`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status (0, or 2 on a user error).
    """
    from pyrmb.analysis.plots import FIGURES, NotApplicable

    prog = "python -m pyrmb plot"
    configure("plot", replace=False)
    p = _parser(prog, "figures")
    p.add_argument(
        "--figure",
        action="append",
        default=None,
        metavar="NAME",
        help=f"figure to draw: {', '.join(FIGURES)}, snapshot or all (default all = all "
        "but snapshot; repeatable)",
    )
    p.add_argument(
        "--frame",
        type=int,
        action="append",
        default=None,
        metavar="K",
        help="frame drawn by --figure snapshot (negative: from the end; default -1; repeatable)",
    )
    a = p.parse_args(argv)
    names = a.figure or ["all"]
    if "all" in names:
        names = list(FIGURES) + [n for n in names if n == "snapshot"]
    bad = [n for n in names if n not in FIGURES and n != "snapshot"]
    if bad:
        return _fail(
            prog, f"unknown figure {', '.join(bad)}; choose from {', '.join(FIGURES)}, snapshot, all"
        )
    if a.frame is not None and "snapshot" not in names:
        return _fail(prog, f"--frame {a.frame[0]}: frames are chosen for --figure snapshot only")
    explicit = a.figure is not None and "all" not in a.figure
    try:
        results = _run_analysis(a) if set(names) != {"snapshot"} else []
        written = []
        for n in names:
            try:
                if n == "snapshot":
                    from pyrmb.analysis.snapshot import plot_snapshots

                    paths = plot_snapshots(a.runs, a.output, a.frame or [-1])
                else:
                    paths = FIGURES[n](results, a.output)
            except NotApplicable as e:
                if explicit:
                    raise
                _log.info(f"{n:<11} skipped: {e}")
                continue
            written += paths
            _log.info(f"{n:<11} " + ", ".join(str(x) for x in paths if x.suffix == ".png"))
    except UserError as e:
        return _fail(prog, e)
    _log.info(f"wrote {len(written)} files to {a.output}/ (PNG, PDF and CSV per figure)")
    return 0
