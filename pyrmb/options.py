"""Every -rmb_* option, declared once, read once into a frozen Config.

The PETSc options database is the single source: options files (``-options_file``), the
command line and the environment (``PETSC_OPTIONS``) are layered by PETSc itself.  Solver knobs
live under PETSc's own prefixes: ``-mob_`` (mobility KSP/PC) and ``-rmb_ts_`` (time stepper).

Unknown ``-rmb_*`` names (other than ``-rmb_ts_*``, which belong to the PETSc TS) and values out
of range raise UserError naming the option.
"""
from dataclasses import dataclass, fields
import difflib
import math

from .errors import UserError

__all__ = ["OPTIONS", "Config", "read_config", "help_table", "Option"]


@dataclass(frozen=True)
class Option:
    name: str          # without the leading '-rmb_'
    kind: str          # 'int' | 'real' | 'bool' | 'str' | 'choice' | 'vec3'
    default: object
    help: str
    choices: tuple = ()
    check: object = None   # callable(value) -> error string or None


def _positive(v):
    return None if v > 0 else "must be > 0"


def _nonneg(v):
    return None if v >= 0 else "must be >= 0"


def _ewald_tol(v):
    return None if 0 < v <= 0.1 else "allowed range is (0, 0.1]"


def _phi(v):
    return None if 0 <= v <= 0.55 else "allowed range is (0, 0.55] (0 = take L from -rmb_L)"


OPTIONS = [
    # --- bodies and configuration
    Option("config", "str", "", "configuration file: text (shape x y z qw qx qy qz per line) or "
           "a pyrmb trajectory/checkpoint .h5 (last frame)"),
    Option("frame", "int", -1, "frame of an .h5 configuration to use (-1 = last)"),
    Option("shapes", "str", "sphere42:125", "species and counts for init/run, e.g. sphere42:75,cube125:75"),
    Option("blob_radius", "real", 0.0, "blob radius for vertex-file shapes (0 = s/2 from the file)",
           check=_nonneg),
    Option("eta", "real", 1.0, "fluid viscosity", check=_positive),
    Option("force", "vec3", (0.0, 0.0, -1.0), "external force on every body, fx,fy,fz"),
    Option("torque", "vec3", (0.0, 0.0, 0.0), "external torque on every body, tx,ty,tz"),
    # --- box and mobility
    Option("mobility", "choice", "periodic", "blob mobility backend", choices=("free", "periodic")),
    Option("L", "real", 0.0, "periodic box side (0 = from -rmb_phi and the bodies)", check=_nonneg),
    Option("phi", "real", 0.0, "volume fraction M V / L^3 (sets L when -rmb_L is 0)", check=_phi),
    Option("ewald_tol", "real", 1e-6, "relative L2 tolerance of the periodic product M F",
           check=_ewald_tol),
    Option("ewald_xi", "real", 0.0, "Ewald splitting parameter (0 = automatic)", check=_nonneg),
    Option("ewald_tune", "bool", False, "time a few xi at fixed tolerance and keep the fastest"),
    Option("ewald_view", "bool", False, "print the chosen Ewald parameters and cost split"),
    # --- output format of 'solve' and 'tune'
    Option("format", "choice", "table", "output of 'solve' (table|json) and 'tune' (table|json|csv)",
           choices=("table", "json", "csv")),
    # --- mobility solver: preconditioner reuse
    # (not -rmb_pc_*: names under -rmb_pc_ belong to the PETSc PC of the TS prefix rmb_)
    Option("reuse_pc_tol", "real", 0.0, "keep a body's preconditioner rotation until the body has "
           "turned by more than this angle (radians) since its refresh; 0 = refresh at every "
           "configuration", check=_nonneg),
    # --- tune: solver-option experiments
    Option("tune_presets", "str", "", "tune: comma-separated presets (names in solvers/ or paths); "
           "empty = every solvers/*.opts"),
    Option("tune_repeats", "int", 3, "tune: timed solves per preset, after one untimed warm-up solve "
           "(0 = a single solve, timed with its first-solve costs)", check=_nonneg),
    Option("tune_sweep", "str", "", "tune: KEY=v1,v2,... sweeps a -mob_* PETSc option (e.g. "
           "mob_ksp_gmres_restart=30,60,120) or rmb_ewald_tol / rmb_ewald_xi on the first preset"),
    Option("tune_step", "real", 0.05, "tune: time-step experiment (warm start, preconditioner reuse): "
           "move the bodies along their velocities so that the fastest moves this far (units of R); "
           "0 = skip", check=_nonneg),
    # --- run: forces
    Option("psi0", "real", 0.011, "steric repulsion strength psi0 (paper table 1)", check=_nonneg),
    Option("steric_b", "real", 0.1, "steric decay length b in units of the blob radius a",
           check=_positive),
    # --- run: initial configuration
    Option("seed", "int", 1, "random seed of the initial configuration", check=_nonneg),
    Option("mc_sweeps", "int", 200, "Monte Carlo sweeps to equilibrate the initial configuration",
           check=_nonneg),
    # --- run: time stepping
    Option("dt", "real", 0.05, "time step in units of t_s = R/U0", check=_positive),
    Option("t_end", "real", 0.0, "final time in units of t_s (0 = use -rmb_steps)", check=_nonneg),
    Option("steps", "int", 20, "number of steps (when -rmb_t_end is 0)", check=_nonneg),
    # --- run: output
    Option("output", "str", "out/run", "output folder of a run"),
    Option("frame_every", "int", 1, "write a trajectory frame every N steps", check=_positive),
    Option("checkpoint_every", "int", 50, "write a checkpoint every K steps", check=_positive),
    Option("checkpoint_minutes", "real", 10.0, "also checkpoint every T minutes of wall time",
           check=_positive),
    Option("restart", "bool", False, "continue the run in -rmb_output from its newest checkpoint"),
    Option("progress_every", "int", 10, "print a progress line every N steps", check=_positive),
    Option("quiet", "bool", False, "no progress lines"),
    Option("plots", "bool", True, "main job: draw the plots"),
    # --- sample: static ensembles
    Option("sample_phi", "str", "0.1", "sample: volume fractions, comma-separated, each in (0, 0.55]"),
    Option("sample_seeds", "str", "1:5", "sample: Monte Carlo seeds, a range first:last or a list a,b,c"),
    Option("sample_M", "str", "", "sample: body numbers M, comma-separated (species in the "
           "proportions of -rmb_shapes); empty = the counts of -rmb_shapes"),
    Option("sample_output", "str", "out/sample", "sample: output folder (samples.csv is appended "
           "and a re-invocation skips its rows)"),
]
_BY_NAME = {o.name: o for o in OPTIONS}
#: Prefixes under -rmb_ that belong to PETSc objects: the TS uses the options prefix rmb_
#: (the explicit schemes have no SNES/KSP, so -rmb_snes_*, -rmb_ksp_*, -rmb_pc_* are errors).
PETSC_SUBPREFIXES = ("ts_",)


Config = dataclass(frozen=True)(type("Config", (), {
    "__annotations__": {o.name: object for o in OPTIONS},
    **{o.name: o.default for o in OPTIONS},
    "__doc__": "Frozen values of every -rmb_* option (see pyrmb.options.OPTIONS).",
}))


def _parse(opt, raw):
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
        return v
    if opt.kind == "choice":
        if raw not in opt.choices:
            raise UserError(f"{flag} {raw}: allowed values are {', '.join(opt.choices)}")
        return raw
    return raw


def read_config(all_options):
    """Config from a dict {name: value-string} (PETSc.Options().getAll()), with checks."""
    values = {}
    for key, raw in all_options.items():
        if not key.startswith("rmb_"):
            continue
        name = key[4:]
        if name.startswith(PETSC_SUBPREFIXES):
            continue
        opt = _BY_NAME.get(name)
        if opt is None:
            close = difflib.get_close_matches(name, _BY_NAME, n=1)
            hint = f" (did you mean -rmb_{close[0]}?)" if close else ""
            raise UserError(f"unknown option -{key}{hint}; -help lists the -rmb_* options")
        v = _parse(opt, "" if raw is None else str(raw))
        if opt.check is not None:
            msg = opt.check(v)
            if msg:
                raise UserError(f"-rmb_{name} {raw}: {msg}")
        values[name] = v
    return Config(**values)


def help_table():
    """The table printed by -help."""
    lines = ["pyrmb options (all are PETSc options; also -mob_* for the mobility KSP/PC and "
             "-rmb_ts_* for the TS):"]
    for o in OPTIONS:
        d = ",".join(str(x) for x in o.default) if o.kind == "vec3" else o.default
        extra = f" [{'|'.join(o.choices)}]" if o.choices else ""
        lines.append(f"  -rmb_{o.name:<20s} {o.kind:<6s} default {str(d)!r:<16s} {o.help}{extra}")
    return "\n".join(lines)
