"""The run folder: its preparation, the checks of a restart, the options it records.

What ``python -m pyrmb run`` and the Python API (``pyrmb.io.Trajectory``) do with a run folder
before the time loop (docs/formats.md#run-segments-reference-speeds-and-restart-rules):

- ``prepare_output``: the folder made writable, the run it holds set aside, refused or loaded
  for a restart (rank 0);
- ``kept_numerics``, ``check_restart_options``: what a restart keeps from its checkpoint and
  which of its options it may change (the TS's options of checkpoints written when the TS
  prefix was ``rmb_`` are compared under their current names, ``current_names``);
- ``run_options``: the options a run records (with the TS defaults set in code);
- ``failure_message``: the error line of a failed write.

Library code: the errors are ``UserError`` lines that name the command line's flags, which are
also the names a run folder records.
"""

import atexit
import os
import warnings

from pyrmb import io as rmbio
from pyrmb.errors import UserError, WriteError, writing
from pyrmb.option_text import parse_options_string
from pyrmb.options import RENAMED_SUBPREFIXES, restart_changes

__all__ = [
    "KEPT_NUMERICS",
    "current_names",
    "kept_numerics",
    "run_options",
    "check_restart_options",
    "failure_message",
    "make_output_folder",
    "prepare_output",
]


def current_names(options):
    """Options recorded by a run folder, each under its name of today.

    The TS's options of checkpoints written before the TS had its own prefix
    (dynamics.simulation.TS_PREFIX) are recorded as ``rmb_ts_*``: renamed by the one table of
    renamed names, ``options.RENAMED_SUBPREFIXES``, that also refuses them as given options.

    Parameters
    ----------
    options : dict
        {name: value} of a recorded options string (names without '-').

    Returns
    -------
    dict
        The same options, each ``rmb_<old>X`` of the table renamed ``<new>X``.
    """
    out = {}
    for k, v in options.items():
        for old, new in RENAMED_SUBPREFIXES.items():
            if k.startswith("rmb_" + old):
                k = new + k[len("rmb_" + old) :]
                break
        out[k] = v
    return out


#: Numerics a restart keeps from its checkpoint unless the options give them, with the value
#: that a checkpoint which does not name them ran with (the defaults when it was written):
#: their defaults may change, a run's statistics must not (docs/formats.md#run-segments-reference-speeds-and-restart-rules).
KEPT_NUMERICS = {"integrator": "rk2a", "ewald_window": "gaussian"}


def kept_numerics(restart, given, config):
    """The integrator and window of a checkpoint that a restart keeps.

    Parameters
    ----------
    restart : dict
        The checkpoint (its ``options`` string).
    given : dict
        {name: value} of the options given to the restart.
    config : Config
        The restart's options.

    Returns
    -------
    dict
        {name: value} of each of ``KEPT_NUMERICS`` not given to the restart whose checkpoint
        value (or, unnamed there, its ``KEPT_NUMERICS`` value) differs from ``config``.
    """
    old = parse_options_string(restart["options"])
    kept = {}
    for name, unnamed in KEPT_NUMERICS.items():
        if "rmb_" + name in given:
            continue
        value = old.get("rmb_" + name, unnamed)
        if value != getattr(config, name):
            kept[name] = value
    return kept


def run_options(given, config, ts_options):
    """The run's options as its files record them.

    The options given, the TS defaults of the integrator (simulation.ts_defaults, set on the
    TS in code) that were not, and the integrator and window the run uses (``KEPT_NUMERICS``),
    named even when they were not given, so that the record does not depend on the defaults.

    Parameters
    ----------
    given : dict
        {name: value} of the PETSc options database (names without '-').
    config : Config
        The run's options (for a restart, with what it keeps from its checkpoint).
    ts_options : dict
        The TS defaults under the TS's prefix (``simulation.ts_options``).

    Returns
    -------
    dict
        {name: value}, the TS defaults under the prefix of the run's TS.
    """
    kept = {"rmb_" + name: str(getattr(config, name)) for name in KEPT_NUMERICS}
    return {**ts_options, **given, **kept}


def failure_message(failure):
    """The error line of a failed write (observers.WriteFailure), with the step to continue from."""
    last = (
        f"the last good checkpoint is at step {failure.last_checkpoint} (continue with "
        "-rmb_restart once the cause is fixed)"
        if failure.last_checkpoint is not None
        else "no checkpoint was written"
    )
    return f"{failure.error}; {last}"


def make_output_folder(out):
    """Create the run folder `out` and check that a file can be written there (rank 0).

    The folders this creates are removed again at the exit of the process if they are still
    empty then: a run whose input checks fail leaves nothing behind.

    Parameters
    ----------
    out : str
        -rmb_output.

    Raises
    ------
    UserError
        ``cannot write PATH: REASON (-rmb_output)``.
    """
    missing, above = [], os.path.abspath(out)
    while not os.path.lexists(above):
        missing.append(above)
        above = os.path.dirname(above)
    probe = os.path.join(out, ".pyrmb_write_test")
    try:
        os.makedirs(out, exist_ok=True)
        if missing:
            atexit.register(_remove_if_empty, missing)
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as exc:
        err = WriteError(getattr(exc, "filename", None) or out, exc)
        raise UserError(f"{err} (-rmb_output)") from None


def _remove_if_empty(folders):
    """Remove the folders (innermost first) while they are empty."""
    for folder in folders:
        try:
            os.rmdir(folder)
        except OSError:  # not empty (the run wrote into it), or gone
            return


def prepare_output(out, restart):
    """Check the run folder before a run (rank 0).

    Check the run folder (rank 0).  Returns the checkpoint to continue (restart), None (a
    fresh run in a folder without run files) or {'note': ...} (a fresh run replacing the files
    of a run that has no loadable checkpoint).  UserError if the folder cannot be written, or
    holds a run that a fresh start would overwrite, or a restart finds nothing to continue.
    """
    if restart and not os.path.isdir(out):
        raise UserError(f"-rmb_restart: -rmb_output {out} is no folder, so there is no run to continue")
    make_output_folder(out)
    files = rmbio.run_files(out)
    if restart:
        try:
            ck = rmbio.load_checkpoint(out)
        except UserError as exc:
            if not files:
                raise
            raise UserError(
                f"{exc}; run without -rmb_restart to start afresh (the files "
                f"{', '.join(files)} are then kept as *{rmbio.PARTIAL}<k>)"
            ) from None
        try:
            rmbio.check_continuable(
                os.path.join(out, rmbio.TRAJECTORY_NAME), ck["frames_written"], ck["step"]
            )
        except UserError as exc:
            raise UserError(
                f"-rmb_restart: cannot continue the trajectory of the checkpoint at step {ck['step']} "
                f"({exc}); nothing was written: the folder is kept as it is, start afresh in "
                "another folder"
            ) from None
        return ck
    if not files:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ck = rmbio.load_checkpoint(out)
    except UserError as exc:
        with writing(out):
            k = rmbio.set_aside(out, files)
        return {
            "note": f"-rmb_output {out}: the run there has no loadable checkpoint ({exc}); "
            f"starting afresh, its files {', '.join(files)} kept as *{rmbio.PARTIAL}{k}"
        }
    raise UserError(
        f"-rmb_output {out}: holds a run already ({', '.join(files)}; last checkpoint "
        f"at step {ck['step']}): continue it with -rmb_restart, or choose another "
        "folder; nothing was overwritten"
    )


def check_restart_options(restart, options):
    """The numerics options a restart changes.

    {flag: [old, new]} of the numerics options a restart changes; UserError naming every
    changed physics option with its old and new value.  The checkpoint's TS options are
    compared under their current names (``current_names``: a checkpoint of the ``rmb_`` TS
    prefix continues as it is).
    """
    old = current_names(parse_options_string(restart["options"]))
    physics, numerics = restart_changes(old, options)
    if physics:
        raise UserError(
            "-rmb_restart: these options change the physics of the run in "
            f"{os.path.dirname(restart['path'])}: "
            + "; ".join(f"{k} {a} in the checkpoint, {b} now" for k, a, b in physics)
            + " (start a new run to change them)"
        )
    return {k: [a, b] for k, a, b in numerics}
