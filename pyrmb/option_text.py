"""The options as text: the run's options string and the -options_file arguments.

:func:`format_options` writes the ``options`` attribute of a run (``-name value -flag ...``) and
:func:`parse_options_string` reads it back; :func:`options_file_problem` checks the
``-options_file`` arguments of the command line and PETSC_OPTIONS before PETSc reads them, with
:func:`read_options_file` (PETSc's line rules) and :func:`is_petsc_key` (PETSc's rule for an
option name, shared by every reader of option words).
"""

import os
import re

from .errors import UserError, read_text

__all__ = [
    "options_file_problem",
    "read_options_file",
    "is_petsc_key",
    "format_options",
    "parse_options_string",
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


def is_petsc_key(word):
    """Whether PETSc reads `word` as an option name (PetscOptionsValidKey), not as a value.

    ``-x...`` and ``--x...`` with a letter x are names, unless the word is a C number such as
    ``-inf`` or ``-nan``; ``-1``, ``-1e-3`` and ``-.5`` are values.

    Parameters
    ----------
    word : str

    Returns
    -------
    bool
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
