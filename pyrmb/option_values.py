"""One declared -rmb_* option and the parsing of its value string.

:class:`Option` is a row of the table ``pyrmb.options.OPTIONS``; :func:`parse_value` turns the
string PETSc holds into the value of the option's kind, raising UserError naming the flag;
:func:`suggestion` is the spelling hint of an unknown name.
"""

from dataclasses import dataclass
import difflib
import math

from .errors import UserError

__all__ = ["Option", "parse_value", "suggestion"]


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
