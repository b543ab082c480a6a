"""The report of python -m pyrmb tune: the table, json and csv forms of the rows of pyrmb.experiments.tuning.

format_table: one line per preset (KSP, PC, iterations, true residual, error against the
reference, ms per solve and per iteration), the time-step table with step > 0, and the options
PETSc never used (as -options_left prints them); format_json: the rows with the run's context;
format_csv: the rows without the velocities.
"""

import csv
import io
import json
import math

__all__ = ["format_table", "format_json", "format_csv", "table_header", "left_lines"]

#: Columns of the main table: (key, header, width, format of the value).
COLUMNS = (
    ("preset", "preset", -32, "s"),
    ("ksp_type", "KSP", -7, "s"),
    ("pc_type", "PC", -28, "s"),
    ("iterations", "its", 5, "d"),
    ("true_residual", "true res", 9, ".2e"),
    ("error", "err vs ref", 10, ".2e"),
    ("ms_per_solve", "ms/solve", 9, ".1f"),
    ("ms_per_solve_min", "min", 9, ".1f"),
    ("ms_per_iteration", "ms/it", 7, ".2f"),
)


def _species_string(system):
    return ",".join(f"{s.name}:{n}" for s, n in zip(system.shapes, system.counts))


def _cell(value, width, fmt=""):
    align = "<" if width < 0 else ">"
    return f"{value:{align}{abs(width)}{fmt}}"


def format_table(rows, header, left, step, reuse_tol=math.inf):
    """The table of the rows (-rmb_format table), one string.

    Parameters
    ----------
    rows : list of dict
        One row per case, with the keys of COLUMNS (and ``step_*`` when `step` > 0).
    header : str
        The first line(s) of the table.
    left : list of (str, str) or None
        The options PETSc never used (``tuning.tune_rows``).
    step : float
        The step of the fastest body (units of R) of the step columns; 0 for none.
    reuse_tol : float
        The -rmb_reuse_pc_tol of the reused-rotation columns (radians; inf: all kept).

    Returns
    -------
    str
    """
    reuse_text = "all rotations kept" if math.isinf(reuse_tol) else f"-rmb_reuse_pc_tol {reuse_tol:g}"
    out = [header]
    wide = -max(abs(COLUMNS[0][2]), max(len(r["preset"]) for r in rows))
    columns = ((COLUMNS[0][0], COLUMNS[0][1], wide, COLUMNS[0][3]),) + COLUMNS[1:]
    out.append("  ".join(_cell(h, w) for _, h, w, _ in columns))
    for r in rows:
        cells = [_cell(r[k], w, f) for k, _, w, f in columns]
        if not r["converged"]:
            cells[3] += "!"
        out.append("  ".join(cells))
    out.append(f"# reference (smallest rtol): {rows[0]['reference']}; '!' = did not converge")
    if step > 0:
        out.append(
            f"\n# time step: fastest body moved {step:g} R (dt = {rows[0]['step_dt']:.4g}), "
            f"max rotation {rows[0]['step_angle']:.2e} rad; iterations (ms) from a zero "
            "guess / warm-started, fresh / reused preconditioner rotations (reuse: "
            f"{rows[0]['step_pc_refreshed']} bodies refreshed, {reuse_text})"
        )
        out.append(
            f"{'preset':<{-wide}s}  {'zero':>14s}  {'warm':>14s}  {'zero+reuse':>14s}  {'warm+reuse':>14s}"
        )
        for r in rows:
            cells = [
                f"{r['step_its_' + v]:4d} ({r['step_ms_' + v]:7.1f})"
                for v in ("zero", "warm", "zero_reuse", "warm_reuse")
            ]
            out.append(f"{r['preset']:<{-wide}s}  " + "  ".join(f"{c:>14s}" for c in cells))
    out.extend(left_lines(left, rows))
    return "\n".join(out)


def left_lines(left, rows):
    """Comment lines naming the options PETSc never used and the preset of each.

    Parameters
    ----------
    left : list of (str, str) or None
        (name, value) of the unused options under the tuneK_ prefixes; None if PETSc could not
        be queried.
    rows : list of dict
        The table's rows, in prefix order (their ``preset``).

    Returns
    -------
    list of str
    """
    if left is None:
        return ["# (could not query PETSc for unused options)"]
    if not left:
        return []
    lines = [f"# WARNING! There are options you set that were not used (as -options_left): {len(left)}"]
    for name, value in left:
        k, _, rest = name.partition("_")
        where = rows[int(k[4:])]["preset"] if k[4:].isdigit() and int(k[4:]) < len(rows) else "?"
        lines.append(
            f"# Option left: name:-{name}"
            + (f" value: {value}" if value else " (no value)")
            + f"  (-mob_{rest} of {where})"
        )
    return lines


def format_csv(rows):
    """The rows as CSV (-rmb_format csv) without the velocities and the preset path, one string."""
    keys = [k for k in rows[0] if k not in ("U", "path")]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r[k] is None else r[k] for k in keys])
    return buf.getvalue().rstrip("\n")


def format_json(rows, system, n_ranks, left):
    """The rows and the run's context as one JSON document (the -rmb_format json output).

    Parameters
    ----------
    rows : list of dict
        pyrmb.experiments.tuning.tune_rows.
    system : pyrmb.dynamics.system.System
        The configuration (bodies, L, phi, its report) and the config.
    n_ranks : int
    left : list of (str, str) or None
        The options no preset used (pyrmb.experiments.tuning.tune_rows).

    Returns
    -------
    str
    """
    c = system.config
    return json.dumps(
        {
            "n_bodies": system.n_bodies,
            "shapes": _species_string(system),
            "L": system.L,
            "phi": system.phi,
            "mobility": c.mobility,
            "n_ranks": n_ranks,
            "repeats": c.tune_repeats,
            "step": c.tune_step,
            "configuration": system.report,
            "reference": rows[0]["reference"],
            "rows": rows,
            "options_left": None if left is None else [f"-{n}" for n, _ in left],
        }
    )


def table_header(system, n_ranks):
    """The two comment lines above the table: the system, the solver set-up, the configuration.

    Parameters
    ----------
    system : pyrmb.dynamics.system.System
    n_ranks : int

    Returns
    -------
    str
    """
    c, L = system.config, system.L
    ewald = f", Ewald tol {c.ewald_tol:g}" if c.mobility == "periodic" else ""
    return (
        f"# pyrmb tune: {system.n_bodies} bodies ({_species_string(system)}), mobility {c.mobility}"
        + (f", L = {L:.5g}, phi = {system.phi:.3f}" if L > 0 else "")
        + ewald
        + f"; {n_ranks} rank(s); {c.tune_repeats} timed solve(s) after one warm-up, zero guess\n"
        f"# configuration: {system.report}"
    )
