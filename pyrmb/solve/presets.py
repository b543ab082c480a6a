"""Solver presets and run definitions: the PETSc options files shipped with pyrmb.

A preset is an options file whose keys use the mobility prefix ``-mob_``.  Given to a
``saddle.MobilityProblem`` (``preset=``), its keys are read under that problem's own prefix
(``-tune3_ksp_type ...``) while its solver is built, and are then removed from the options database
(``pyrmb.solve.given_options``), so several presets live side by side.

The files are package data, found with ``importlib.resources`` (so an installed pyrmb finds
them wherever it lives): ``pyrmb/data/solvers`` and ``pyrmb/data/runs``.  In the source tree
these two are symbolic links to the top-level ``solvers/`` and ``runs/`` folders, the single
source of the files (so ``-options_file runs/spheres.opts`` works from the repository root);
building a wheel copies the files into the package.  See docs/architecture.md#package-data.
"""

import glob
from importlib import resources
import os

from pyrmb.errors import UserError
from pyrmb.option_text import read_options_file

__all__ = [
    "solvers_dir",
    "runs_dir",
    "list_presets",
    "resolve",
    "run_definition",
    "read_preset",
    "preset_options",
]

#: The options prefix of the keys of a preset file (the mobility solver's).
MOBILITY_PREFIX = "mob_"
#: Folder of the package data, inside the ``pyrmb`` package.
DATA_FOLDER = "data"


def _data_dir(kind):
    """Path of the package-data folder ``kind`` ("solvers" or "runs")."""
    folder = resources.files("pyrmb") / DATA_FOLDER / kind
    if not isinstance(folder, os.PathLike) or not folder.is_dir():
        raise RuntimeError(
            f"pyrmb package data {DATA_FOLDER}/{kind} not found at {folder} "
            "(pyrmb must be installed as files, with its package data)"
        )
    return os.fspath(folder)


def solvers_dir():
    """The folder of the solver presets (``*.opts``, keys under ``-mob_``)."""
    return _data_dir("solvers")


def runs_dir():
    """The folder of the run definitions (``*.opts`` of -rmb_* options, e.g. ``demo.opts``)."""
    return _data_dir("runs")


def run_definition(name):
    """A run definition by path, or by name in the runs folder (with or without .opts)."""
    return _find(name, runs_dir(), "run definition")


def list_presets():
    """The preset files (``*.opts``) of the solvers folder, sorted."""
    return sorted(glob.glob(os.path.join(solvers_dir(), "*.opts")))


def resolve(name):
    """A preset by path, or by name in the solvers folder (with or without .opts)."""
    return _find(name, solvers_dir(), "preset")


def _find(name, folder, what):
    for cand in (name, os.path.join(folder, name), os.path.join(folder, name + ".opts")):
        if os.path.isfile(cand):
            return cand
    available = sorted(os.path.basename(p) for p in glob.glob(os.path.join(folder, "*.opts")))
    raise UserError(
        f"{what} '{name}' not found (looked for it as a path and in {folder}; "
        f"available: {', '.join(available)})"
    )


def read_preset(path):
    """[(key, value)] of an options file, read as PETSc reads it (option_text.read_options_file).

    Parameters
    ----------
    path : str
        The options file.

    Returns
    -------
    list of (str, str)
        ``(key without "-", value)`` in file order (``""`` for a flag without value).

    Raises
    ------
    UserError
        Naming the file and line of what PETSc would not read, or a file that is not text.
    """
    return [(key[1:], "" if value is None else value) for _, key, value in read_options_file(path)]


def preset_options(path):
    """The solver options of a preset file without their mobility prefix.

    Parameters
    ----------
    path : str
        An options file whose keys are all under ``-mob_``.

    Returns
    -------
    list of (str, str)
        ``(key without "mob_", value)`` in file order (``""`` for a flag without value).

    Raises
    ------
    UserError
        A key of the file is not under ``-mob_``.
    """
    entries = []
    for key, value in read_preset(path):
        if not key.startswith(MOBILITY_PREFIX):
            raise UserError(f"{path}: option -{key} is not under the mobility prefix -{MOBILITY_PREFIX}")
        entries.append((key[len(MOBILITY_PREFIX) :], value))
    return entries
