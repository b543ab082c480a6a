"""The expansion of a campaign: case options files x volume fractions x seeds -> runs.

    python -m pyrmb campaign CASE.opts [CASE.opts ...] [options] -rmb_output DIR

Each leading options file is one case, named after the file (``runs/spheres.opts`` ->
``spheres``).  The options after them apply to every case, later ones overriding earlier ones as
in PETSc (``-options_file`` among them is read in place).  Run ``(case, phi, seed)`` is an
ordinary run in ``DIR/<case>/phi<phi>_seed<seed>/``, started with the case's options followed by
the common ones and ``-rmb_phi phi -rmb_seed seed -rmb_output FOLDER``.

The options are read here without PETSc, with its options-file rules: ``#`` starts a comment,
``-name`` takes the next word as its value unless that word is itself an option name
(:func:`pyrmb.option_text.is_petsc_key`, PETSc's rule: ``-1,2``, ``-.5`` and ``-inf`` are
values), so every word means here what it means to the runs' PETSc.  Every case's merged
``-rmb_*`` options are checked by :func:`pyrmb.options.read_config`, so an unknown or misspelt
option is an error naming it before any run starts.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

from pyrmb import option_text
from pyrmb.errors import UserError
from pyrmb.options import read_config
from pyrmb.bodies.packing import PHI_MAX  # largest volume fraction the Monte Carlo makes

__all__ = [
    "Case",
    "Run",
    "Plan",
    "Invocation",
    "parse_options",
    "read_options_file",
    "parse_command_line",
    "parse_phi_list",
    "parse_seeds",
    "build_plan",
    "run_folder",
    "total_steps",
]

CAMPAIGN_PREFIX = "rmb_campaign_"
#: Options the campaign sets itself for every run (never passed on from the cases).
RUN_CONTROLLED = ("rmb_output", "rmb_restart", "rmb_phi", "rmb_seed", "options_file", "help", "h")
#: Nesting depth of -options_file inside options files beyond which a cycle is assumed.
MAX_INCLUDE_DEPTH = 10
_CASE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


def parse_options(words, source="the command line", depth=0) -> list:
    """PETSc-style words -> [(name without '-', value or None)], ``-options_file`` expanded."""
    out = []
    i = 0
    while i < len(words):
        w = words[i]
        if not option_text.is_petsc_key(w):
            follows = f" after the value of -{out[-1][0]}" if out and out[-1][1] is not None else ""
            raise UserError(
                f"{source}: '{w}'{follows} is not an option (an option is '-' and a letter, "
                "then letters, digits or '_'; a list of values is one word, e.g. 1,2,5)"
            )
        value = None
        if i + 1 < len(words) and not option_text.is_petsc_key(words[i + 1]):
            value = words[i + 1]
            i += 1
        i += 1
        name = w[1:]
        if name == "options_file":
            if value is None:
                raise UserError(f"{source}: -options_file needs a file name")
            if depth >= MAX_INCLUDE_DEPTH:
                raise UserError(
                    f"{source}: -options_file {value}: nested more than {MAX_INCLUDE_DEPTH} deep (a cycle?)"
                )
            out += read_options_file(value, depth + 1)
            continue
        out.append((name, value))
    return out


def read_options_file(path, depth=0) -> list:
    """The options of a PETSc options file (see :func:`parse_options`)."""
    try:
        Path(path).stat()
    except OSError as e:
        raise UserError(f"{path}: cannot read the options file ({e.strerror})") from None
    words = []  # the one reader of options files: line by line as PETSc reads them
    for _, name, value in option_text.read_options_file(path):
        words += [name] if value is None else [name, value]
    return parse_options(words, source=str(path), depth=depth)


def _merge(pairs) -> dict:
    """Later options override earlier ones (names compare without case, as in PETSc)."""
    merged: dict[str, tuple] = {}
    for name, value in pairs:
        merged[name.lower()] = (name, value)
    return {name: value for name, value in merged.values()}


def parse_phi_list(text: str) -> list:
    """Parse ``-rmb_campaign_phi``: ``0.1,0.24`` -> [0.1, 0.24].

    Parameters
    ----------
    text : str
        Volume fractions separated by commas, each in (0, ``PHI_MAX``], none twice.

    Returns
    -------
    list of float
        The volume fractions in the order given.

    Raises
    ------
    UserError
        Naming the flag and the item, for the rules of :func:`pyrmb.option_text.parse_phi_list`.
    """
    try:
        return option_text.parse_phi_list(text, PHI_MAX)
    except ValueError as e:
        raise UserError(f"-rmb_campaign_phi {text}: {e}") from None


def parse_seeds(text: str) -> list:
    """Parse ``-rmb_campaign_seeds``: ``1:15`` (inclusive), ``1:15:2``, ``1,2,5`` or ``1:3,7``.

    Parameters
    ----------
    text : str
        The seed list (:func:`pyrmb.option_text.parse_seeds`); a seed given twice is an error.

    Returns
    -------
    list of int
        The seeds, sorted.

    Raises
    ------
    UserError
        Naming the flag and the item that is wrong.
    """
    try:
        return option_text.parse_seeds(text)
    except ValueError as e:
        raise UserError(f"-rmb_campaign_seeds {text}: {e}") from None


@dataclasses.dataclass(frozen=True)
class Case:
    """One case of a campaign: its name, its case file, its options and its config."""

    name: str
    file: str
    options: tuple  # ((name, value or None), ...) without the campaign-controlled ones
    config: object  # pyrmb.options.Config of the case (first phi and seed)


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a campaign: a case at one phi and one seed."""

    case: str
    phi: float
    seed: int

    @property
    def id(self) -> str:
        return f"{self.case}/{run_folder(self.phi, self.seed)}"


@dataclasses.dataclass(frozen=True)
class Invocation:
    """What the command line says: case files, common options and the campaign settings."""

    case_files: tuple
    common: tuple  # ((name, value), ...) for every run
    settings: object  # Config of the command line alone (the -rmb_campaign_* values)
    given: frozenset  # names of the -rmb_* options given on the command line


@dataclasses.dataclass(frozen=True)
class Plan:
    """The expanded campaign: its cases, the phi and seeds per case, and the runs in launch order."""

    cases: tuple  # (Case, ...)
    phi: dict  # case name -> [phi, ...]
    seeds: dict  # case name -> [seed, ...]
    runs: tuple  # (Run, ...): seed-major, so every (case, phi) gets a seed early
    common: tuple

    def expansion(self) -> dict:
        """The JSON identity of the campaign (compared when a folder is reused)."""
        return {
            "cases": {c.name: {"file": c.file, "options": [list(o) for o in c.options]} for c in self.cases},
            "common": [list(o) for o in self.common],
            "phi": {k: list(v) for k, v in self.phi.items()},
            "seeds": {k: list(v) for k, v in self.seeds.items()},
        }


def run_folder(phi: float, seed: int) -> str:
    """The folder name of the run at `phi` and `seed` within its case folder, e.g. ``phi0.1_seed1``."""
    return f"phi{phi:g}_seed{seed}"


def parse_command_line(argv) -> Invocation:
    """Split ``CASE.opts ... [options]`` and read the command line's own options."""
    argv = list(argv)
    files = []
    while argv and not argv[0].startswith("-"):
        files.append(argv.pop(0))
    common = parse_options(argv)
    merged = _merge(common)
    settings = read_config({k: v for k, v in merged.items() if k.startswith("rmb_")})
    common = tuple(
        (k, v)
        for k, v in merged.items()
        if k.lower() not in RUN_CONTROLLED and not k.lower().startswith(CAMPAIGN_PREFIX)
    )
    given = frozenset(k[4:] for k in merged if k.startswith("rmb_"))
    return Invocation(tuple(files), common, settings, given)


def build_plan(inv: Invocation) -> Plan:
    """The runs of the campaign; UserError for a bad case file, option or value."""
    if not inv.case_files:
        raise UserError(
            "no case: give one or more options files first, one per case, e.g. "
            "python -m pyrmb campaign runs/spheres.opts -rmb_campaign_phi 0.1,0.24 "
            "-rmb_campaign_seeds 1:3 -rmb_output out/campaign"
        )
    s = inv.settings
    for name, example in (("campaign_phi", "0.1,0.24"), ("campaign_seeds", "1:15")):
        if name in inv.given and not getattr(s, name):
            raise UserError(
                f"-rmb_{name} is given without a value; give one (e.g. -rmb_{name} {example}) "
                "or leave the option out to take each case's own"
            )
    phi_all = parse_phi_list(s.campaign_phi) if s.campaign_phi else None
    seeds_all = parse_seeds(s.campaign_seeds) if s.campaign_seeds else None
    cases, phi, seeds = [], {}, {}
    for path in inv.case_files:
        name = Path(path).stem
        if not _CASE_NAME.match(name):
            raise UserError(
                f"{path}: the case name '{name}' (from the file name) may hold only "
                "letters, digits and . _ + -"
            )
        if name in phi:
            raise UserError(f"{path}: a second case named '{name}'; rename one of the files")
        own = read_options_file(path)
        bad = [k for k, _ in own if k.lower().startswith(CAMPAIGN_PREFIX)]
        if bad:
            raise UserError(f"{path}: -{bad[0]} belongs on the campaign command line, not in a case")
        merged = _merge(own + list(inv.common))
        run_opts = tuple(
            (k, v)
            for k, v in merged.items()
            if k.lower() not in RUN_CONTROLLED and not k.lower().startswith(CAMPAIGN_PREFIX)
        )
        cfg_in = {k: v for k, v in merged.items() if k.startswith("rmb_")}
        try:
            cfg = read_config(cfg_in)
        except UserError as e:
            raise UserError(f"case {path}: {e}") from None
        phi[name] = phi_all or [cfg.phi]
        seeds[name] = seeds_all or [cfg.seed]
        if not phi[name][0] > 0 and cfg.L <= 0:
            raise UserError(
                f"case {path}: no volume fraction; give -rmb_campaign_phi (or -rmb_phi in the case)"
            )
        cases.append(Case(name, str(path), run_opts, cfg))
    n_seeds = max(len(v) for v in seeds.values())
    runs = tuple(
        Run(c.name, p, seeds[c.name][k])
        for k in range(n_seeds)
        for c in cases
        if k < len(seeds[c.name])
        for p in phi[c.name]
    )
    return Plan(tuple(cases), phi, seeds, runs, tuple(inv.common))


def total_steps(cfg) -> int:
    """Steps of a run with fixed step dt: ceil(t_end / dt), or -rmb_steps without an end time."""
    if cfg.t_end > 0:
        return max(1, math.ceil(cfg.t_end / cfg.dt - 1e-9))
    return int(cfg.steps)
