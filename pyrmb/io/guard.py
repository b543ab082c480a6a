"""The run guard: which files of a folder belong to a run, and setting them aside.

A fresh start refuses a folder that holds a run already (:func:`run_files`), unless told to
start afresh, and then keeps the old files under new names (:func:`set_aside`) so nothing is
lost.  The campaign sets a dead attempt's files aside the same way.
"""

from __future__ import annotations

import os

__all__ = ["RUN_FILE_PREFIXES", "PARTIAL", "run_files", "set_aside"]

#: Every file a run writes in its folder starts with one of these (trajectory.h5, its XDMF and
#: other companions, checkpoint.h5, checkpoint.prev.h5, temporary files).
RUN_FILE_PREFIXES = (
    "trajectory.",
    "trajectory_",
    "checkpoint.",
)  # trajectory_shapes*, trajectory_box.xdmf: pyrmb.io.xdmf
#: Infix of the names of run files set aside by a fresh start (``trajectory.h5.partial1``).
PARTIAL = ".partial"


def run_files(folder) -> list:
    """The files in a folder that a run writes.

    Parameters
    ----------
    folder : str or Path
        The folder (a missing or unreadable folder holds none).

    Returns
    -------
    list of str
        Names (not paths) starting with one of ``RUN_FILE_PREFIXES``, sorted; files set aside as
        ``<name>.partial<k>`` (see :func:`set_aside`) are not counted.
    """
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted(n for n in names if n.startswith(RUN_FILE_PREFIXES) and PARTIAL not in n)


def set_aside(folder, names, k=None) -> int:
    """Rename files of a folder to ``<name>.partial<k>`` so that a fresh start loses nothing.

    Parameters
    ----------
    folder : str or Path
        The folder.
    names : iterable of str
        The files to rename (names in ``folder``, e.g. from :func:`run_files`).
    k : int, optional
        The number of the set; by default the smallest that no file of the folder uses yet.

    Returns
    -------
    int
        k.
    """
    if k is None:
        taken = os.listdir(folder)
        k = 1
        while any(f"{PARTIAL}{k}" in n for n in taken):
            k += 1
    for name in names:
        os.replace(os.path.join(folder, name), os.path.join(folder, f"{name}{PARTIAL}{k}"))
    return k
