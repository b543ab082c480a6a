"""The files of ``sample``: the per-seed, summary and extrapolation tables (CSV).

The per-seed file is appended one row per finished configuration (and read back, so a
re-invocation skips its rows); the summary and the extrapolation are rewritten whole.  Every file
starts with a ``# header`` line, then the column names (docs/usage.md, "`sample`: static
ensembles"); the per-seed file has a second line ``# case: {...}``, the JSON record of every
option that defines its rows (``sample`` refuses to add rows of other options).  Before rows are
appended the file is checked: a last line cut by an interruption is set aside in
``samples.csv.partial<k>`` (:func:`repair_samples`), and :func:`append_sample` never writes onto
a line without its line end.
"""

from dataclasses import dataclass
import json
import os

import numpy as np

from .value_lists import parse_integer, parse_real

__all__ = [
    "SAMPLE_FIELDS",
    "SUMMARY_FIELDS",
    "EXTRAPOLATION_FIELDS",
    "write_table",
    "CASE_PREFIX",
    "SampleFile",
    "read_sample_file",
    "read_samples",
    "repair_samples",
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
#: Columns of SAMPLE_FIELDS that hold integers.
INTEGER_FIELDS = ("M", "seed", "iterations")
#: Start of the per-seed file's second line: the JSON record of every option that defines its rows.
CASE_PREFIX = "# case: "
#: Suffix of the file that keeps a cut last line (``samples.csv.partial1``), as the runs' files.
PARTIAL = ".partial"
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


@dataclass
class SampleFile:
    """What a per-seed file holds, read without changing it (:func:`read_sample_file`).

    Attributes
    ----------
    header : str or None
        The first line without its ``# `` (None for a file without one).
    case : dict or None
        The options that define the rows (the ``# case:`` line, JSON); None when the file has no
        such line (an empty file, or one written before pyrmb recorded it).
    rows : list of dict
        The complete rows (keys ``SAMPLE_FIELDS``).
    columns : bool
        Whether the file holds its line of column names.
    complete : int
        Bytes up to the end of the last complete line.
    tail : bytes
        A last line cut short by an interruption (no line end): ``b""`` when there is none.
    """

    header: str | None
    case: dict | None
    rows: list
    columns: bool
    complete: int
    tail: bytes


def _row(path, lineno, line):
    """One row of a per-seed file as a dict; ValueError naming the file and line."""
    parts = line.split(",")
    if len(parts) != len(SAMPLE_FIELDS):
        raise ValueError(
            f"{path}:{lineno}: a row of {len(parts)} fields, {len(SAMPLE_FIELDS)} expected "
            f"({','.join(SAMPLE_FIELDS)}); repair or remove that line (nothing was changed)"
        )
    try:
        return {
            k: (parse_integer(v) if k in INTEGER_FIELDS else parse_real(v))
            for k, v in zip(SAMPLE_FIELDS, parts)
        }
    except ValueError as exc:
        raise ValueError(f"{path}:{lineno}: {exc} in a row; repair or remove that line (nothing was changed)")


def read_sample_file(path):
    """Read a per-seed file as it is, without changing it.

    Parameters
    ----------
    path : str
        The file (``samples.csv``).

    Returns
    -------
    SampleFile or None
        None if there is no file.

    Raises
    ------
    ValueError
        Naming the file (and line) for a file that is not a per-seed file of pyrmb: not text,
        other columns, or a complete row that is not 12 numbers.  A last line without its line
        end (cut by an interruption) is not an error: it is returned as ``tail``.
    """
    if not os.path.exists(path):
        return None
    with open(path, "rb") as fh:
        data = fh.read()
    cut = data.rfind(b"\n") + 1
    complete, tail = data[:cut], data[cut:]
    try:
        lines = complete.decode("utf-8").split("\n")[:-1]
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a pyrmb sample file (not UTF-8 text); nothing was changed") from None
    header = lines[0][2:] if lines and lines[0].startswith("# ") else None
    case, columns, rows = None, False, []
    for lineno, line in enumerate(lines, 1):
        if line.startswith(CASE_PREFIX) and not columns:
            try:
                case = json.loads(line[len(CASE_PREFIX) :])
            except json.JSONDecodeError:
                case = None
            if not isinstance(case, dict):
                raise ValueError(
                    f"{path}:{lineno}: the case record is not a JSON object; nothing was changed"
                )
        elif line.startswith("#"):
            continue
        elif not columns:
            if line.split(",") != list(SAMPLE_FIELDS):
                raise ValueError(
                    f"{path}:{lineno}: not a pyrmb sample file (expected the columns "
                    f"{','.join(SAMPLE_FIELDS)}); nothing was changed"
                )
            columns = True
        else:
            rows.append(_row(path, lineno, line))
    return SampleFile(header, case, rows, columns, len(complete), tail)


def read_samples(path):
    """(header, rows) of a per-seed file written by append_sample; (None, []) if absent.

    A last line cut short by an interruption is left out (it is recomputed); any other damage is
    a ValueError naming the file and line (:func:`read_sample_file`).
    """
    f = read_sample_file(path)
    return (None, []) if f is None else (f.header, f.rows)


def repair_samples(path, f):
    """Make a per-seed file safe to append to: set its cut last line aside, reset a file of no rows.

    Parameters
    ----------
    path : str
        The file.
    f : SampleFile
        What :func:`read_sample_file` read from it (the file unchanged since).

    Returns
    -------
    str or None
        The file ``<path>.partial<k>`` (smallest free k >= 1) that now holds the cut last line,
        or None if there was none.  A file without its column line (a header written, then an
        interruption) is emptied: its header is written again with the first row.
    """
    aside = None
    if f.tail:
        k = 1
        while True:
            aside = f"{path}{PARTIAL}{k}"
            try:
                fd = os.open(aside, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                break
            except FileExistsError:
                k += 1
        with os.fdopen(fd, "wb") as fh:
            fh.write(f.tail)
            fh.flush()
            os.fsync(fh.fileno())
    if f.tail or not f.columns:
        with open(path, "r+b") as fh:
            fh.truncate(f.complete if f.columns else 0)
            fh.flush()
            os.fsync(fh.fileno())
    return aside


def append_sample(path, row, header, case=None):
    """Append one per-seed row (creating the file with its header, case record and columns).

    Parameters
    ----------
    path : str
    row : dict
        Keys ``SAMPLE_FIELDS``.
    header : str
        The first line (without ``# ``), written when the file is new or empty.
    case : dict, optional
        The options that define the rows, written as the ``# case:`` line of a new file.

    Raises
    ------
    ValueError
        If the file's last line has no line end (it was cut, or another process writes it):
        never appended onto (:func:`repair_samples` sets such a line aside first).
    """
    with open(path, "ab+") as fh:
        fh.seek(0, os.SEEK_END)
        new = fh.tell() == 0
        if not new:
            fh.seek(-1, os.SEEK_END)
            if fh.read(1) != b"\n":
                raise ValueError(
                    f"{path}: its last line has no line end (cut, or written by another process); "
                    "nothing was appended"
                )
        text = ""
        if new:
            text = f"# {header}\n"
            if case is not None:
                text += CASE_PREFIX + json.dumps(case, sort_keys=True) + "\n"
            text += ",".join(SAMPLE_FIELDS) + "\n"
        text += ",".join(_fmt(row[k]) for k in SAMPLE_FIELDS) + "\n"
        fh.write(text.encode("utf-8"))
        fh.flush()
        os.fsync(fh.fileno())
