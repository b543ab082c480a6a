"""One table of the reduced campaign: dynamic statistics beside the static value and the paper.

Usage::

    python studies/reduced/summarise.py OUT.csv SHAPE ANALYSIS_DIR STATIC_SUMMARY.csv

ANALYSIS_DIR is what ``python -m pyrmb analyze ... -o ANALYSIS_DIR`` wrote for the runs of one
shape (``summary.csv`` and the ``*_rdf.csv`` of each (case, phi)); STATIC_SUMMARY.csv is the
``sample`` summary of the same shape (``docs/reproduction/static_*_summary.csv``). SHAPE is
``sphere42`` or ``cube125`` and selects the paper's values (docs/validation.md#the-papers-results).
Writes one row per phi: the dynamic U_sed/U0, sigma_par, sigma_perp, Gamma, N_Uz (each with its
standard error), the transient removed, the g(r) peak, the static U_sed/U0 at M = 125, the
Richardson-Zaki value (1 - phi)^n of the paper's n and the paper's N_Uz where it gives one.
"""

import csv
import glob
import os
import sys

import numpy as np

#: The paper's Richardson-Zaki exponents n of U_sed/U0 = (1 - phi)^n (docs/validation.md).
PAPER_RZ_N = {"sphere42": 5.9, "cube125": 6.2}
#: The paper's N_Uz in per cent, (value, error) by phi (docs/validation.md#the-papers-results).
PAPER_N_UZ = {
    "sphere42": {0.1: (4.6, 0.1), 0.24: (2.86, 0.08), 0.5: (0.070, 0.003)},
    "cube125": {0.1: (5.3, 0.2), 0.24: (6.2, 0.2), 0.5: (1.3, 0.1)},
}
#: The paper's g(r) peak at phi = 0.36, r/R (docs/validation.md#the-papers-results).
PAPER_RDF_PEAK = {"sphere42": 2.2, "cube125": 2.33}
#: Body count of the campaign's runs and of the static row compared with them.
M_BODIES = 125


def rdf_peak(path):
    """Position r/R (bin centre) of the largest g(r) of an ``analyze`` _rdf.csv."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    r = np.array([float(x["r/R"]) for x in rows])
    g = np.array([float(x["g[all]"]) for x in rows])
    return float(r[np.argmax(g)])


def static_values(path):
    """{phi: (U/U0, error)} of the M = 125 rows of a ``sample`` summary."""
    with open(path) as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return {
        round(float(x["phi"]), 6): (float(x["U_over_U0"]), float(x["U_over_U0_err"]))
        for x in rows
        if int(x["M"]) == M_BODIES
    }


def main(out, shape, analysis, static_csv):
    """Write the table OUT (CSV) of one shape; see the module docstring."""
    static = static_values(static_csv)
    with open(os.path.join(analysis, "summary.csv")) as f:
        rows = list(csv.DictReader(f))
    table = []
    for x in sorted(rows, key=lambda x: float(x["phi"])):
        phi = round(float(x["phi"]), 6)
        stem = x["case"].split(": ")[-1].replace(":", "_").replace(" ", "_").replace("=", "_")
        rdf = glob.glob(os.path.join(analysis, f"*{stem}*_rdf.csv"))
        paper_nuz = PAPER_N_UZ[shape].get(phi, (float("nan"), float("nan")))
        table.append(
            dict(
                phi=phi,
                runs=x["n_runs"],
                t0_over_ts=x["t0/t_s"],
                t_end_over_ts=x["t_end/t_s"],
                U_sed=x["U_sed"],
                U_sed_err=x["U_sed_stderr"],
                static_U_sed=static.get(phi, (float("nan"),))[0],
                static_U_sed_err=static.get(phi, (float("nan"), float("nan")))[1],
                paper_RZ=(1.0 - phi) ** PAPER_RZ_N[shape],
                sigma_par=x["sigma_par"],
                sigma_par_err=x["sigma_par_stderr"],
                sigma_perp=x["sigma_perp"],
                sigma_perp_err=x["sigma_perp_stderr"],
                Gamma=x["Gamma"],
                Gamma_err=x["Gamma_stderr"],
                N_Uz=x["N_Uz"],
                N_Uz_err=x["N_Uz_stderr"],
                paper_N_Uz=paper_nuz[0],
                paper_N_Uz_err=paper_nuz[1],
                rdf_peak=rdf_peak(rdf[0]) if len(rdf) == 1 else float("nan"),
                paper_rdf_peak=PAPER_RDF_PEAK[shape] if phi == 0.36 else float("nan"),
            )
        )
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    for row in table:
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))


if __name__ == "__main__":
    if len(sys.argv) != 5 or sys.argv[2] not in PAPER_RZ_N:
        sys.exit(__doc__)
    main(*sys.argv[1:])
