"""Solver presets: PETSc options files under solvers/, re-prefixed for side-by-side runs.

A preset is an options file whose keys use the mobility prefix ``-mob_``; tune/bench load it
under a private prefix (``-tune3_ksp_type ...``) so several presets live in one database.
"""
import glob
import os
import shlex

from .errors import UserError

__all__ = ["solvers_dir", "list_presets", "read_preset", "insert_preset"]


def solvers_dir():
    """The solvers/ folder of the source tree (next to the package)."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "solvers")


def list_presets():
    return sorted(glob.glob(os.path.join(solvers_dir(), "*.opts")))


def resolve(name):
    """A preset by path, or by name in solvers/ (with or without .opts)."""
    for cand in (name, os.path.join(solvers_dir(), name), os.path.join(solvers_dir(), name + ".opts")):
        if os.path.isfile(cand):
            return cand
    raise UserError(f"preset '{name}' not found (looked for it as a path and in {solvers_dir()}; "
                    f"available: {', '.join(os.path.basename(p) for p in list_presets())})")


def read_preset(path):
    """[(key, value)] of an options file: '-key value' pairs, '#' comments."""
    entries = []
    with open(path) as fh:
        for lineno, line in enumerate(fh, 1):
            words = shlex.split(line.split("#")[0])
            i = 0
            while i < len(words):
                key = words[i]
                if not key.startswith("-") or len(key) < 2:
                    raise UserError(f"{path}:{lineno}: '{key}' is not an option (options start with -)")
                value = ""
                if i + 1 < len(words) and not _is_option(words[i + 1]):
                    value = words[i + 1]
                    i += 1
                entries.append((key[1:], value))
                i += 1
    return entries


def _is_option(word):
    if not word.startswith("-"):
        return False
    try:
        float(word)
        return False
    except ValueError:
        return True


def insert_preset(opts, path, prefix):
    """Insert the preset's -mob_* options into the database under `prefix` instead of mob_."""
    keys = []
    for key, value in read_preset(path):
        if not key.startswith("mob_"):
            raise UserError(f"{path}: option -{key} is not under the mobility prefix -mob_")
        new = prefix + key[len("mob_"):]
        opts.setValue(new, value)
        keys.append(new)
    return keys
