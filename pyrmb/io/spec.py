"""The file formats of a run as data: format tags, file names, attribute and dataset lists.

Everything here is specified in ``docs/formats.md`` (``tests/io/test_formats.py`` compares the
files the writers produce with it).  Also the small h5py helpers that the writers and readers
of :mod:`pyrmb.io` share: attribute conversion both ways and the lock-free read-only open.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

__all__ = [
    "TRAJECTORY_FORMAT",
    "CHECKPOINT_FORMAT",
    "FORMAT_VERSION",
    "FRAME_CONVENTION",
    "TRAJECTORY_NAME",
    "XDMF_NAME",
    "CHECKPOINT_NAME",
    "CHECKPOINT_PREV_NAME",
    "CHECKPOINT_TMP_NAME",
    "REQUIRED_ATTRS",
    "SHAPE_KEYS",
    "SHAPE_ATTRS",
    "FRAME_FIELDS",
    "SEGMENT_FIELDS",
    "CHECKPOINT_ATTRS",
    "CHECKPOINT_DATASETS",
    "CHECKPOINT_OPTIONAL",
    "CHECKPOINT_OPTIONAL_ATTRS",
    "CHECKPOINT_OPTIONAL_TEXT",
    "attr_value",
    "decode",
    "open_read",
]

TRAJECTORY_FORMAT = "pyrmb-trajectory"
CHECKPOINT_FORMAT = "pyrmb-checkpoint"
FORMAT_VERSION = 1
FRAME_CONVENTION = "zero-volume-flux frame: k=0 Fourier mode dropped, box-averaged velocity zero"
TRAJECTORY_NAME = "trajectory.h5"
XDMF_NAME = "trajectory.xdmf"
CHECKPOINT_NAME = "checkpoint.h5"
CHECKPOINT_PREV_NAME = "checkpoint.prev.h5"
CHECKPOINT_TMP_NAME = "checkpoint.h5.tmp"

#: Root attributes the caller must supply (``format``, ``format_version``, ``species_names``,
#: ``n_bodies`` and ``frame`` are filled in by the writer when absent).
REQUIRED_ATTRS = (
    "code_version",
    "n_ranks",
    "L",
    "phi",
    "eta",
    "gravity",
    "U0",
    "U_St",
    "options",
    "seed",
    "dt",
    "ts_type",
    "mobility",
    "case",
)
#: Keys of the per-species dicts handed to the writer (``/shapes/<name>``).
SHAPE_KEYS = ("name", "a", "volume", "U0", "U_St", "r_ref")
#: The float attributes of ``/shapes/<name>``.
SHAPE_ATTRS = ("a", "volume", "U0", "U_St")
#: name -> (trailing shape as a function of M, dtype); the per-frame datasets under /frames.
FRAME_FIELDS = {
    "step": (lambda m: (), np.int64),
    "time": (lambda m: (), np.float64),
    "q": (lambda m: (m, 3), np.float64),
    "theta": (lambda m: (m, 4), np.float64),
    "u": (lambda m: (m, 3), np.float64),
    "omega": (lambda m: (m, 3), np.float64),
    "iterations": (lambda m: (), np.int32),
    "residual": (lambda m: (), np.float64),
}
#: /segments datasets: name -> dtype (one row per fresh start or restart, see docs/formats.md).
SEGMENT_FIELDS = {
    "step": np.int64,
    "time": np.float64,
    "frame": np.int64,
    "options": h5py.string_dtype(),
    "changed": h5py.string_dtype(),
}

#: Root attributes of ``checkpoint.h5``.
CHECKPOINT_ATTRS = (
    "step",
    "time",
    "dt",
    "ts_type",
    "options",
    "case",
    "n_bodies",
    "L",
    "rng_state",
    "frames_written",
)
#: Datasets every checkpoint holds: q (M, 3), theta (M, 4), species (M,).
CHECKPOINT_DATASETS = ("q", "theta", "species")
#: Datasets a checkpoint may hold: the warm start of the next solve, the earlier solutions its
#: guess is extrapolated from (guess_t (K,), guess_lambda (K, N, 3), guess_U (K, M, 6)), and the
#: right-hand side of the previous step of a multistep scheme (ab2: rhs_prev (M, 7), with the
#: attribute dt_prev).
CHECKPOINT_OPTIONAL = ("lambda_guess", "U_guess", "guess_t", "guess_lambda", "guess_U", "rhs_prev")
#: The datasets of the earlier solutions: all three or none.
CHECKPOINT_GUESS_HISTORY = ("guess_t", "guess_lambda", "guess_U")
#: Root attributes a checkpoint may hold: dt_prev, the previous step of a multistep scheme.
CHECKPOINT_OPTIONAL_ATTRS = ("dt_prev",)
#: Text attributes a checkpoint may hold: inputs, the digests of the files the run read
#: (JSON, pyrmb.io.inputs.run_inputs; absent in checkpoints written before it was recorded).
CHECKPOINT_OPTIONAL_TEXT = ("inputs",)


def attr_value(v):
    """Convert a Python value to something h5py stores as an attribute.

    Parameters
    ----------
    v : object
        The value: a non-empty list or tuple of str, a dict, or anything h5py takes as it is.

    Returns
    -------
    object
        A variable-length string array for a list of str, a JSON string for a dict, else ``v``.
    """
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v):
        return np.array(v, dtype=h5py.string_dtype())
    if isinstance(v, (dict,)):
        return json.dumps(v)
    return v


def decode(v):
    """Convert an attribute value as read by h5py to plain Python.

    Parameters
    ----------
    v : object
        The value h5py returns: bytes, a numpy array (of strings or numbers), a numpy scalar, or
        a Python object.

    Returns
    -------
    object
        str for bytes, a list of str for a string array, a numeric array unchanged, a Python
        number for a numpy scalar, anything else unchanged.
    """
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        if v.dtype.kind in "OSU":
            return [x.decode() if isinstance(x, bytes) else str(x) for x in v.tolist()]
        return v
    if isinstance(v, np.generic):
        return v.item()
    return v


def open_read(path) -> h5py.File:
    """Open an HDF5 file read-only without the HDF5 file lock.

    A trajectory that a running simulation holds open can so be analysed: it shows the frames
    up to the writer's last flush.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    h5py.File
        The open file (the caller closes it).
    """
    try:
        return h5py.File(path, "r", locking=False)
    except TypeError:  # h5py without the locking keyword
        return h5py.File(path, "r")
