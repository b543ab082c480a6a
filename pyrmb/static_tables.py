"""The files of ``sample``: the per-seed, summary and extrapolation tables (CSV).

The per-seed file is appended one row per finished configuration (and read back, so a
re-invocation skips its rows); the summary and the extrapolation are rewritten whole.  Every file
starts with a ``# header`` line, then the column names (README.md, "`sample`: static ensembles").
"""

import os

import numpy as np

__all__ = [
    "SAMPLE_FIELDS",
    "SUMMARY_FIELDS",
    "EXTRAPOLATION_FIELDS",
    "write_table",
    "read_samples",
    "append_sample",
]

#: Columns of the per-seed file (one row per finished configuration).
SAMPLE_FIELDS = (
    "phi",
    "M",
    "seed",
    "L",
    "U0",
    "U_St",
    "U_sed",
    "U_over_U0",
    "U_over_USt",
    "iterations",
    "residual",
    "seconds",
)
#: Columns of the per-(phi, M) summary.
SUMMARY_FIELDS = (
    "phi",
    "M",
    "seeds",
    "U_over_U0",
    "U_over_U0_err",
    "U_over_USt",
    "U_over_USt_err",
    "U0_over_USt",
    "batchelor",
    "hayakawa_ichiki",
    "richardson_zaki",
    "batchelor_box",
    "hayakawa_ichiki_box",
    "finite_box_shift",
)
#: Columns of the per-phi extrapolation to M -> infinity.
EXTRAPOLATION_FIELDS = (
    "phi",
    "M_values",
    "U_over_U0_inf",
    "U_over_U0_inf_err",
    "U_over_USt_inf",
    "U_over_USt_inf_err",
    "slope_USt",
    "slope_USt_err",
    "slope_theory",
    "batchelor",
    "hayakawa_ichiki",
    "richardson_zaki",
)


# ------------------------------------------------------------------------------ files
def _fmt(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}"
    return str(v)


def write_table(path, fields, rows, header=""):
    """CSV with a '# header' line, the field names, then one line per row (dicts)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        if header:
            fh.write(f"# {header}\n")
        fh.write(",".join(fields) + "\n")
        for r in rows:
            fh.write(",".join(_fmt(r[k]) for k in fields) + "\n")
    os.replace(tmp, path)


def read_samples(path):
    """(header, rows) of a per-seed file written by append_sample; (None, []) if absent.

    A last line cut short by an interruption is dropped (it is recomputed).
    """
    if not os.path.exists(path):
        return None, []
    with open(path) as fh:
        lines = fh.read().split("\n")
    header = lines[0][2:] if lines and lines[0].startswith("# ") else None
    body = [ln for ln in lines[1:] if ln and not ln.startswith("#")]
    if not body or body[0].split(",") != list(SAMPLE_FIELDS):
        raise ValueError(f"{path}: not a pyrmb sample file (expected the columns {','.join(SAMPLE_FIELDS)})")
    rows = []
    for ln in body[1:]:
        parts = ln.split(",")
        if len(parts) != len(SAMPLE_FIELDS):
            continue
        r = dict(zip(SAMPLE_FIELDS, parts))
        rows.append({k: (int(v) if k in ("M", "seed", "iterations") else float(v)) for k, v in r.items()})
    return header, rows


def append_sample(path, row, header):
    """Append one per-seed row (creating the file with its header and columns)."""
    new = not os.path.exists(path)
    with open(path, "a") as fh:
        if new:
            fh.write(f"# {header}\n" + ",".join(SAMPLE_FIELDS) + "\n")
        fh.write(",".join(_fmt(row[k]) for k in SAMPLE_FIELDS) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
