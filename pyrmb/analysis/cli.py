"""``python -m pyrmb analyze`` and ``python -m pyrmb plot`` (argparse; not PETSc commands).

    python -m pyrmb analyze RUN_DIR... [-o OUT] [--transient T] [--bins N] [--dr DR]
                                       [--rdf-frames F] [--no-pair] [--curve FILE]
    python -m pyrmb plot    RUN_DIR... [-o OUT] [--figure NAME|snapshot|all] [--frame K] [--paper]
                                       (same analysis options)

RUN_DIR is a run folder (with trajectory.h5), a trajectory file, a folder of run folders, or a
campaign folder (with campaign.json, from ``python -m pyrmb campaign``).  Runs are grouped by
their ``case`` attribute (in a campaign: by campaign case and phi): runs of one case form an
ensemble (seeds), several cases form phi sweeps.  A campaign contributes its finished runs
(``--include-unfinished``: also the others that have a trajectory).  ``analyze`` prints a table
and writes CSV files into OUT (default ``analysis``, or ``DIR/analysis`` for one campaign
folder); ``plot`` draws the figures into OUT (default ``figures``, or ``DIR/figures``).  The
table and the CSV files are :mod:`pyrmb.analysis.tables` (re-exported here).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from pyrmb.analysis.tables import format_table, write_tables
from pyrmb.errors import UserError, check_output_folder, writing
from pyrmb.log import configure

__all__ = ["main_analyze", "main_plot", "write_tables", "format_table"]

_log = logging.getLogger(__name__)


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are UserErrors: one line ``pyrmb COMMAND: error: ...``, exit 2."""

    def error(self, message):
        raise UserError(f"{message} (see {self.prog} -h)")


def _parser(command, out_default):
    """The argparse parser shared by ``analyze`` and ``plot``."""
    p = _Parser(prog=f"python -m pyrmb {command}", description=__doc__.split("\n\n")[0])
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


def _check_options(a):
    """Check the analysis options and the output folder (a.output, defaulted here), before any work."""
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
    check_output_folder(a.output, "-o")


def _run_analysis(a):
    """Analyse the runs (options checked by :func:`_check_options`); the campaign notes are logged."""
    from pyrmb.analysis.case_analysis import analyze_folders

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


def _fail(command, e):
    """Log ``pyrmb COMMAND: error: E`` on stderr; returns the exit status 2."""
    _log.error(f"pyrmb {command}: error: {e}")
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
    configure("analyze", replace=False)  # main runs analyze and plot itself
    p = _parser("analyze", "analysis")
    p.add_argument(
        "--curve",
        default=None,
        metavar="FILE",
        help="also write the paper's curves, one row per (shape, phi), to FILE (CSV; pyrmb.analysis.curve)",
    )
    try:
        a = p.parse_args(argv)
        _check_options(a)
        if a.curve is not None:
            from pyrmb.analysis.curve import check_curve_path, curve_rows, write_curve

            check_curve_path(a.curve)
        results = _run_analysis(a)
        curve = curve_rows(results) if a.curve is not None else None
        with writing(a.output):
            paths = write_tables(results, a.output)
        if curve is not None:
            with writing(a.curve):
                write_curve(curve, a.curve)
    except UserError as e:
        return _fail("analyze", e)
    _log.info(format_table(results))
    _log.info(
        f"wrote {len(paths)} tables to {a.output}/ (summary.csv, sweep.csv, "
        "richardson_zaki.csv, per case _used_t, _pdf, _rdf, _gzr)"
    )
    if curve is not None:
        _log.info(f"wrote the curve table {a.curve}: {len(curve)} rows (shape, phi)")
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

    configure("plot", replace=False)
    p = _parser("plot", "figures")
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
    p.add_argument(
        "--paper",
        action="store_true",
        help="draw the paper's figures (files figNN_*; --figure then picks among them: "
        "pyrmb.analysis.paper_figures)",
    )
    try:
        a = p.parse_args(argv)
    except UserError as e:
        return _fail("plot", e)
    if a.paper:
        from pyrmb.analysis.paper_figures import PAPER_FIGURES as FIGURES
    names = a.figure or ["all"]
    if "all" in names:
        names = list(FIGURES) + [n for n in names if n == "snapshot"]
    bad = [n for n in names if n not in FIGURES and n != "snapshot"]
    if bad:
        return _fail(
            "plot", f"unknown figure {', '.join(bad)}; choose from {', '.join(FIGURES)}, snapshot, all"
        )
    if a.frame is not None and "snapshot" not in names:
        return _fail("plot", f"--frame {a.frame[0]}: frames are chosen for --figure snapshot only")
    explicit = a.figure is not None and "all" not in a.figure
    try:
        _check_options(a)
        results = _run_analysis(a) if set(names) != {"snapshot"} else []
        written = []
        for n in names:
            try:
                if n == "snapshot":
                    from pyrmb.analysis.snapshot import plot_snapshots

                    paths = plot_snapshots(a.runs, a.output, a.frame or [-1])
                else:
                    with writing(a.output):
                        paths = FIGURES[n](results, a.output)
            except NotApplicable as e:
                if explicit:
                    raise
                _log.info(f"{n:<11} skipped: {e}")
                continue
            written += paths
            _log.info(f"{n:<11} " + ", ".join(str(x) for x in paths if x.suffix == ".png"))
    except UserError as e:
        return _fail("plot", e)
    _log.info(f"wrote {len(written)} files to {a.output}/ (PNG, PDF and CSV per figure)")
    return 0
