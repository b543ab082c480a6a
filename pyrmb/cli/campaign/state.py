"""``DIR/campaign.json``: the expansion of a campaign and the status of each of its runs.

The file is JSON (see docs/campaigns.md)::

    {"format": "pyrmb-campaign", "format_version": 1, "created": ..., "updated": ...,
     "command": [...], "expansion": {"cases": ..., "common": ..., "phi": ..., "seeds": ...},
     "settings": {"jobs": K, "ranks": P, "retries": R, ...},
     "runs": [{"id": "spheres/phi0.1_seed1", "case", "phi", "seed", "folder", "options",
               "steps_total", "t_end", "status": "pending|running|done|failed", "attempts",
               "exit_status", "log", "failures": [{"attempt", "exit_status", "log", "time",
               "message"}], "interrupted", "step", "s_per_step", "wall_seconds", "pid", "host"}]}

Paths (``folder``, ``log``) are relative to DIR.  Every write goes to a temporary file that is
fsynced and renamed over the old one, so a crash leaves either the old or the new file.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
from pathlib import Path

from pyrmb.errors import UserError
from pyrmb.cli.campaign.plan import run_folder, total_steps

__all__ = [
    "STATE_NAME",
    "STATUSES",
    "load_state",
    "save_state",
    "new_state",
    "open_campaign",
    "check_folder",
    "make_folder",
    "session_lock",
    "update_state",
    "counts",
    "status_table",
    "now",
]

STATE_NAME = "campaign.json"
LOCK_NAME = ".campaign.lock"
UPDATE_LOCK_NAME = ".campaign.json.lock"
FORMAT = "pyrmb-campaign"
FORMAT_VERSION = 1
STATUSES = ("pending", "running", "done", "failed")
RUN_KEYS = (
    "id",
    "case",
    "phi",
    "seed",
    "folder",
    "options",
    "steps_total",
    "t_end",
    "status",
    "attempts",
    "exit_status",
    "log",
    "failures",
    "interrupted",
)


#: The JSON types of the keys of a run record (``None`` allowed where listed): a record of other
#: types is a corrupt file, refused when it is loaded rather than a traceback later.
RUN_TYPES = {
    "id": (str,),
    "case": (str,),
    "phi": (int, float),
    "seed": (int,),
    "folder": (str,),
    "options": (list,),
    "steps_total": (int,),
    "t_end": (int, float),
    "status": (str,),
    "attempts": (int,),
    "exit_status": (int, type(None)),
    "log": (str, type(None)),
    "failures": (list,),
    "interrupted": (bool,),
}


def now() -> str:
    """The local time as ISO 8601 text with its UTC offset."""
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def load_state(d) -> dict | None:
    """Read the campaign of a folder.

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder.

    Returns
    -------
    dict or None
        The state, or None if the folder has no campaign.json.

    Raises
    ------
    UserError
        If campaign.json is corrupt.
    """
    path = Path(d) / STATE_NAME
    if not path.exists():
        return None
    what = "nothing was changed: repair it or move it away"
    try:
        state = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: unreadable campaign file ({e}); {what}") from None
    except json.JSONDecodeError as e:
        raise UserError(f"{path}: corrupt campaign file (line {e.lineno}: {e.msg}); {what}") from None
    problem = _check(state)
    if problem:
        raise UserError(f"{path}: corrupt campaign file ({problem}); {what}")
    return state


def _check(state) -> str | None:
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        return f"'format' is not {FORMAT!r}"
    if state.get("format_version") != FORMAT_VERSION:
        return f"format_version {state.get('format_version')!r}, this pyrmb reads {FORMAT_VERSION}"
    if not isinstance(state.get("expansion"), dict) or not isinstance(state.get("runs"), list):
        return "'expansion' or 'runs' missing"
    for i, r in enumerate(state["runs"]):
        if not isinstance(r, dict):
            return f"run {i} is not an object"
        missing = [k for k in RUN_KEYS if k not in r]
        if missing:
            return f"run {i} lacks {', '.join(missing)}"
        for k, types in RUN_TYPES.items():
            if not isinstance(r[k], types) or (isinstance(r[k], bool) and bool not in types):
                return f"run {i} has {k} = {r[k]!r}, not {' or '.join(t.__name__ for t in types)}"
        if r["status"] not in STATUSES:
            return f"run {i} has status {r['status']!r}, not one of {', '.join(STATUSES)}"
    return None


def save_state(d, state) -> Path:
    """Write ``d/campaign.json`` atomically (temporary file, fsync, rename).

    Parameters
    ----------
    d : str or os.PathLike
    state : dict

    Returns
    -------
    pathlib.Path
        The file written.
    """
    d = Path(d)
    state["updated"] = now()
    path = d / STATE_NAME
    tmp = d / (STATE_NAME + f".tmp{os.getpid()}")
    with open(tmp, "w") as fh:
        json.dump(state, fh, indent=1)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    return path


def _settings(s) -> dict:
    """The campaign's own settings (jobs, ranks, retries, oversubscribe, launcher) as a dict."""
    return {
        "jobs": s.campaign_jobs,
        "ranks": s.campaign_ranks,
        "retries": s.campaign_retries,
        "oversubscribe": s.campaign_oversubscribe,
        "launcher": s.campaign_launcher,
    }


def new_state(plan, settings, argv) -> dict:
    """A new campaign state: every run of the plan pending.

    Parameters
    ----------
    plan : pyrmb.cli.campaign.plan.Plan
    settings : pyrmb.options.Config
        The campaign options.
    argv : list of str
        The command line, recorded.

    Returns
    -------
    dict
    """
    cases = {c.name: c for c in plan.cases}
    runs = []
    for r in plan.runs:
        cfg = cases[r.case].config
        runs.append(
            {
                "id": r.id,
                "case": r.case,
                "phi": r.phi,
                "seed": r.seed,
                "folder": f"{r.case}/{run_folder(r.phi, r.seed)}",
                "options": [list(o) for o in cases[r.case].options],
                "steps_total": total_steps(cfg),
                "t_end": cfg.t_end,
                "status": "pending",
                "attempts": 0,
                "exit_status": None,
                "log": None,
                "failures": [],
                "interrupted": False,
                "step": 0,
                "s_per_step": None,
                "wall_seconds": 0.0,
                "pid": None,
                "host": None,
            }
        )
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created": now(),
        "updated": now(),
        "command": list(argv),
        "expansion": plan.expansion(),
        "settings": _settings(settings),
        "runs": runs,
    }


def _first_difference(old: dict, new: dict) -> str:
    if set(old["cases"]) != set(new["cases"]):
        return f"its cases are {', '.join(old['cases'])}; these options give {', '.join(new['cases'])}"
    for name in new["cases"]:
        a, b = (
            dict(map(tuple, old["cases"][name]["options"])),
            dict(map(tuple, new["cases"][name]["options"])),
        )
        for k in sorted(set(a) | set(b)):
            if a.get(k, "(unset)") != b.get(k, "(unset)"):
                return (
                    f"case {name}: -{k} is {a.get(k, '(unset)')} there, "
                    f"{b.get(k, '(unset)')} in these options"
                )
    for key, flag in (("phi", "-rmb_campaign_phi"), ("seeds", "-rmb_campaign_seeds")):
        for name in new[key]:
            if old[key].get(name) != new[key][name]:
                return (
                    f"{flag} of case {name}: {','.join(map(str, old[key].get(name) or []))} there, "
                    f"{','.join(map(str, new[key][name]))} here"
                )
    return "the common options differ"


def open_campaign(d, plan, settings, argv) -> dict:
    """The state of a folder for this plan: loaded (same campaign) or new (empty folder).

    Parameters
    ----------
    d : str or os.PathLike
        The campaign folder (created if missing).
    plan : pyrmb.cli.campaign.plan.Plan
    settings : pyrmb.options.Config
    argv : list of str

    Returns
    -------
    dict

    Raises
    ------
    UserError
        With nothing changed, for a different campaign, a corrupt campaign.json or a folder that
        holds other files.
    """
    d = Path(d)
    check_folder(d)
    state = load_state(d)
    expansion = json.loads(json.dumps(plan.expansion()))
    if state is None:
        try:
            others = d.exists() and any(f.name not in (LOCK_NAME, UPDATE_LOCK_NAME) for f in d.iterdir())
        except OSError as e:
            raise UserError(f"-rmb_output {d}: cannot list the folder ({e.strerror})") from None
        if others:
            raise UserError(
                f"-rmb_output {d}: the folder holds files but no {STATE_NAME}; nothing "
                "was changed: give a new or empty folder"
            )
        make_folder(d)
        return new_state(plan, settings, argv)
    if json.dumps(state["expansion"], sort_keys=True) != json.dumps(expansion, sort_keys=True):
        raise UserError(
            f"-rmb_output {d} holds a different campaign ("
            f"{_first_difference(state['expansion'], expansion)}); nothing was "
            "changed: give another folder, or the campaign's own options"
        )
    state["settings"] = _settings(settings)
    return state


def _first_existing(path: Path) -> Path:
    """The path itself or its nearest ancestor that exists (as a file, folder or link)."""
    p = path.absolute()
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        p = p.parent
    return p


def check_folder(d, flag="-rmb_output") -> None:
    """Refuse a campaign folder that cannot be made or written, without writing anything.

    Parameters
    ----------
    d : str or os.PathLike
        The folder (it need not exist yet).
    flag : str
        The option that gave it, for the message.

    Raises
    ------
    UserError
        One line naming the option, the path and why: a file stands where the folder or one of
        its parents should be, or the nearest existing folder is not writable.
    """
    d = Path(d)
    base = _first_existing(d)
    if not base.is_dir():
        what = "" if base == d.absolute() else f" {base}, a parent of it, is"
        raise UserError(f"-{flag.lstrip('-')} {d}:{what} a file, not a folder; give a folder path")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(
            f"-{flag.lstrip('-')} {d}: the folder {base} is not writable"
            + ("" if base == d.absolute() else " (the campaign folder would be made in it)")
        )


def make_folder(d, flag="-rmb_output") -> None:
    """Make the campaign folder and its missing parents, or refuse with nothing left behind.

    Parameters
    ----------
    d : str or os.PathLike
    flag : str
        The option that gave it, for the message.

    Raises
    ------
    UserError
        If a folder cannot be made (a read-only or virtual file system such as /proc, say); the
        folders made before the failure are removed again.
    """
    missing = []
    p = Path(d).absolute()
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        missing.append(p)
        p = p.parent
    made = []
    try:
        for p in reversed(missing):
            p.mkdir(exist_ok=True)  # made meanwhile by another process: fine
            made.append(p)
    except OSError as e:
        for q in reversed(made):
            with contextlib.suppress(OSError):
                q.rmdir()
        raise UserError(
            f"-{flag.lstrip('-')} {d}: cannot make the folder {e.filename or p} ({e.strerror}); nothing was written"
        ) from None


@contextlib.contextmanager
def session_lock(d, shared=False):
    """Hold ``d/.campaign.lock`` while the block runs.

    Parameters
    ----------
    d : str or os.PathLike
    shared : bool
        Shared (SLURM array tasks, many at once) rather than exclusive (a local campaign process).

    Raises
    ------
    UserError
        If another campaign process holds it.
    """
    fh = open(Path(d) / LOCK_NAME, "a+")
    try:
        try:
            fcntl.flock(fh, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(
                f"-rmb_output {d}: another campaign process is working in this folder "
                f"({LOCK_NAME} is locked); wait for it or stop it"
            ) from None
        yield
    finally:
        fh.close()


@contextlib.contextmanager
def update_state(d):
    """Read-modify-write of campaign.json under ``d/.campaign.json.lock`` (SLURM tasks).

    Yields
    ------
    dict
        The state, saved when the block ends.
    """
    with open(Path(d) / UPDATE_LOCK_NAME, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        state = load_state(d)
        if state is None:
            raise UserError(f"-rmb_output {d}: no {STATE_NAME} (write the campaign first)")
        yield state
        save_state(d, state)


def counts(state) -> dict:
    """Runs per status.

    Parameters
    ----------
    state : dict

    Returns
    -------
    dict
        {status: count} for every name of ``STATUSES``.
    """
    c = {s: 0 for s in STATUSES}
    for r in state["runs"]:
        c[r["status"]] += 1
    return c


def status_table(state) -> str:
    """The status table: one line per run (index, id, status, attempts, exit status, step, log).

    Parameters
    ----------
    state : dict

    Returns
    -------
    str
        The table and a line of counts.
    """
    rows = [("#", "run", "status", "attempts", "exit", "step", "log")]
    for i, r in enumerate(state["runs"]):
        st = r["status"] + (" (interrupted)" if r["interrupted"] and r["status"] == "pending" else "")
        rows.append(
            (
                str(i),
                r["id"],
                st,
                str(r["attempts"]),
                "" if r["exit_status"] is None else str(r["exit_status"]),
                f"{r.get('step', 0)}/{r['steps_total']}",
                r["log"] or "",
            )
        )
    w = [max(len(x[i]) for x in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(x[i].ljust(w[i]) for i in range(len(w))).rstrip() for x in rows]
    c = counts(state)
    lines.append(", ".join(f"{v} {k}" for k, v in c.items()) + f" of {len(state['runs'])} runs")
    return "\n".join(lines)


def this_host() -> str:
    """The host name of this machine."""
    return socket.gethostname()
