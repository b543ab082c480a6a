"""The options as text: option words, options files, the run's options string, number lists.

Option words.  A word after an option name is that option's value unless it is itself an option
name, with PETSc's rule (``PetscOptionsValidKey``, which reads the command line of every run):
:func:`is_petsc_key`.  An option name starts with ``-`` (or ``--``) and a letter, and is not a
number, so ``-1,2``, ``-.5``, ``-1e3``, ``-inf`` and ``-nan,1`` are values; ``-info`` and
``-nanx`` are names.  Every reader of option words uses it: :func:`read_options_file` (PETSc's
line rules), :func:`options_file_problem` (the ``-options_file`` arguments of the command line
and PETSC_OPTIONS, checked before PETSc reads them), :func:`parse_options_string` (the
``options`` attribute of a run, written by :func:`format_options`) and ``campaign``, which reads
its command line and case files with it, so it splits them as each run's PETSc does.

Number lists.  The seeds (``-rmb_campaign_seeds``, ``-rmb_sample_seeds``), the volume fractions
(``-rmb_campaign_phi``, ``-rmb_sample_phi``), the body numbers (``-rmb_sample_M``) and the counts
of ``-rmb_shapes`` are read item by item with the same two item parsers: :func:`parse_integer`
(decimal digits with an optional sign, nothing else: no ``1_000``, no ``1.0``) and
:func:`parse_real` (a decimal number such as ``0.1``, ``.5``, ``1e-3``; ``inf`` and ``nan`` are
read but refused where a finite value is needed).  A value given twice is a mistake of the user
and an error, never dropped silently; a seed is >= 0 (as ``-rmb_seed``).  The parsers raise
``ValueError`` with a message naming the offending item; the option layer
(``campaign/plan.py``, ``commands/sample.py``, ``shapes.parse_species``) puts the flag in front.
"""

import math
import os
import re

from pyrmb.errors import UserError, read_text

__all__ = [
    "options_file_problem",
    "read_options_file",
    "is_petsc_key",
    "format_options",
    "parse_options_string",
    "SEEDS_SYNTAX",
    "parse_integer",
    "parse_real",
    "parse_int_list",
    "parse_real_list",
    "parse_seeds",
    "parse_phi_list",
]

#: The options that name an options file (PETSc reads it where the option stands).
FILE_OPTIONS = ("-options_file", "-options_file_yaml")
#: What makes PETSc read an options file as YAML: a name ending so (``:yaml`` is then cut off),
#: and its extensions (PetscOptionsFilename); also a first line starting ``%YAML``.
YAML_SUFFIX, YAML_EXTENSIONS, YAML_MARK = ":yaml", (".yaml", ".yml", ".json"), "%YAML"
#: PETSc's comment character in options files: the rest of the line is ignored.
COMMENT = "#"
#: The word of an options-file line that declares an alias: ``alias -new -old``.
ALIAS = "alias"
#: What an options file holds, for the messages.
FILE_FORMAT = "each line holds one option '-name [value]', an 'alias -new -old' or a # comment"
#: A C strtod() number that starts with a letter (after the sign): the word is a value, not a
#: key, unless a letter, digit or '_' follows it (PetscOptionsValidKey).
_STRTOD_WORD = re.compile(r"(inf(inity)?|nan(\([0-9a-z_]*\))?)", re.IGNORECASE | re.ASCII)

#: What a seed list may look like (the end of every seed error message).
SEEDS_SYNTAX = "a list 1,2,5 or an inclusive range first:last[:step] of integers >= 0"
#: The smallest seed (-rmb_seed is checked >= 0 too: pyrmb.options).
MIN_SEED = 0
_INTEGER = re.compile(r"^[-+]?[0-9]+$")  # ASCII digits only (Python's int() takes any)
_DECIMAL = re.compile(r"^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$")
_NON_FINITE = re.compile(r"^[-+]?(inf|infinity|nan)$", re.IGNORECASE)


def is_petsc_key(word):
    """Whether PETSc reads `word` as an option name (PetscOptionsValidKey), not as a value.

    ``-x...`` and ``--x...`` with a letter x are names, unless the word is a C number such as
    ``-inf`` or ``-nan``; ``-1``, ``-1e-3`` and ``-.5`` are values.  The one rule of option
    words: every reader of options files, of the options string and of campaign's command line
    and case files uses it.

    Parameters
    ----------
    word : str

    Returns
    -------
    bool
        True for ``-name`` and ``--name`` whose first character after the dashes is an ASCII
        letter, unless the word is a number C reads (``-inf``, ``-nan``); False for every other
        word, among them ``-1,2``, ``-.5``, ``-1e3``, ``-inf`` and ``-``.
    """
    if not word.startswith("-"):
        return False
    rest = word[2:] if word.startswith("--") else word[1:]
    if not (rest[:1].isascii() and rest[:1].isalpha()):
        return False
    number = _STRTOD_WORD.match(rest)
    if number is None:
        return True
    after = rest[number.end() : number.end() + 1]
    return after == "_" or (after.isascii() and after.isalnum())


def _line_tokens(line):
    """The words of one options-file line as PETSc splits it: at spaces, tabs and CRs."""
    return [w for w in line.replace("\t", " ").replace("\r", " ").split(" ") if w]


def read_options_file(path):
    """The options of a PETSc options file, checked line by line as PETSc reads it.

    PETSc's rules (PetscOptionsInsertFilePetsc): text up to ``#`` per line; a line holds
    nothing, ``-name``, ``-name value`` (the value not itself an option name) or
    ``alias -new -old``.  This reader also refuses what PETSc would misread: bytes that are not
    UTF-8 text, control characters and quotes (PETSc splits a quoted value at its spaces).

    Parameters
    ----------
    path : str
        The options file.

    Returns
    -------
    list of (int, str, str or None)
        ``(line number, -name, value)`` in file order (``--name`` given as ``-name``, as PETSc
        reads it); value None for a flag.  Aliases are checked but not listed.

    Raises
    ------
    UserError
        ``PATH:LINE: ...`` naming the line and what is allowed, or ``options file PATH ...``
        for a file that cannot be read.
    """
    text = read_text(path, "options file")
    entries = []
    for k, line in enumerate(text.split("\n"), 1):
        body = line.split(COMMENT, 1)[0]
        words = _line_tokens(body)
        if not words:
            continue
        where, shown = f"{path}:{k}", " ".join(words)
        if '"' in body:
            raise UserError(f"{where}: '{shown}': quotes are not allowed (PETSc splits a quoted value)")
        if words[0].lower() == ALIAS:
            if len(words) != 3 or not (is_petsc_key(words[1]) and is_petsc_key(words[2])):
                raise UserError(f"{where}: '{shown}': an alias line is 'alias -new -old'")
            continue
        if not is_petsc_key(words[0]):
            raise UserError(f"{where}: '{words[0]}' is not an option name; {FILE_FORMAT}")
        if len(words) > 1 and is_petsc_key(words[1]):
            raise UserError(f"{where}: '{shown}': two options on one line; {FILE_FORMAT}")
        if len(words) > 2:
            raise UserError(f"{where}: '{shown}': more than one value; {FILE_FORMAT}")
        name = words[0][1:] if words[0].startswith("--") else words[0]  # PETSc's: --x is -x
        entries.append((k, name, words[1] if len(words) > 1 else None))
    return entries


def _petsc_file(option, name):
    """The file that PETSc reads for ``OPTION NAME``, and whether it reads it as YAML."""
    if name.endswith(YAML_SUFFIX):
        return name[: -len(YAML_SUFFIX)], True
    if option.lower() == FILE_OPTIONS[1] or name.endswith(YAML_EXTENSIONS):
        return name, True
    try:
        with open(name, "rb") as fh:
            return name, fh.readline().startswith(YAML_MARK.encode())
    except OSError:
        return name, False


def options_file_problem(argv, environ_options=""):
    """Check the ``-options_file`` arguments before PETSc reads them.

    Every ``-options_file FILE`` of the command line and of PETSC_OPTIONS, and those nested in
    the files, is read with :func:`read_options_file`; files PETSc reads as YAML
    (``-options_file_yaml``, ``FILE:yaml``, ``.yaml``/``.yml``/``.json``, a first line
    ``%YAML``) are only checked to be text.

    Parameters
    ----------
    argv : list of str
        The options of the command line.
    environ_options : str
        The PETSC_OPTIONS variable.

    Returns
    -------
    str or None
        The problem, on one line (``-options_file F: ...`` or ``F:LINE: ...``); None if none.
    """
    todo = [(None, w) for w in list(argv) + environ_options.split()]
    seen = set()
    try:
        while todo:
            words, todo = todo, []
            for i, (source, w) in enumerate(words):
                if w.lower() not in FILE_OPTIONS:
                    continue
                name = words[i + 1][1] if i + 1 < len(words) and words[i + 1][0] == source else None
                if name is None or name.startswith("-"):
                    where = f"{source}: " if source else ""
                    return f"{where}{w} needs a file name"
                path, yaml = _petsc_file(w, name)
                if os.path.isdir(path):
                    return f"{w} {path}: is a folder, not an options file"
                if not os.path.isfile(path):
                    return f"{w} {path}: no such file"
                if path in seen:
                    continue
                seen.add(path)
                if yaml:  # PETSc's YAML reader: only checked to be text here
                    read_text(path, "options file")
                    continue
                for k, key, value in read_options_file(path):
                    todo.append((f"{path}:{k}", key))
                    if value is not None:
                        todo.append((f"{path}:{k}", value))
    except UserError as exc:
        return str(exc)
    return None


def format_options(options):
    """The ``-name value -flag ...`` string of {name: value}, sorted by name.

    It is the ``options`` attribute of a run; :func:`parse_options_string` reads it back.
    """
    return " ".join(f"-{k} {v}" if v else f"-{k}" for k, v in sorted(options.items()))


def parse_options_string(text):
    """{name: value} of a ``-key value -flag ...`` string (the ``options`` attribute of a run)."""
    out, words, i = {}, text.split(), 0
    while i < len(words):
        key = words[i][1:]
        value = ""
        if i + 1 < len(words) and not is_petsc_key(words[i + 1]):
            value = words[i + 1]
            i += 1
        out[key] = value
        i += 1
    return out


# ------------------------------------------------------------------------------ number lists
def parse_integer(word: str) -> int:
    """An integer item of a list: decimal digits with an optional sign (``7``, ``-1``, ``+3``).

    Parameters
    ----------
    word : str
        The item; white space around it is ignored.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        For anything else (``1.0``, ``1_000``, ``0x10``, ``''``, digits other than 0-9), naming
        the item.
    """
    w = str(word).strip()
    if not _INTEGER.match(w):
        raise ValueError(f"'{word}' is not an integer")
    return int(w)


def parse_real(word: str) -> float:
    """A real item of a list: a decimal number (``0.1``, ``-.5``, ``1e-3``), ``inf`` or ``nan``.

    Parameters
    ----------
    word : str
        The item; white space around it is ignored.

    Returns
    -------
    float
        Possibly not finite (callers refuse ``inf``/``nan`` where they need a finite value).

    Raises
    ------
    ValueError
        For anything else (``1_0``, ``0x1p3``, ``''``), naming the item.
    """
    w = str(word).strip()
    if not (_DECIMAL.match(w) or _NON_FINITE.match(w)):
        raise ValueError(f"'{word}' is not a number")
    return float(w)


def parse_int_list(text: str, minimum: int | None = None) -> list:
    """Integers separated by commas (``27,64,125``), each at least `minimum`, none twice.

    Parameters
    ----------
    text : str
    minimum : int or None
        The smallest value allowed (None: no bound).

    Returns
    -------
    list of int
        In the order given.

    Raises
    ------
    ValueError
        An item that is not an integer, below `minimum`, or given twice.
    """
    out = []
    for word in str(text).split(","):
        v = parse_integer(word)
        if minimum is not None and v < minimum:
            raise ValueError(f"{v} is out of range; every value must be >= {minimum}")
        if v in out:
            raise ValueError(f"{v} is given twice")
        out.append(v)
    return out


def parse_real_list(text: str) -> list:
    """Finite numbers separated by commas (``0.05,0.1``), in the order given.

    Raises
    ------
    ValueError
        An item that is not a number, or not finite.
    """
    out = []
    for word in str(text).split(","):
        v = parse_real(word)
        if not math.isfinite(v):
            raise ValueError(f"'{word}' is not a finite number")
        out.append(v)
    return out


def parse_seeds(text: str) -> list:
    """Parse a seed list: items separated by commas, each a seed or an inclusive range.

    Parameters
    ----------
    text : str
        ``"7"``, ``"1,2,5"``, ``"1:15"`` (inclusive), ``"1:15:2"`` (step 2) or a mixture such as
        ``"1:3,7"``.

    Returns
    -------
    list of int
        The seeds, sorted increasingly; every seed is >= 0.

    Raises
    ------
    ValueError
        An item that is not an integer or a range, an empty range (last < first, or a step
        <= 0), a negative seed, or a seed given twice.
    """
    out = []
    for part in str(text).split(","):
        bits = part.split(":")
        try:
            nums = [parse_integer(b) for b in bits]
        except ValueError:
            raise ValueError(f"'{part}' is malformed; give {SEEDS_SYNTAX}") from None
        if len(nums) == 1:
            seeds = nums
        elif len(nums) in (2, 3):
            step = nums[2] if len(nums) == 3 else 1
            if step <= 0 or nums[1] < nums[0]:
                raise ValueError(f"the range '{part}' is empty; give {SEEDS_SYNTAX}")
            seeds = list(range(nums[0], nums[1] + 1, step))
        else:
            raise ValueError(f"'{part}' is malformed; give {SEEDS_SYNTAX}")
        if min(seeds) < MIN_SEED:
            raise ValueError(
                f"'{part}' holds the negative seed {min(seeds)}; seeds are >= {MIN_SEED} "
                f"(as -rmb_seed): give {SEEDS_SYNTAX}"
            )
        for s in seeds:
            if s in out:
                raise ValueError(f"seed {s} is given twice")
            out.append(s)
    return sorted(out)


def parse_phi_list(text: str, phi_max: float) -> list:
    """Parse a list of volume fractions separated by commas (``"0.1,0.24"``).

    Parameters
    ----------
    text : str
        The numbers, separated by commas.
    phi_max : float
        The largest volume fraction allowed (``pyrmb.bodies.packing.PHI_MAX`` for the Monte Carlo).

    Returns
    -------
    list of float
        The volume fractions in the order given, each in (0, ``phi_max``].

    Raises
    ------
    ValueError
        An item that is not a number, a value outside (0, ``phi_max``] (or not finite), or a
        value given twice.
    """
    out = []
    for word in str(text).split(","):
        v = parse_real(word)
        if not (0 < v <= phi_max) or not math.isfinite(v):
            raise ValueError(f"{word} is out of range; allowed range is (0, {phi_max}]")
        if v in out:
            raise ValueError(f"{word} is given twice")
        out.append(v)
    return out
