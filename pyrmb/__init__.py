"""pyrmb: Rigid MultiBlob simulations of rigid bodies sedimenting in Stokes flow.

PETSc is initialised by the entry point (``python -m pyrmb``) only; library modules import
``petsc4py.PETSc`` lazily or at module level after that.
"""
__version__ = "0.1.0"
