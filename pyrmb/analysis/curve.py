"""The paper's curves as one table: one row per (shape, phi), ``analyze --curve FILE``.

Every row is one analysed case (:class:`pyrmb.analysis.case_analysis.CaseResult`, as ``analyze``
prints it and writes it to summary.csv): the same seeds, transient, means and standard errors
over the seeds, nothing recomputed.  ``shape`` is the body model of a monodisperse case
(``sphere42``, ``cube125``), ``mixture`` for the whole suspension of a case with several
species and ``mixture:<species>`` for each of its species.  The columns are :data:`CURVE_COLUMNS`
(docs/campaigns.md#the-papers-curves-and-figures): times in t_s, U_sed in U0, N_Uz in per cent,
``gr_peak`` the r/R of the largest g(r) (bin centre; of the pairs within the species for a
species row; ``nan`` without pair statistics, as summary.csv writes a missing value).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from pyrmb.analysis.observables import rdf_peak
from pyrmb.analysis.tables import write_csv
from pyrmb.errors import UserError, check_output_folder

__all__ = ["CURVE_COLUMNS", "MIXTURE", "curve_shape", "curve_rows", "write_curve", "check_curve_path"]

#: The columns of the curve table, in order.
CURVE_COLUMNS = (
    "shape",
    "phi",
    "M",
    "seeds",
    "t_end",
    "transient",
    "U_sed_U0",
    "U_sed_err",
    "sigma_par",
    "sigma_par_err",
    "sigma_perp",
    "sigma_perp_err",
    "Gamma",
    "Gamma_err",
    "N_Uz",
    "N_Uz_err",
    "gr_peak",
)
#: The shape of a case with several species (its species rows are ``mixture:<species>``).
MIXTURE = "mixture"
#: The statistic of each pair of value and error columns (pyrmb.analysis.observables.STAT_NAMES).
_STAT_COLUMNS = (
    ("U_sed", "U_sed_U0", "U_sed_err"),
    ("sigma_par", "sigma_par", "sigma_par_err"),
    ("sigma_perp", "sigma_perp", "sigma_perp_err"),
    ("Gamma", "Gamma", "Gamma_err"),
    ("N_Uz", "N_Uz", "N_Uz_err"),
)


def curve_shape(r, g: int) -> str:
    """The ``shape`` of group g of a case.

    Parameters
    ----------
    r : pyrmb.analysis.case_analysis.CaseResult
    g : int
        Index into ``r.groups`` (0: the whole suspension).

    Returns
    -------
    str
        The species of a monodisperse case; ``mixture`` or ``mixture:<species>`` otherwise.
    """
    if len(r.groups) == 1:
        return r.species[0] if r.species else str(r.family)
    return MIXTURE if g == 0 else f"{MIXTURE}:{r.groups[g]}"


def _order(row) -> tuple:
    """Sort key: monodisperse shapes, then the mixture, then its species; each by phi."""
    s = row["shape"]
    kind = 0 if not s.startswith(MIXTURE) else (1 if s == MIXTURE else 2)
    return (kind, s, row["phi"])


def curve_rows(results) -> list[dict]:
    """The rows of the curve table.

    Parameters
    ----------
    results : list of pyrmb.analysis.case_analysis.CaseResult
        The analysed cases; free-space cases (L = 0) are not part of a curve over phi.

    Returns
    -------
    list of dict
        One per (shape, phi), keys :data:`CURVE_COLUMNS`, sorted by shape then phi.

    Raises
    ------
    UserError
        No periodic case, or two cases with the same (shape, phi) (say two campaign cases of
        one composition, or two body numbers M): a curve holds one case per point.
    """
    rows, seen = [], {}
    for r in results:
        if not r.L > 0:
            continue
        for g in range(len(r.groups)):
            shape = curve_shape(r, g)
            key = (shape, round(r.phi, 9))
            if key in seen:
                raise UserError(
                    f"--curve: two cases give the point ({shape}, phi {r.phi:g}): {seen[key]!r} and "
                    f"{r.case!r}; a curve holds one case per (shape, phi): analyse them apart"
                )
            seen[key] = r.case
            row = {
                "shape": shape,
                "phi": r.phi,
                "M": r.n_bodies,
                "seeds": r.n_runs,
                "t_end": r.t_end,
                "transient": r.t0,
            }
            for stat, col, err in _STAT_COLUMNS:
                row[col], row[err] = float(r.stats[stat][g]), float(r.stats_se[stat][g])
            row["gr_peak"] = rdf_peak(r.rdf["r_edges"], r.rdf["g"][g]) if r.rdf is not None else math.nan
            rows.append(row)
    if not rows:
        raise UserError("--curve: no case in a periodic box among the runs (a curve is over phi)")
    return sorted(rows, key=_order)


def check_curve_path(path) -> None:
    """Check, before any analysis, that the curve file `path` can be written.

    Parameters
    ----------
    path : str or os.PathLike

    Raises
    ------
    UserError
        ``--curve PATH: ...``: the path is a folder, or its folder cannot be made or written.
    """
    if os.path.isdir(path):
        raise UserError(f"--curve {path}: is a folder, not a file name")
    check_output_folder(os.path.dirname(os.path.abspath(path)), f"--curve {path}: its folder")


def write_curve(rows, path) -> Path:
    """Write the curve table (:func:`curve_rows`) as CSV, floats with 8 significant digits.

    Parameters
    ----------
    rows : list of dict
        From :func:`curve_rows`.
    path : str or os.PathLike
        The file; its folder is created if missing.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_csv(path, CURVE_COLUMNS, [[row[c] for c in CURVE_COLUMNS] for row in rows])
