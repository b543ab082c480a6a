"""pyrmb: Rigid MultiBlob simulations of rigid bodies sedimenting in Stokes flow.

PETSc is initialised by the entry point (``python -m pyrmb``) only; library modules import
``petsc4py.PETSc`` lazily or at module level after that.
"""

import os as _os

__version__ = "0.1.0"

# With colorama installed (Debian's paraview pulls it in), numba's exit handler writes an ANSI
# reset code to stdout on every rank, which corrupts machine-readable output (json, csv) of
# non-zero ranks.  It must be set before numba is first imported.
_os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")

#: The Python API (pyrmb.api), loaded on first use so that ``python -m pyrmb`` initialises
#: PETSc with its own arguments first.
_API = ("System", "Simulation")


def __getattr__(name):
    if name in _API:
        from pyrmb import api

        return getattr(api, name)
    if name in ("io", "analysis"):
        import importlib

        return importlib.import_module(f"pyrmb.{name}")
    raise AttributeError(f"module 'pyrmb' has no attribute {name!r}")


__all__ = ["System", "Simulation", "io", "analysis", "__version__"]
