"""Solver options given in code, passed to PETSc objects through the options database and out again.

The PETSc options database is the user's input (command line, options files, PETSC_OPTIONS); pyrmb
never leaves its own entries in it.  Options that code gives a PETSc object (a solver preset, a
dict ``petsc_options``) reach it the way dolfinx's ``LinearProblem`` passes them: they are put
into the database under the object's own prefix, the object reads them (``setFromOptions``, and
the set-up of its sub-solvers), and they are removed again (docs/architecture.md#options).  An
entry the user gave under the same name stays and wins: the options given in code are defaults,
the database is read last.

``options_left`` is PETSc's own list of the options nothing read (the one ``-options_left`` prints
at exit), read through ctypes (petsc4py has no call for it).
"""

import contextlib
import ctypes

import numpy as np
from petsc4py import PETSc

__all__ = ["GivenOptions", "given_options", "option_text", "options_left"]


def option_text(value):
    """The options-database text of a value given in code.

    Parameters
    ----------
    value : object
        None or True: a flag without value; False: ``"false"``; anything else: ``str(value)``.

    Returns
    -------
    str or None
        None for a flag (PETSc stores a flag without value).
    """
    if value is None or value is True:
        return None
    if value is False:
        return "false"
    return str(value)


def options_left(prefixes):
    """The options under `prefixes` that PETSc never read.

    Parameters
    ----------
    prefixes : sequence of str
        Name prefixes (without ``-``); ``("",)`` for every option.

    Returns
    -------
    list of (str, str) or None
        ``(name, value)`` (``""`` for a flag) from PetscOptionsLeftGet, the list -options_left
        prints; None if libpetsc cannot be reached through ctypes.
    """
    try:
        with open("/proc/self/maps") as fh:
            path = next(line.split()[-1] for line in fh if "libpetsc" in line and ".so" in line)
        lib = ctypes.CDLL(path)
        get, restore = lib.PetscOptionsLeftGet, lib.PetscOptionsLeftRestore
    except (OSError, StopIteration, AttributeError):
        return None
    n = ctypes.c_int64() if np.dtype(PETSc.IntType).itemsize == 8 else ctypes.c_int32()
    names, values = ctypes.POINTER(ctypes.c_char_p)(), ctypes.POINTER(ctypes.c_char_p)()
    if get(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values)) != 0:
        return None
    left = []
    for i in range(n.value):
        name = names[i].decode()
        value = values[i].decode() if values[i] is not None else ""
        if name.startswith(tuple(prefixes)):
            left.append((name, value))
    restore(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values))
    return left


class GivenOptions:
    """What became of the options given under one prefix (filled when the ``with`` block ends).

    Attributes
    ----------
    prefix : str
        The options prefix of the object.
    read : dict
        ``{name without prefix: value}`` (None for a flag) of every option under the prefix while
        the object read them: the user's and the given ones, as the object saw them.
    unused : list of (str, str) or None
        ``(full name, value)`` of the given options that nothing read (misspelt, or of a type
        the object is not); None if PETSc could not be asked.
    """

    def __init__(self, prefix):
        self.prefix = prefix
        self.read = {}
        self.unused = []


@contextlib.contextmanager
def given_options(prefix, entries):
    """Put `entries` into the options database under `prefix` for the ``with`` block, then remove them.

    Parameters
    ----------
    prefix : str
        The options prefix of the PETSc object that reads them (``"tune3_"``).
    entries : dict
        ``{name without prefix: value}``; values as :func:`option_text` takes them.  A name the
        database already holds (the user gave it) is left as the user gave it.

    Yields
    ------
    GivenOptions
        Filled when the block ends (also when it raises).
    """
    opts = PETSc.Options()
    before = opts.getAll()
    pushed = {}
    for key, value in entries.items():
        name = prefix + key
        if name not in before:
            pushed[name] = option_text(value)
    for name, value in pushed.items():
        opts.setValue(name, value)
    given = GivenOptions(prefix)
    try:
        yield given
    finally:
        every = opts.getAll()
        given.read = {k[len(prefix) :]: v for k, v in every.items() if k.startswith(prefix)}
        left = options_left((prefix,))
        given.unused = None if left is None else [(k, v) for k, v in left if k in pushed]
        for name in pushed:
            opts.delValue(name)
