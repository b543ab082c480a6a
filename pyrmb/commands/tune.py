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
as -options_left would: they are read from PETSc's own list (PetscOptionsLeftGet, through ctypes).

    python -m pyrmb tune -rmb_shapes cube125:125 -rmb_phi 0.4 -rmb_ewald_tol 1e-4
    python -m pyrmb tune -rmb_config out/run/trajectory.h5 -rmb_tune_presets body_block,none
    python -m pyrmb tune -rmb_shapes sphere42:27 -rmb_phi 0.1 -rmb_tune_sweep rmb_ewald_tol=1e-3,1e-4
"""
import csv
import ctypes
import dataclasses
import io
import json
import math
import os
import sys
import time

import numpy as np
from petsc4py import PETSc

from ..errors import UserError
from ..initial import initial_configuration
from ..layout import BodyLayout
from ..options import OPTIONS
from ..presets import insert_preset, list_presets, resolve
from ..quaternion import normalise, product
from ..saddle import MobilityProblem, SolverError
from ..system import external_loads, make_backend

__all__ = ["Case", "cases_from_config", "tune_rows", "options_left", "main"]

#: The preset a sweep is run on when -rmb_tune_presets is not given.
DEFAULT_PRESET = "body_block"
#: rmb_* options that -rmb_tune_sweep can sweep (each value builds a new mobility backend).
SWEEPABLE_RMB = ("ewald_tol", "ewald_xi")
#: Endings of PETSc option names whose values must be numbers (checked before any solve; other
#: bad values are reported by PETSc when the KSP reads them).
NUMERIC_SUFFIXES = ("rtol", "atol", "divtol", "max_it", "restart", "_scale", "_omega", "_levels",
                    "haptol", "_its", "_size", "_damping", "_tol")
#: Columns of the main table: (key, header, width, format of the value).
COLUMNS = (("preset", "preset", -32, "s"), ("ksp_type", "KSP", -7, "s"), ("pc_type", "PC", -28, "s"),
           ("iterations", "its", 5, "d"), ("true_residual", "true res", 9, ".2e"),
           ("error", "err vs ref", 10, ".2e"), ("ms_per_solve", "ms/solve", 9, ".1f"),
           ("ms_per_solve_min", "min", 9, ".1f"), ("ms_per_iteration", "ms/it", 7, ".2f"))



@dataclasses.dataclass(frozen=True)
class Case:
    """One row of the table: a preset file, extra mob_* options on top of it, the config of the
    backend (Ewald tolerance)."""
    label: str
    path: str
    options: tuple = ()          # ((key without 'mob_', value), ...)
    config: object = None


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
            raise UserError(f"{flag}: only {', '.join('rmb_' + n for n in SWEEPABLE_RMB)} or -mob_* "
                            "PETSc options can be swept")
    elif not key.startswith("mob_"):
        raise UserError(f"{flag}: the key must be a -mob_* PETSc option of the mobility solver "
                        f"(e.g. mob_{key}) or one of {', '.join('rmb_' + n for n in SWEEPABLE_RMB)}")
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


def command_line_mob_options(opts):
    """-mob_* options of the database (command line, options files), applied to every preset."""
    return tuple((k[4:], "" if v is None else str(v)) for k, v in sorted(opts.getAll().items())
                 if k.startswith("mob_"))


# --------------------------------------------------------------------------- PETSc helpers
def options_left(prefixes):
    """[(name, value)] of the options under `prefixes` that PETSc never used, from
    PetscOptionsLeftGet (the list -options_left prints); None if libpetsc cannot be reached."""
    try:
        with open("/proc/self/maps") as fh:
            path = next(line.split()[-1] for line in fh if "libpetsc" in line and ".so" in line)
        lib = ctypes.CDLL(path)
        get, restore = lib.PetscOptionsLeftGet, lib.PetscOptionsLeftRestore
    except (OSError, StopIteration, AttributeError):
        return None
    n = ctypes.c_int64() if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32()
    names, values = ctypes.POINTER(ctypes.c_char_p)(), ctypes.POINTER(ctypes.c_char_p)()
    if get(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values)) != 0:
        return None
    left = []
    for i in range(n.value):
        name = names[i].decode()
        value = values[i].decode() if values[i] is not None else ""
        if name.startswith(tuple(prefixes)):
            left.append((name, value))
    restore(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values))
    return left


def true_residual(problem):
    """||b - A x|| / ||b|| of the last solve, with the saddle MATNEST."""
    r = problem.b.duplicate()
    problem.nest.mult(problem.x, r)
    r.aypx(-1.0, problem.b)
    out = r.norm() / problem.b.norm()
    r.destroy()
    return out


def pc_name(pc):
    t = pc.getType()
    if t == "python":
        return f"python({type(pc.getPythonContext()).__name__})"
    if t == "fieldsplit":
        try:
            fact = PETSc.Options(pc.getOptionsPrefix()).getString("pc_fieldsplit_schur_fact_type", "full")
        except PETSc.Error:
            fact = "?"
        return f"fieldsplit(schur {fact})"
    return t


def _make_problem(layout, backend, case, prefix, mob_options, reuse_tol=0.0):
    opts = PETSc.Options()
    insert_preset(opts, case.path, prefix)
    for key, value in case.options + mob_options:
        opts.setValue(prefix + key, value)
    try:
        return MobilityProblem(layout, backend, prefix=prefix, pc_reuse_tol=reuse_tol)
    except PETSc.Error as exc:
        given = " ".join(f"-mob_{k} {v}" for k, v in case.options)
        raise UserError(f"{given + ' on ' if given else ''}preset {os.path.basename(case.path)}: PETSc "
                        f"rejected the options (PETSc error {exc.ierr}; PETSc's message is printed above)")


def _timed_solve(comm, problem, F, zero_guess, x0=None):
    if x0 is not None:
        for dst, src in zip(problem.split(problem.x), x0):
            dst[:] = src
    comm.Barrier()
    t0 = time.perf_counter()
    converged = True
    try:
        U = problem.solve(F, zero_guess=zero_guess)
    except SolverError:
        converged = False
        U = problem.split(problem.x, readonly=True)[1].copy()
    comm.Barrier()
    return U, time.perf_counter() - t0, converged


def step_configuration(q, theta, U, step, L):
    """The configuration after a step in which the fastest body moves `step` (units of R):
    q + u dt, exp(omega dt) theta; returns (q, theta, dt, max rotation angle)."""
    speed = np.linalg.norm(U[:, :3], axis=1).max()
    dt = step / speed if speed > 0 else 0.0
    q2 = q + dt * U[:, :3]
    if L > 0:
        q2 = np.mod(q2, L)
    rot = dt * U[:, 3:]
    angle = np.linalg.norm(rot, axis=1)
    axis = np.where(angle[:, None] > 0, rot / np.where(angle > 0, angle, 1.0)[:, None], [1.0, 0.0, 0.0])
    dq = np.concatenate([np.cos(0.5 * angle)[:, None], np.sin(0.5 * angle)[:, None] * axis], axis=1)
    return q2, normalise(product(dq, theta)), dt, float(angle.max())


# --------------------------------------------------------------------------- the experiment
def tune_rows(comm, conf, L, cases, repeats=3, step=0.0, mob_options=(), prefix_base="tune",
              reuse_tol=math.inf):
    """Run every Case on the configuration; returns (rows, prefixes).  Collective on comm.

    Each row: preset, ksp_type, pc_type, rtol, ewald_tol, iterations, converged, true_residual,
    ms_per_solve, ms_per_solve_min, ms_per_iteration, U (global (M, 6) list), and with step > 0
    the step_* keys (iterations and ms of the four time-step variants) and step_angle; the
    "reuse" variants keep the preconditioner rotations of bodies turned by at most reuse_tol
    (default: of all bodies).
    """
    layout = BodyLayout(comm, conf.shapes, conf.species)
    base = cases[0].config
    F = layout.local(external_loads(base, conf.n_bodies, conf.loads))
    q, theta = layout.local(conf.q), layout.local(conf.theta)
    backends, rows, prefixes = {}, [], []
    try:
        for k, case in enumerate(cases):
            c = case.config
            key = (c.mobility, c.ewald_tol, c.ewald_xi)
            if key not in backends:
                backends[key] = make_backend(layout, c, L)
            backend = backends[key]
            prefix = f"{prefix_base}{k}_"
            prefixes.append(prefix)
            problem = _make_problem(layout, backend, case, prefix, mob_options)
            problem.update(q, theta)
            times = []
            for i in range(repeats + 1):
                U, dt, converged = _timed_solve(comm, problem, F, zero_guess=True)
                if i > 0 or repeats == 0:
                    times.append(dt)
            its = int(problem.last["iterations"])
            ms = 1e3 * float(np.mean(times))
            row = {"preset": case.label, "path": case.path,
                   "ksp_type": problem.ksp.getType(), "pc_type": pc_name(problem.ksp.getPC()),
                   "rtol": float(problem.ksp.getTolerances()[0]),
                   "ewald_tol": float(c.ewald_tol) if c.mobility == "periodic" else None,
                   "iterations": its, "converged": converged,
                   "true_residual": float(true_residual(problem)),
                   "ms_per_solve": ms, "ms_per_solve_min": 1e3 * float(np.min(times)),
                   "ms_per_iteration": ms / max(its, 1),
                   "U": layout.allgather_bodies(U).tolist()}
            if step > 0:
                row.update(_step_experiment(comm, layout, backend, case, prefix, mob_options,
                                            problem, q, theta, F, U, step, L, reuse_tol))
            problem.destroy()
            rows.append(row)
    finally:
        for b in backends.values():
            if hasattr(b, "destroy"):
                b.destroy()
    _errors_against_reference(rows)
    return rows, prefixes


def _step_experiment(comm, layout, backend, case, prefix, mob_options, problem, q, theta, F, U, step, L,
                     reuse_tol):
    """Iterations and ms at the configuration one step on: zero guess / warm start, fresh /
    reused preconditioner rotations."""
    Ug = layout.allgather_bodies(U)
    qg, thg = layout.allgather_bodies(q), layout.allgather_bodies(theta)
    q2, th2, dt, angle = step_configuration(qg, thg, Ug, step, L)
    q2, th2 = layout.local(q2), layout.local(th2)
    x0 = [a.copy() for a in problem.split(problem.x, readonly=True)]
    out = {"step_dt": dt, "step_angle": angle}
    problem.update(q2, th2)                                  # fresh preconditioner
    variants = [("", problem)]
    reuse = _make_problem(layout, backend, case, prefix, mob_options, reuse_tol=reuse_tol)
    reuse.update(q, theta)
    reuse.update(q2, th2)                       # keeps the rotations of (q, theta) within reuse_tol
    out["step_pc_refreshed"] = int(comm.allreduce(reuse.pc_refreshed))
    variants.append(("_reuse", reuse))
    for tag, prob in variants:
        _, t, _ = _timed_solve(comm, prob, F, zero_guess=True)
        out[f"step_its_zero{tag}"], out[f"step_ms_zero{tag}"] = int(prob.last["iterations"]), 1e3 * t
        _, t, _ = _timed_solve(comm, prob, F, zero_guess=False, x0=x0)
        out[f"step_its_warm{tag}"], out[f"step_ms_warm{tag}"] = int(prob.last["iterations"]), 1e3 * t
    reuse.destroy()
    return out


def _errors_against_reference(rows):
    ok = [r for r in rows if r["converged"]] or rows
    ref = min(ok, key=lambda r: (r["rtol"], r["ewald_tol"] or 0.0))
    Uref = np.array(ref["U"])
    scale = np.linalg.norm(Uref, axis=1).max()
    for r in rows:
        r["reference"] = ref["preset"]
        r["error"] = float(np.linalg.norm(np.array(r["U"]) - Uref, axis=1).max() / scale) if scale > 0 else 0.0


# --------------------------------------------------------------------------- output
def _species_string(conf):
    counts = np.bincount(conf.species, minlength=len(conf.shapes))
    return ",".join(f"{s.name}:{n}" for s, n in zip(conf.shapes, counts))


def _phi(conf, L):
    if L <= 0:
        return 0.0
    counts = np.bincount(conf.species, minlength=len(conf.shapes))
    return float(sum(s.volume * n for s, n in zip(conf.shapes, counts)) / L ** 3)


def _cell(value, width, fmt=""):
    align = "<" if width < 0 else ">"
    return f"{value:{align}{abs(width)}{fmt}}"


def format_table(rows, header, left, step, reuse_tol=math.inf):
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
        out.append(f"\n# time step: fastest body moved {step:g} R (dt = {rows[0]['step_dt']:.4g}), "
                   f"max rotation {rows[0]['step_angle']:.2e} rad; iterations (ms) from a zero "
                   "guess / warm-started, fresh / reused preconditioner rotations (reuse: "
                   f"{rows[0]['step_pc_refreshed']} bodies refreshed, {reuse_text})")
        out.append(f"{'preset':<{-wide}s}  {'zero':>14s}  {'warm':>14s}  {'zero+reuse':>14s}  {'warm+reuse':>14s}")
        for r in rows:
            cells = [f"{r['step_its_' + v]:4d} ({r['step_ms_' + v]:7.1f})"
                     for v in ("zero", "warm", "zero_reuse", "warm_reuse")]
            out.append(f"{r['preset']:<{-wide}s}  " + "  ".join(f"{c:>14s}" for c in cells))
    out.extend(_left_lines(left, rows))
    return "\n".join(out)


def _left_lines(left, rows):
    if left is None:
        return ["# (could not query PETSc for unused options)"]
    if not left:
        return []
    lines = [f"# WARNING! There are options you set that were not used (as -options_left): {len(left)}"]
    for name, value in left:
        k, _, rest = name.partition("_")
        where = rows[int(k[4:])]["preset"] if k[4:].isdigit() and int(k[4:]) < len(rows) else "?"
        lines.append(f"# Option left: name:-{name}" + (f" value: {value}" if value else " (no value)")
                     + f"  (-mob_{rest} of {where})")
    return lines


def format_csv(rows):
    keys = [k for k in rows[0] if k not in ("U", "path")]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r[k] is None else r[k] for k in keys])
    return buf.getvalue().rstrip("\n")


def main(app):
    c = app.config
    cases = cases_from_config(c)                     # bad presets/sweeps fail before any work
    conf, L, report = initial_configuration(c)
    mob_options = command_line_mob_options(app.opts)
    reuse_tol = c.reuse_pc_tol if c.reuse_pc_tol > 0 else math.inf
    rows, prefixes = tune_rows(app.comm, conf, L, cases, c.tune_repeats, c.tune_step, mob_options,
                               reuse_tol=reuse_tol)
    left = options_left(prefixes)
    if app.rank != 0:
        return 0
    if c.format == "json":
        print(json.dumps({"n_bodies": conf.n_bodies, "shapes": _species_string(conf), "L": L,
                          "phi": _phi(conf, L), "mobility": c.mobility, "n_ranks": app.size,
                          "repeats": c.tune_repeats, "step": c.tune_step, "configuration": report,
                          "reference": rows[0]["reference"], "rows": rows,
                          "options_left": None if left is None else [f"-{n}" for n, _ in left]}))
    elif c.format == "csv":
        print(format_csv(rows))
        for line in _left_lines(left, rows):
            print(line, file=sys.stderr)
    else:
        ewald = f", Ewald tol {c.ewald_tol:g}" if c.mobility == "periodic" else ""
        header = (f"# pyrmb tune: {conf.n_bodies} bodies ({_species_string(conf)}), mobility {c.mobility}"
                  + (f", L = {L:.5g}, phi = {_phi(conf, L):.3f}" if L > 0 else "") + ewald
                  + f"; {app.size} rank(s); {c.tune_repeats} timed solve(s) after one warm-up, zero guess\n"
                  f"# configuration: {report}")
        print(format_table(rows, header, left, c.tune_step, reuse_tol))
    return 0
