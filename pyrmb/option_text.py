"""The options as text: the run's options string and the -options_file arguments.

:func:`format_options` writes the ``options`` attribute of a run (``-name value -flag ...``) and
:func:`parse_options_string` reads it back; :func:`options_file_problem` checks the
``-options_file`` arguments of the command line and PETSC_OPTIONS before PETSc reads them.
"""

import os
import re

__all__ = ["options_file_problem", "format_options", "parse_options_string"]


def options_file_problem(argv, environ_options=""):
    """Check the ``-options_file`` arguments before PETSc reads them.

    Check every ``-options_file FILE`` of the command line and of PETSC_OPTIONS, and those
    nested in the files, before PETSc reads them: '-options_file F: ...' or None.
    """
    todo = list(argv) + environ_options.split()
    seen = set()
    while todo:
        words, todo = todo, []
        for i, w in enumerate(words[:-1]):
            if w not in ("-options_file", "-options_file_yaml"):
                continue
            path = words[i + 1]
            if not os.path.isfile(path):
                return f"{w} {path}: no such file"
            if path in seen:
                continue
            seen.add(path)
            try:
                with open(path) as fh:
                    todo += fh.read().replace("#", " # ").split()
            except OSError as exc:
                return f"{w} {path}: cannot read it ({exc.strerror})"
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
        if i + 1 < len(words) and not _OPTION_WORD.match(words[i + 1]):
            value = words[i + 1]
            i += 1
        out[key] = value
        i += 1
    return out


_OPTION_WORD = re.compile(r"^-[A-Za-z_]")
