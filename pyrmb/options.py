"""Every -rmb_* option, declared once, its value parsing, and the frozen Config it is read into.

The PETSc options database is the single source: options files (``-options_file``), the
command line and the environment (``PETSC_OPTIONS``) are layered by PETSc itself.  Solver knobs
live under PETSc's own prefixes: ``-mob_`` (mobility KSP/PC) and the time stepper's
(``pyrmb.dynamics.simulation.TS_PREFIX``).

:class:`Option` is one row of the table :data:`OPTIONS`; :func:`parse_value` turns the string
PETSc holds into the value of the option's kind; :func:`read_config` reads every -rmb_* value
into a frozen :class:`Config`.  Unknown ``-rmb_*`` names and values out of range raise
UserError naming the option, with the spelling hint of :func:`suggestion`.  The options as
text (the run's options string, options files, option words and number lists) are
:mod:`pyrmb.option_text`.
"""

from dataclasses import dataclass
import difflib
import math

from pyrmb.errors import UserError
from pyrmb.solve.guess import GUESS_ORDER, MAX_ORDER
from pyrmb.bodies.packing import PHI_MAX  # the volume fractions the Monte Carlo makes: (0, PHI_MAX]

__all__ = [
    "OPTIONS",
    "Option",
    "Config",
    "parse_value",
    "suggestion",
    "read_config",
    "help_table",
    "PHYSICS_OPTIONS",
    "restart_changes",
]


@dataclass(frozen=True)
class Option:
    """One declared -rmb_* option: name, kind, default, help text, choices and range check."""

    name: str  # without the leading '-rmb_'
    kind: str  # 'int' | 'real' | 'bool' | 'str' | 'choice' | 'vec3'
    default: object
    help: str
    choices: tuple = ()
    check: object = None  # callable(value) -> error string or None


def parse_value(opt, raw):
    """The value of option `opt` from its string `raw`.

    Parameters
    ----------
    opt : Option
    raw : str
        The value string as PETSc holds it ('' for a flag given without a value).

    Returns
    -------
    bool, int, float, str or tuple of 3 float
        By ``opt.kind``: 'bool', 'int', 'real' (finite), 'str', 'choice' (one of
        ``opt.choices``), 'vec3' (x,y,z, finite).

    Raises
    ------
    UserError
        A string that is not a value of the kind, naming the flag.
    """
    flag = "-rmb_" + opt.name
    if opt.kind == "bool":
        v = raw.strip().lower()
        if v in ("", "1", "true", "yes", "on"):
            return True
        if v in ("0", "false", "no", "off"):
            return False
        raise UserError(f"{flag} {raw}: not a boolean (use true/false)")
    if opt.kind == "int":
        try:
            return int(raw)
        except ValueError:
            raise UserError(f"{flag} {raw}: not an integer")
    if opt.kind == "real":
        try:
            v = float(raw)
        except ValueError:
            raise UserError(f"{flag} {raw}: not a number")
        if not math.isfinite(v):
            raise UserError(f"{flag} {raw}: not a finite number")
        return v
    if opt.kind == "vec3":
        try:
            v = tuple(float(x) for x in raw.replace(" ", "").split(","))
        except ValueError:
            v = ()
        if len(v) != 3:
            raise UserError(f"{flag} {raw}: expected three numbers x,y,z")
        if not all(math.isfinite(x) for x in v):
            raise UserError(f"{flag} {raw}: not three finite numbers")
        return v
    if opt.kind == "choice":
        if raw not in opt.choices:
            raise UserError(f"{flag} {raw}: allowed values are {', '.join(opt.choices)}")
        return raw
    return raw


def suggestion(name, candidates):
    """' (did you mean -X?)' for the closest of `candidates` (names without '-'), or ''."""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.75)
    return f" (did you mean -{close[0]}?)" if close else ""


def _positive(v):
    return None if v > 0 else "must be > 0"


def _nonneg(v):
    return None if v >= 0 else "must be >= 0"


#: Largest -rmb_ewald_tol: the range of pyrmb.mobility.periodic.parameters.TOL_MAX, whose check the
#: library makes; the option table checks the value up front without importing the periodic
#: package (which needs MPI; campaign reads the table without it).  tests/dynamics/test_system.py checks
#: that the two agree.
EWALD_TOL_MAX = 0.1


def _ewald_tol(v):
    return None if 0 < v <= EWALD_TOL_MAX else f"allowed range is (0, {EWALD_TOL_MAX:g}]"


def _guess_order(v):
    return None if 0 <= v <= MAX_ORDER else f"allowed range is 0 to {MAX_ORDER}"


def _phi(v):
    return None if 0 <= v <= PHI_MAX else f"allowed range is (0, {PHI_MAX}] (0 = take L from -rmb_L)"


OPTIONS = [
    # --- bodies and configuration
    Option(
        "config",
        "str",
        "",
        "configuration file: text (shape x y z qw qx qy qz per line) or "
        "a pyrmb trajectory/checkpoint .h5 (last frame)",
    ),
    Option("frame", "int", -1, "frame of an .h5 configuration to use (-1 = last)"),
    Option("shapes", "str", "sphere42:125", "species and counts for init/run, e.g. sphere42:75,cube125:75"),
    Option(
        "blob_radius",
        "real",
        0.0,
        "blob radius for vertex-file shapes (0 = s/2 from the file)",
        check=_nonneg,
    ),
    Option("eta", "real", 1.0, "fluid viscosity", check=_positive),
    Option("force", "vec3", (0.0, 0.0, -1.0), "external force on every body, fx,fy,fz"),
    Option(
        "force_per",
        "choice",
        "body",
        "what -rmb_force acts on: 'body' (the paper's f = 1 per "
        "particle) or 'blob' (RigidMultiblobsWall's g * blob_mass on every blob: a body of n "
        "blobs carries n x -rmb_force); docs/reproduction.md#which-reading-of-psi0-b-and-f",
        choices=("body", "blob"),
    ),
    Option("torque", "vec3", (0.0, 0.0, 0.0), "external torque on every body, tx,ty,tz"),
    Option(
        "allow_overlaps",
        "bool",
        False,
        "accept a configuration whose bodies overlap (judged by "
        "the Monte Carlo hard-particle geometry); a warning names the pairs",
    ),
    # --- box and mobility
    Option("mobility", "choice", "periodic", "blob mobility backend", choices=("free", "periodic")),
    Option("L", "real", 0.0, "periodic box side (0 = from -rmb_phi and the bodies)", check=_nonneg),
    Option("phi", "real", 0.0, "volume fraction M V / L^3 (sets L when -rmb_L is 0)", check=_phi),
    Option("ewald_tol", "real", 1e-6, "relative L2 tolerance of the periodic product M F", check=_ewald_tol),
    Option("ewald_window", "choice", "gaussian", "Ewald spreading window", choices=("gaussian", "es")),
    Option("ewald_xi", "real", 0.0, "Ewald splitting parameter (0 = automatic)", check=_nonneg),
    Option("ewald_tune", "bool", False, "time a few xi at fixed tolerance and keep the fastest"),
    Option("ewald_view", "bool", False, "print the chosen Ewald parameters and cost split"),
    # --- output format of 'solve' and 'tune'
    Option(
        "format",
        "choice",
        "table",
        "output of 'solve' (table|json) and 'tune' (table|json|csv)",
        choices=("table", "json", "csv"),
    ),
    # --- mobility solver: preconditioner reuse
    # (the TS had the prefix rmb_ before dyn_: its -rmb_ts_* names are refused, RENAMED_SUBPREFIXES)
    Option(
        "reuse_pc_tol",
        "real",
        0.0,
        "keep a body's preconditioner rotation until the body has "
        "turned by more than this angle (radians) since its refresh; 0 = refresh at every "
        "configuration",
        check=_nonneg,
    ),
    # --- tune: solver-option experiments
    Option(
        "tune_presets",
        "str",
        "",
        "tune: comma-separated presets (names in solvers/ or paths); empty = every solvers/*.opts",
    ),
    Option(
        "tune_repeats",
        "int",
        3,
        "tune: timed solves per preset, after one untimed warm-up solve "
        "(0 = a single solve, timed with its first-solve costs)",
        check=_nonneg,
    ),
    Option(
        "tune_sweep",
        "str",
        "",
        "tune: KEY=v1,v2,... sweeps a -mob_* PETSc option (e.g. "
        "mob_ksp_gmres_restart=30,60,120) or rmb_ewald_tol / rmb_ewald_xi on the first preset",
    ),
    Option(
        "tune_step",
        "real",
        0.05,
        "tune: time-step experiment (warm start, preconditioner reuse): "
        "move the bodies along their velocities so that the fastest moves this far (units of R); "
        "0 = skip",
        check=_nonneg,
    ),
    # --- run: forces
    Option("psi0", "real", 0.011, "steric repulsion strength psi0 (paper table 1)", check=_nonneg),
    Option("steric_b", "real", 0.1, "steric decay length b in units of the blob radius a", check=_positive),
    # --- run: initial configuration
    Option("seed", "int", 1, "random seed of the initial configuration", check=_nonneg),
    Option(
        "mc_sweeps", "int", 200, "Monte Carlo sweeps to equilibrate the initial configuration", check=_nonneg
    ),
    # --- run: time stepping
    Option("dt", "real", 0.05, "time step in units of t_s = R/U0", check=_positive),
    Option("t_end", "real", 0.0, "final time in units of t_s (0 = use -rmb_steps)", check=_nonneg),
    Option("steps", "int", 20, "number of steps (when -rmb_t_end is 0)", check=_nonneg),
    Option(
        "integrator",
        "choice",
        "rk2a",
        "time stepper: rk2a (PETSc rk 2a, Heun: two solves per step) or ab2 (Adams-Bashforth 2, "
        "one solve per step; docs/numerics.md#time-stepping); -dyn_ts_* options override it",
        choices=("rk2a", "ab2"),
    ),
    Option(
        "guess_order",
        "int",
        GUESS_ORDER,
        "initial guess of each mobility solve: the solutions of the last K+1 solve times "
        "extrapolated to its time, degree K (0 = the last solution; docs/numerics.md#initial-guess)",
        check=_guess_order,
    ),
    # --- run: output
    Option("output", "str", "out/run", "output folder of a run"),
    Option("frame_every", "int", 1, "write a trajectory frame every N steps", check=_positive),
    Option("checkpoint_every", "int", 50, "write a checkpoint every K steps", check=_positive),
    Option(
        "checkpoint_minutes", "real", 10.0, "also checkpoint every T minutes of wall time", check=_positive
    ),
    Option("restart", "bool", False, "continue the run in -rmb_output from its newest checkpoint"),
    Option("progress_every", "int", 10, "print a progress line every N steps", check=_positive),
    Option("quiet", "bool", False, "no progress lines"),
    Option("plots", "bool", True, "main job: draw the plots"),
    # --- campaign: many runs (python -m pyrmb campaign CASE.opts ...; docs/campaigns.md)
    Option(
        "campaign_phi",
        "str",
        "",
        "campaign: volume fractions, e.g. 0.1,0.24,0.36 (empty = each case's -rmb_phi)",
    ),
    Option(
        "campaign_seeds",
        "str",
        "",
        "campaign: seeds, a list 1,2,5 or an inclusive range 1:15 (or 1:15:2); empty = each case's -rmb_seed",
    ),
    Option(
        "campaign_jobs",
        "int",
        0,
        "campaign: runs at once (0 = cores / ranks locally; on "
        "SLURM > 0 throttles the array to this many tasks)",
        check=_nonneg,
    ),
    Option("campaign_ranks", "int", 1, "campaign: MPI ranks per run", check=_positive),
    Option("campaign_oversubscribe", "bool", False, "campaign: allow more ranks in total than cores"),
    Option(
        "campaign_launcher",
        "str",
        "mpirun --bind-to none",
        "campaign: MPI launcher of runs with more than one rank (words; '-n P' is appended)",
    ),
    Option(
        "campaign_retries",
        "int",
        2,
        "campaign: failed attempts a run may have beyond its first (counted over all invocations)",
        check=_nonneg,
    ),
    Option(
        "campaign_slurm",
        "str",
        "",
        "campaign: write this SLURM job-array script instead of running (one array task per run)",
    ),
    Option(
        "campaign_submit",
        "bool",
        False,
        "campaign: write the SLURM script (-rmb_campaign_slurm, default DIR/campaign.sh), submit it "
        "with sbatch and record the job id in campaign.json",
    ),
    Option(
        "campaign_srun",
        "str",
        "",
        "campaign: words that start a run's ranks in a SLURM task (empty = srun, with "
        "SLURM_MPI_TYPE=pmix when srun --mpi=list offers it; e.g. 'srun --mpi=pmi2')",
    ),
    Option("campaign_time", "str", "24:00:00", "campaign: SLURM wall-time limit of one array task"),
    Option(
        "campaign_signal",
        "int",
        300,
        "campaign: SIGTERM this many seconds before the SLURM time limit (each run checkpoints)",
        check=_positive,
    ),
    Option(
        "campaign_task",
        "int",
        -1,
        "campaign: carry out run number N of -rmb_output's campaign.json (the command of a SLURM array task)",
    ),
    Option("campaign_status", "bool", False, "campaign: print every run's status and exit"),
    # --- sample: static ensembles
    Option("sample_phi", "str", "0.1", f"sample: volume fractions, comma-separated, each in (0, {PHI_MAX}]"),
    Option("sample_seeds", "str", "1:5", "sample: Monte Carlo seeds, a range first:last or a list a,b,c"),
    Option(
        "sample_M",
        "str",
        "",
        "sample: body numbers M, comma-separated (species in the "
        "proportions of -rmb_shapes); empty = the counts of -rmb_shapes",
    ),
    Option(
        "sample_output",
        "str",
        "out/sample",
        "sample: output folder (samples.csv is appended and a re-invocation skips its rows)",
    ),
]
_BY_NAME = {o.name: o for o in OPTIONS}
#: Names under -rmb_ of the TS before it had its own prefix (dyn_, dynamics.simulation.TS_PREFIX;
#: docs/usage.md#options): refused, naming the replacement.  No PETSc object reads -rmb_* names.
RENAMED_SUBPREFIXES = {"ts_": "dyn_ts_"}


Config = dataclass(frozen=True)(
    type(
        "Config",
        (),
        {
            "__annotations__": {o.name: object for o in OPTIONS},
            **{o.name: o.default for o in OPTIONS},
            "__doc__": "Frozen values of every -rmb_* option (see pyrmb.options.OPTIONS).",
        },
    )
)


def read_config(all_options):
    """Config from a dict {name: value-string} (PETSc.Options().getAll()), with checks."""
    values = {}
    for key, raw in all_options.items():
        if not key.startswith("rmb_"):
            continue
        name = key[4:]
        for sub, new in RENAMED_SUBPREFIXES.items():
            if name.startswith(sub):
                raise UserError(f"-{key}: the TS options are -{new}* now: give -{new}{name[len(sub) :]}")
        opt = _BY_NAME.get(name)
        if opt is None:
            hint = suggestion(key, ["rmb_" + n for n in _BY_NAME])
            raise UserError(f"unknown option -{key}{hint}; -help lists the -rmb_* options")
        v = parse_value(opt, "" if raw is None else str(raw))
        if opt.check is not None:
            msg = opt.check(v)
            if msg:
                raise UserError(f"-rmb_{name} {raw}: {msg}")
        values[name] = v
    return Config(**values)


def help_table():
    """The table printed by -help."""
    lines = [
        "pyrmb options (all are PETSc options; also -mob_* for the mobility KSP/PC and -dyn_ts_* for the TS):"
    ]
    for o in OPTIONS:
        d = ",".join(str(x) for x in o.default) if o.kind == "vec3" else o.default
        extra = f" [{'|'.join(o.choices)}]" if o.choices else ""
        lines.append(f"  -rmb_{o.name:<20s} {o.kind:<6s} default {str(d)!r:<16s} {o.help}{extra}")
    from pyrmb.solve.preconditioners import help_lines

    return "\n".join(lines + help_lines())


#: Options that define the physics (and identity) of a run: a restart that changes one of them
#: is refused, since the trajectory's attributes and frames would no longer describe one run.
#: Every other option (dt, TS type, tolerances, output cadence, run length) only changes the
#: numerics, and a restart records its changes as a segment (docs/formats.md).
PHYSICS_OPTIONS = (
    "shapes",
    "blob_radius",
    "eta",
    "force",
    "force_per",
    "torque",
    "mobility",
    "L",
    "phi",
    "psi0",
    "steric_b",
    "seed",
    "mc_sweeps",
    "config",
    "frame",
    "allow_overlaps",
)
#: Options that say how a run is invoked, not what it computes: never a restart change.
INVOCATION_OPTIONS = (
    "rmb_restart",
    "rmb_output",
    "rmb_quiet",
    "rmb_progress_every",
    "rmb_plots",
    "options_left",
    "help",
    "log_view",
)


def _values(options):
    """Parsed -rmb_* values (with defaults) and raw PETSc values of an options dict."""
    rmb = {}
    for o in OPTIONS:
        raw = options.get("rmb_" + o.name)
        try:
            rmb["rmb_" + o.name] = o.default if raw is None else parse_value(o, str(raw))
        except UserError:
            rmb["rmb_" + o.name] = raw
    other = {k: str(v or "") for k, v in options.items() if not (k.startswith("rmb_") and k[4:] in _BY_NAME)}
    return rmb, other


def restart_changes(old, new):
    """Compare the options of a checkpoint with those of a restart.

    old, new : dict {name: value string} (names without '-').
    Returns (physics, numerics): lists of (flag, old value, new value); physics changes are
    those of PHYSICS_OPTIONS, numerics every other change except INVOCATION_OPTIONS.
    """
    (ro, po), (rn, pn) = _values(old), _values(new)
    physics, numerics = [], []
    for k in ro:
        if ro[k] != rn[k] and k not in INVOCATION_OPTIONS:
            (physics if k[4:] in PHYSICS_OPTIONS else numerics).append((f"-{k}", _show(ro[k]), _show(rn[k])))
    for k in sorted(set(po) | set(pn)):
        if po.get(k) != pn.get(k) and k not in INVOCATION_OPTIONS:
            numerics.append((f"-{k}", po.get(k, "(unset)"), pn.get(k, "(unset)")))
    return physics, numerics


def _show(v):
    if isinstance(v, tuple):
        return ",".join(f"{x:g}" for x in v)
    return f"{v:g}" if isinstance(v, float) else str(v)
