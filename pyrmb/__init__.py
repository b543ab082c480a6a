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
