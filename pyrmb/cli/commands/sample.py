r"""python -m pyrmb sample: static-ensemble U_sed/U0 and U_sed/U_St over phi, seeds and M.

  python -m pyrmb sample -rmb_shapes sphere42:1 -rmb_sample_phi 0.1,0.24 -rmb_sample_M 27,64,125 \
      -rmb_sample_seeds 1:10 -rmb_ewald_tol 1e-4 -rmb_sample_output out/static_spheres

writes, in the output folder, samples.csv (one row per configuration, appended as it finishes;
a re-invocation skips the rows already there), summary.csv (per phi and M: means over seeds
+- standard errors beside the theories) and extrapolation.csv (per phi: the M -> infinity fit in
M^(-1/3)).  The physics is in pyrmb.experiments.static_ensemble.

samples.csv records every option that defines its rows (its ``# case:`` line): a re-invocation
with another value of one of them (-rmb_eta, -rmb_ewald_tol, -mob_ksp_rtol, ...) is refused,
naming the old and the new value.  A last line cut by an interruption is set aside in
samples.csv.partial<k> before anything is appended.  SIGTERM/SIGINT stop the sweep after the
configuration in progress (exit status 4, as ``run``); the same command continues it.
"""

import contextlib
import fcntl
import json
import logging
import os

import numpy as np

from pyrmb.errors import UserError
from pyrmb.io.inputs import run_inputs
from pyrmb.dynamics.observers import SignalGuard
from pyrmb.options import OPTIONS
from pyrmb.dynamics.simulation import TS_PREFIX
from pyrmb.bodies.packing import PHI_MAX, PackingError
from pyrmb.bodies.shapes import parse_species
from pyrmb.experiments import static_ensemble as se
from pyrmb.option_text import parse_int_list, parse_phi_list, parse_real, parse_seeds
from pyrmb.cli.commands.run import EXIT_INTERRUPTED

_log = logging.getLogger(__name__)

#: The -rmb_* options that can change a row of samples.csv (the static solve and its
#: configuration): a folder's rows are all of one value of each (see :func:`case_record`).
SAMPLE_RESULT_OPTIONS = (
    "shapes",
    "blob_radius",
    "eta",
    "force",
    "force_per",
    "torque",
    "mobility",
    "ewald_tol",
    "ewald_window",
    "ewald_xi",
    "ewald_tune",
    "reuse_pc_tol",
    "mc_sweeps",
)
#: The -rmb_* options that cannot change a row: the sweep itself (phi, M, seeds, folder), what
#: sample does not read (run, tune and configuration-file options; every -rmb_campaign_* option,
#: NEUTRAL_PREFIXES) and what only prints.  Every option is in exactly one of the two groups
#: (tests/campaign/test_reliability_campaign.py).
SAMPLE_NEUTRAL_OPTIONS = (
    "sample_phi",
    "sample_seeds",
    "sample_M",
    "sample_output",
    "phi",
    "seed",
    "L",
    "config",
    "frame",
    "allow_overlaps",
    "ewald_view",
    "format",
    "tune_presets",
    "tune_repeats",
    "tune_sweep",
    "tune_step",
    "psi0",
    "steric_b",
    "dt",
    "t_end",
    "steps",
    "integrator",
    "guess_order",
    "output",
    "frame_every",
    "checkpoint_every",
    "checkpoint_minutes",
    "restart",
    "progress_every",
    "quiet",
    "plots",
)
#: Prefixes of -rmb_* options that sample never reads.
NEUTRAL_PREFIXES = ("campaign_",)
#: Other PETSc options that only print or profile (never a row's value): names, and parts of names.
NEUTRAL_PETSC_NAMES = ("help", "info", "options_left", "options_view", "malloc_debug", "malloc_dump")
NEUTRAL_PETSC_PARTS = ("monitor", "view", "converged_reason", "log_", "memory_", "objects_dump")
#: Key prefix of the files in a case record (``file:shape:<path>``: the file's SHA-256 digest).
FILE_PREFIX = "file:"
#: The lock that keeps a second sample process out of an output folder while one works in it.
LOCK_NAME = ".sample.lock"
_RMB_NAMES = {o.name.lower() for o in OPTIONS}  # PETSc option names ignore case


def _sweep(c):
    try:
        phis = parse_phi_list(c.sample_phi, PHI_MAX)
    except ValueError as exc:
        raise UserError(f"-rmb_sample_phi {c.sample_phi}: {exc}") from None
    try:
        seeds = parse_seeds(c.sample_seeds)
    except ValueError as exc:
        raise UserError(f"-rmb_sample_seeds {c.sample_seeds}: {exc}") from None
    shapes, counts = parse_species(c.shapes, c.blob_radius, c.eta)
    if c.sample_M:
        try:
            Ms = parse_int_list(c.sample_M)
        except ValueError as exc:
            raise UserError(f"-rmb_sample_M {c.sample_M}: {exc}") from None
        if any(M < len(counts) for M in Ms):
            raise UserError(
                f"-rmb_sample_M {c.sample_M}: every M must be >= {len(counts)} (one body per species)"
            )
    else:
        Ms = [sum(counts)]
    return sorted(set(phis)), sorted(set(Ms)), seeds, shapes, counts


def _canonical(raw):
    """A PETSc option value for the case record: a finite number as a float, else the text."""
    text = "" if raw is None else str(raw)
    try:
        v = parse_real(text)
    except ValueError:
        return text
    return v if np.isfinite(v) else text


def _neutral_petsc(name):
    return name in NEUTRAL_PETSC_NAMES or any(part in name for part in NEUTRAL_PETSC_PARTS)


def case_record(config, petsc_options, shapes=()):
    """Every option and file that defines the rows of samples.csv, as a JSON-ready dict.

    Parameters
    ----------
    config : pyrmb.options.Config
        The -rmb_* values (each of ``SAMPLE_RESULT_OPTIONS``, given or default, is recorded).
    petsc_options : dict
        The PETSc options database (``PETSc.Options().getAll()``): every option outside -rmb_*
        (the -mob_* solver options above all) is recorded by its value, except those that only
        print (``NEUTRAL_PETSC_NAMES``, ``NEUTRAL_PETSC_PARTS``); the TS options (-dyn_ts_*) belong to
        ``run`` and are left out.
    shapes : sequence of pyrmb.bodies.shapes.Shape
        The species: each vertex file is recorded by its SHA-256 digest
        (:func:`pyrmb.io.inputs.run_inputs`), so a file edited under the same path is noticed.

    Returns
    -------
    dict
        ``{"rmb_eta": 1.0, "rmb_force": [0, 0, -1], "mob_ksp_rtol": 1e-08,
        "file:shape:bodies/b.vertex": "<sha256>", ...}``.
    """
    case = {}
    for name in SAMPLE_RESULT_OPTIONS:
        v = getattr(config, name)
        case["rmb_" + name] = list(v) if isinstance(v, tuple) else v
    for key, raw in petsc_options.items():
        k = key.lower()
        if k.startswith(TS_PREFIX) or (k.startswith("rmb_") and k[4:] in _RMB_NAMES):
            continue
        if not _neutral_petsc(k):
            case[k] = _canonical(raw)
    for key, digest in run_inputs(shapes).items():
        case[FILE_PREFIX + key] = digest
    return json.loads(json.dumps(case))  # as read back from the file


def _shown(v):
    if v is None:
        return "(unset)"
    if isinstance(v, list):
        return ",".join(_shown(x) for x in v)
    if isinstance(v, bool):
        return str(v).lower()
    return repr(v) if isinstance(v, float) else str(v)


def case_differences(old, new):
    """The options whose values differ between two case records, as text.

    Parameters
    ----------
    old, new : dict
        Case records (:func:`case_record`); an -rmb_* option missing from `old` (recorded by an
        earlier pyrmb) counts as its default.

    Returns
    -------
    list of str
        ``"-rmb_eta 1.0 there, 2.0 here"``, one per option, sorted by name.
    """
    defaults = {
        "rmb_" + o.name: (list(o.default) if isinstance(o.default, tuple) else o.default) for o in OPTIONS
    }
    out = []
    for k in sorted(set(old) | set(new)):
        a = old.get(k, defaults.get(k) if k.startswith("rmb_") else None)
        b = new.get(k, defaults.get(k) if k.startswith("rmb_") else None)
        if a == b:
            continue
        if k.startswith(FILE_PREFIX):
            kind, _, name = k[len(FILE_PREFIX) :].partition(":")
            a, b = (f"sha256 {v[:12]}..." if v else "not read" for v in (a, b))
            out.append(f"the {kind} file {name}: {a} there, {b} here")
        else:
            out.append(f"-{k} {_shown(a)} there, {_shown(b)} here")
    return out


def _case_problem(out, f, header, case):
    """Why the rows of samples.csv (SampleFile f) are not of these options, or None."""
    if f.case is not None:
        diff = case_differences(f.case, case)
        if diff:
            return (
                f"-rmb_sample_output {out}: samples.csv holds another case ({'; '.join(diff)}); "
                "choose another folder, or the options of its rows (nothing was changed)"
            )
        return None
    if f.header is None:
        if f.columns:
            return (
                f"-rmb_sample_output {out}: samples.csv has no header line, so the options of its "
                "rows are unknown; choose another folder (nothing was changed)"
            )
        return None  # nothing but a cut first line: set aside, the file starts afresh
    if f.header != header:
        return (
            f"-rmb_sample_output {out}: samples.csv holds another case ('{f.header}'); "
            f"these options give '{header}'; choose another folder (nothing was changed)"
        )
    return None


@contextlib.contextmanager
def _folder_lock(out):
    """Hold ``out/.sample.lock`` while the block runs (rank 0); UserError if another process does."""
    fh = open(os.path.join(out, LOCK_NAME), "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(
                f"-rmb_sample_output {out}: another sample process is working in this folder "
                f"({LOCK_NAME} is locked); wait for it or stop it"
            ) from None
        yield
    finally:
        fh.close()


def _open_samples(app, out, path, header, case, stack):
    """Rank 0: the folder made and locked (on `stack`), samples.csv checked and repaired.

    Returns
    -------
    problem : str or None
        Why the sweep cannot go on in this folder (nothing was changed then).
    rows : list of dict
        The rows already in samples.csv.
    """
    try:
        os.makedirs(out, exist_ok=True)
        stack.enter_context(_folder_lock(out))
        f = se.read_sample_file(path)
        if f is None:
            return None, []
        problem = _case_problem(out, f, header, case)
        if problem:
            return problem, []
        if f.case is None and f.header is not None and f.columns:
            app.warn(
                f"{path} was written by an earlier pyrmb without the record of every option of its "
                "rows (only the header line); they are taken to be of these options"
            )
        aside = se.repair_samples(path, f)
        if aside:
            app.warn(
                f"{path}: its last line was cut short ({len(f.tail)} bytes without a line end, an "
                f"interrupted write); set aside in {aside}, that configuration is solved again"
            )
        return None, f.rows
    except UserError as exc:
        return str(exc), []
    except (OSError, ValueError) as exc:
        text = f"{exc.strerror} ({exc.filename})" if isinstance(exc, OSError) and exc.strerror else exc
        return f"-rmb_sample_output {out}: {text}", []


def main(app):
    """Write samples.csv, summary.csv and extrapolation.csv of the static ensemble.

    SIGTERM or SIGINT: the configuration being solved is finished and written, then the tables
    of the rows so far, and the command exits with status 4 (``EXIT_INTERRUPTED``, as ``run``);
    the same command continues the sweep.  A second signal ends it at once.
    """
    signals = SignalGuard()
    signals.on_start(None)  # a signal from here on stops the sweep between configurations
    try:
        return _main(app, signals)
    finally:
        signals.restore()


def _main(app, signals):
    c = app.config
    if c.mobility != "periodic":
        raise UserError(
            f"-rmb_mobility {c.mobility}: sample needs the periodic box (U0 is the isolated body in it)"
        )
    if c.force_per != "body":
        raise UserError(
            f"-rmb_force_per {c.force_per}: sample takes the force per body (a static "
            "solve has no steric forces, so the reading of the force does not change "
            "U/U0 of one species)"
        )
    phis, Ms, seeds, shapes, counts = _sweep(c)
    try:
        sampler = se.StaticSampler(app.comm, c, shapes, counts)
    except ValueError as exc:
        raise UserError(f"-rmb_force {','.join(map(str, c.force))}: {exc}")
    out = c.sample_output
    path = os.path.join(out, "samples.csv")
    mix = "+".join(f"{s.name}:{n}" for s, n in zip(shapes, counts))
    header = (
        f"pyrmb sample: shapes {mix} (scaled to M), mobility {c.mobility}, ewald_tol {c.ewald_tol:g}, "
        f"ewald_xi {c.ewald_xi:g}, mc_sweeps {c.mc_sweeps}, force {','.join(f'{v:g}' for v in c.force)}, "
        f"torque {','.join(f'{v:g}' for v in c.torque)}"
    )
    case = app.rank0(lambda: case_record(c, app.opts.getAll(), shapes))
    with contextlib.ExitStack() as stack:
        problem, rows = _open_samples(app, out, path, header, case, stack) if app.rank == 0 else (None, [])
        problem, rows = app.comm.bcast((problem, rows))
        if problem:
            raise UserError(problem)
        return _sweep_and_write(
            app, sampler, signals, phis, Ms, seeds, shapes, rows, out, path, header, case, mix
        )


def _append(path, row, header, case):
    try:
        se.append_sample(path, row, header, case)
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: {getattr(exc, 'strerror', None) or exc}; the row was not written") from None


def _sweep_and_write(app, sampler, signals, phis, Ms, seeds, shapes, rows, out, path, header, case, mix):
    """Solve the configurations not in `rows`, append each to samples.csv, write the tables."""
    from mpi4py import MPI

    done = {(r["phi"], r["M"], r["seed"]) for r in rows}
    # seed-major order: an interrupted sweep has its first seeds at every (phi, M)
    todo = [(phi, M, s) for s in seeds for phi in phis for M in Ms if (phi, M, s) not in done]
    _log.info(
        f"# pyrmb sample: {mix}, phi {phis}, M {Ms}, seeds {seeds[0]}..{seeds[-1]} ({len(seeds)}); "
        f"{len(todo)} configurations to solve, {len(done)} already in {path}; {app.size} rank(s)"
    )
    _log.info(
        f"# {'phi':>6s} {'M':>5s} {'seed':>5s} {'L':>8s} {'U/U0':>9s} {'U/U_St':>9s} {'its':>4s} {'s':>6s}  done  ETA"
    )
    wall, stopped_at, received = 0.0, None, 0
    for k, (phi, M, s) in enumerate(todo, 1):
        # a signal that reached any rank stops every rank before the same configuration
        received = app.comm.allreduce(int(signals.received or 0), op=MPI.MAX)
        if received:
            stopped_at = k - 1
            break
        try:
            r = sampler.sample(phi, M, s).as_dict()
        except PackingError as exc:
            raise UserError(f"-rmb_sample_phi {exc}") from None
        app.rank0(lambda: _append(path, r, header, case), broadcast=False)
        rows.append(r)
        wall += r["seconds"]
        _log.info(
            f"  {phi:6.3f} {M:5d} {s:5d} {r['L']:8.4f} {r['U_over_U0']:9.5f} {r['U_over_USt']:9.5f} "
            f"{r['iterations']:4d} {r['seconds']:6.1f}  {k}/{len(todo)}  {wall / k * (len(todo) - k) / 60:.1f} min"
        )
    sampler.destroy()
    wanted = set(phis), set(Ms), set(seeds)
    rows = [r for r in rows if r["phi"] in wanted[0] and r["M"] in wanted[1] and r["seed"] in wanted[2]]
    kind = shapes[0].kind
    summary = se.summarise(rows, kind)
    extra = se.extrapolate(summary, kind)
    if app.rank == 0:
        se.write_table(os.path.join(out, "summary.csv"), se.SUMMARY_FIELDS, summary, header)
        se.write_table(os.path.join(out, "extrapolation.csv"), se.EXTRAPOLATION_FIELDS, extra, header)
    _print_tables(app, summary, extra, out)
    if stopped_at is not None:
        phi, M, s = todo[stopped_at]
        _log.info(
            f"pyrmb sample: interrupted by signal {received} after {stopped_at} of {len(todo)} "
            f"configurations to solve (next: phi {phi:g}, M {M}, seed {s}); {len(rows)} of the sweep's "
            f"{len(phis) * len(Ms) * len(seeds)} rows are in {path} and the tables; repeat the same "
            "command to continue"
        )
        app.comm.Barrier()
        raise SystemExit(EXIT_INTERRUPTED)
    return 0


def _pm(v, e, w=8):
    return f"{v:{w}.4f} +- {e:.4f}" if np.isfinite(e) else f"{v:{w}.4f} +- {'nan':>6s}"


def _print_tables(app, summary, extra, out):
    _log.info(
        "# static ensembles (U over U0: same box; over U_St: free space; theories over U_St, "
        "'box' = minus 1.76 (phi/M)^(1/3))"
    )
    _log.info(
        f"# {'phi':>6s} {'M':>5s} {'seeds':>5s} {'U/U0':>18s} {'U/U_St':>18s} {'Batchelor':>9s} "
        f"{'H-I':>7s} {'R-Z':>7s} {'Bat.box':>8s} {'H-I box':>8s}"
    )
    for s in summary:
        _log.info(
            f"  {s['phi']:6.3f} {s['M']:5d} {s['seeds']:5d} {_pm(s['U_over_U0'], s['U_over_U0_err'])} "
            f"{_pm(s['U_over_USt'], s['U_over_USt_err'])} {s['batchelor']:9.4f} {s['hayakawa_ichiki']:7.4f} "
            f"{s['richardson_zaki']:7.4f} {s['batchelor_box']:8.4f} {s['hayakawa_ichiki_box']:8.4f}"
        )
    if extra:
        _log.info("# M -> infinity, linear in M^(-1/3)")
        _log.info(
            f"# {'phi':>6s} {'M':>12s} {'U/U0 inf':>18s} {'U/U_St inf':>18s} {'slope U_St':>18s} "
            f"{'theory':>7s} {'Batchelor':>9s} {'H-I':>7s} {'R-Z':>7s}"
        )
        for e in extra:
            _log.info(
                f"  {e['phi']:6.3f} {e['M_values']:>12s} {_pm(e['U_over_U0_inf'], e['U_over_U0_inf_err'])} "
                f"{_pm(e['U_over_USt_inf'], e['U_over_USt_inf_err'])} {_pm(e['slope_USt'], e['slope_USt_err'])} "
                f"{e['slope_theory']:7.3f} {e['batchelor']:9.4f} {e['hayakawa_ichiki']:7.4f} {e['richardson_zaki']:7.4f}"
            )
    _log.info(f"# wrote {out}/samples.csv, summary.csv, extrapolation.csv")
