"""The TS adaptor through ctypes: petsc4py 3.18 has no TSAdapt class.

PETSc's C functions TSGetAdapt, TSAdaptGetType, TSAdaptSetType and TSAdaptChoose are called
through ctypes; they are resolved in the libraries the petsc4py extension module links.  The
prototypes are set once per process.
"""

import ctypes
import functools

from petsc4py import PETSc

__all__ = ["adapt_type", "set_adapt_type", "adapt_choose"]


@functools.cache
def _lib():
    """PETSc's C library as loaded by petsc4py, with the prototypes used here."""
    lib = ctypes.CDLL(PETSc.__file__)
    lib.TSGetAdapt.argtypes = (ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p))
    lib.TSAdaptGetType.argtypes = (ctypes.c_void_p, ctypes.POINTER(ctypes.c_char_p))
    lib.TSAdaptSetType.argtypes = (ctypes.c_void_p, ctypes.c_char_p)
    lib.TSAdaptChoose.argtypes = (
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_int),
        ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_int),
    )
    return lib


def _adapt(ts):
    adapt = ctypes.c_void_p()
    if _lib().TSGetAdapt(ts.handle, ctypes.byref(adapt)):
        raise RuntimeError("TSGetAdapt failed")
    return adapt


def adapt_type(ts):
    """The type name of the TS's adaptor (str)."""
    name = ctypes.c_char_p()
    if _lib().TSAdaptGetType(_adapt(ts), ctypes.byref(name)):
        raise RuntimeError("TSAdaptGetType failed")
    return name.value.decode()


def set_adapt_type(ts, name):
    """Set the type of the TS's adaptor by name (TSAdaptSetType(TSGetAdapt(ts), name))."""
    ierr = _lib().TSAdaptSetType(_adapt(ts), name.encode())
    if ierr:
        raise RuntimeError(f"TSAdaptSetType {name}: PETSc error {ierr}")


def adapt_choose(ts, h):
    """The size of the step after a step of size h from the TS's current time.

    Parameters
    ----------
    ts : PETSc.TS
        The TS, still at the time before the step.
    h : float
        The step just taken (simulation units).

    Returns
    -------
    float
        The next step (simulation units): h, clipped by ``matchstep`` near the final time.
    """
    scheme, next_h, accept = ctypes.c_int(), ctypes.c_double(), ctypes.c_int()
    ierr = _lib().TSAdaptChoose(
        _adapt(ts), ts.handle, h, ctypes.byref(scheme), ctypes.byref(next_h), ctypes.byref(accept)
    )
    if ierr or not accept.value:
        raise RuntimeError(f"TSAdaptChoose: error {ierr}, accept {accept.value}")
    return next_h.value
