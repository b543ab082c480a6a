"""python -m pyrmb tune: one configuration, several solver presets, one table.

The configuration is -rmb_config (text, trajectory frame, checkpoint) or a Monte Carlo one from
-rmb_shapes/-rmb_phi/-rmb_seed.  Every preset (-rmb_tune_presets a,b,c, default every
solvers/*.opts) is loaded under its own options prefix (tune0_, tune1_, ...) and solves the same
mobility problem: one untimed warm-up solve, then -rmb_tune_repeats timed solves (0: a single solve, timed), each
from a zero initial guess.  Command-line -mob_* options are applied on top of every preset.  Printed per preset:
KSP and PC type (read from the KSP after set-up), iterations, the true residual ||b - A x||/||b||
(computed with the MATNEST), the error against the reference (the preset with the smallest rtol;
ties: the smallest Ewald tolerance), max_p |U_p - U_ref,p| / max_p |U_ref,p| over the 6-vectors
(u, omega R), and ms per solve (mean and minimum of the timed solves) and per iteration (mean).

-rmb_tune_sweep KEY=v1,v2,... replaces the presets by the first of -rmb_tune_presets (default
body_block) with one option swept:
a -mob_* PETSc option (mob_ksp_gmres_restart=30,60,120) or rmb_ewald_tol / rmb_ewald_xi (a new
backend per value).

Time-step experiment (-rmb_tune_step d, default 0.05, 0 = off): the bodies move along their
velocities for the time in which the fastest moves d R (and turn by omega dt); at the new
configuration the solve is repeated from a zero guess and warm-started from the previous solution,
each with a fresh preconditioner and with the preconditioner rotations of the previous
configuration kept (what -rmb_reuse_pc_tol does for a body that turned less than the tolerance;
the reuse variant uses -rmb_reuse_pc_tol if it is > 0, else keeps every body's rotations).

Options never used by a tune prefix (misspelt or unknown to PETSc) are reported after the solves,
as -options_left would: those a preset's solver did not read while it was built, and those
PETSc's own list (PetscOptionsLeftGet, through ctypes) still holds under the prefixes.

    python -m pyrmb tune -rmb_shapes cube125:125 -rmb_phi 0.4 -rmb_ewald_tol 1e-4
    python -m pyrmb tune -rmb_config out/run/trajectory.h5 -rmb_tune_presets body_block,none
    python -m pyrmb tune -rmb_shapes sphere42:27 -rmb_phi 0.1 -rmb_tune_sweep rmb_ewald_tol=1e-3,1e-4

The experiment is pyrmb.experiments.tuning (library code), the table/json/csv report
pyrmb.cli.commands.tune_report; this module reads the options into Cases and drives them.
"""

import dataclasses
import logging
import math
import os

from pyrmb.errors import UserError
from pyrmb.options import OPTIONS
from pyrmb.cli.app import python_type_problem
from pyrmb.solve.presets import list_presets, read_preset, resolve
from pyrmb.dynamics.system import System
from pyrmb.experiments.tuning import Case, OptionsRejected, step_configuration, tune_rows
from pyrmb.cli.commands.tune_report import format_csv, format_json, format_table, left_lines, table_header

_log = logging.getLogger(__name__)

__all__ = ["Case", "cases_from_config", "tune_rows", "step_configuration", "main"]

#: The preset a sweep is run on when -rmb_tune_presets is not given.
DEFAULT_PRESET = "body_block"
#: rmb_* options that -rmb_tune_sweep can sweep (each value builds a new mobility backend).
SWEEPABLE_RMB = ("ewald_tol", "ewald_xi")
#: Endings of PETSc option names whose values must be numbers (checked before any solve; other
#: bad values are reported by PETSc when the KSP reads them).
NUMERIC_SUFFIXES = (
    "rtol",
    "atol",
    "divtol",
    "max_it",
    "restart",
    "_scale",
    "_omega",
    "_levels",
    "haptol",
    "_its",
    "_size",
    "_damping",
    "_tol",
)


# --------------------------------------------------------------------------- input
def _number(text):
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def parse_sweep(text):
    """(key, [values]) of -rmb_tune_sweep KEY=v1,v2,..., checked."""
    flag = f"-rmb_tune_sweep {text}"
    key, eq, values = text.partition("=")
    key = key.strip().lstrip("-")
    values = [v.strip() for v in values.split(",") if v.strip()]
    if not eq or not key or not values:
        raise UserError(f"{flag}: expected KEY=v1,v2,... (e.g. mob_ksp_gmres_restart=30,60,120)")
    if key.startswith("rmb_"):
        name = key[4:]
        if name not in SWEEPABLE_RMB:
            raise UserError(
                f"{flag}: only {', '.join('rmb_' + n for n in SWEEPABLE_RMB)} or -mob_* "
                "PETSc options can be swept"
            )
    elif not key.startswith("mob_"):
        raise UserError(
            f"{flag}: the key must be a -mob_* PETSc option of the mobility solver "
            f"(e.g. mob_{key}) or one of {', '.join('rmb_' + n for n in SWEEPABLE_RMB)}"
        )
    numeric = [_number(v) is not None for v in values]
    needs_number = key.startswith("rmb_") or key.endswith(NUMERIC_SUFFIXES) or any(numeric)
    if needs_number:
        for v, ok in zip(values, numeric):
            if not ok:
                raise UserError(f"{flag}: value '{v}' of {key} is not a number")
    return key, values


def cases_from_config(c):
    """The Cases of -rmb_tune_presets / -rmb_tune_sweep (files checked; nothing solved yet)."""
    names = [n.strip() for n in c.tune_presets.split(",") if n.strip()] if c.tune_presets else None
    paths = [resolve(n) for n in names] if names else list_presets()
    if not paths:
        raise UserError("no presets: solvers/*.opts is empty and -rmb_tune_presets is not given")
    for path in paths:  # a Python type PETSc could not import from pyrmb, named with its replacement
        for key, value in read_preset(path):
            problem = python_type_problem(key, value) if key.endswith("python_type") else None
            if problem:
                raise UserError(f"{path}: {problem}")
    if not c.tune_sweep:
        return [Case(os.path.basename(p), p, (), c) for p in paths]
    key, values = parse_sweep(c.tune_sweep)
    base = paths[0] if names else resolve(DEFAULT_PRESET)
    cases = []
    for v in values:
        label = f"{os.path.basename(base)} {key}={v}"
        if key.startswith("rmb_"):
            opt = next(o for o in OPTIONS if o.name == key[4:])
            value = float(v)
            msg = opt.check(value) if opt.check else None
            if msg:
                raise UserError(f"-rmb_tune_sweep {c.tune_sweep}: {key}={v}: {msg}")
            cases.append(Case(label, base, (), dataclasses.replace(c, **{key[4:]: value})))
        else:
            cases.append(Case(label, base, ((key[4:], v),), c))
    return cases


def command_line_mob_options(given):
    """-mob_* options the user gave ({name: value}, App.options), applied to every preset."""
    return tuple(
        (k[4:], "" if v is None else str(v)) for k, v in sorted(given.items()) if k.startswith("mob_")
    )


def _rejected(exc):
    """The UserError of a Case whose options PETSc rejected (OptionsRejected)."""
    given = " ".join(f"-mob_{k} {v}" for k, v in exc.case.options)
    return UserError(
        f"{given + ' on ' if given else ''}preset {os.path.basename(exc.case.path)}: "
        f"PETSc rejected the options (PETSc error {exc.ierr}; PETSc's message is "
        "printed above)"
    )


def main(app):
    """Solve one configuration under every preset and print the table."""
    c = app.config
    cases = cases_from_config(c)  # bad presets/sweeps fail before any work
    system = System.from_config(app.comm, c, ewald_options=False)  # the configuration
    mob_options = command_line_mob_options(app.options)
    reuse_tol = c.reuse_pc_tol if c.reuse_pc_tol > 0 else math.inf
    try:
        rows, left = tune_rows(
            app.comm,
            system.conf,
            system.L,
            cases,
            c.tune_repeats,
            c.tune_step,
            mob_options,
            reuse_tol=reuse_tol,
        )
    except OptionsRejected as exc:
        raise _rejected(exc) from exc
    if app.rank != 0:
        return 0
    if c.format == "json":
        _log.info(format_json(rows, system, app.size, left))
    elif c.format == "csv":
        _log.info(format_csv(rows))
        for line in left_lines(left, rows):
            _log.error(line)  # plain line on stderr: stdout stays CSV
    else:
        header = table_header(system, app.size)
        _log.info(format_table(rows, header, left, c.tune_step, reuse_tol))
    return 0
