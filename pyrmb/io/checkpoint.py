"""Checkpoints of a run: atomic ``checkpoint.h5`` with the previous one kept as a fallback.

The layout is specified in ``docs/formats.md``.  A checkpoint is written as a temporary file,
fsynced, and renamed into place after the old one became ``checkpoint.prev.h5``, so a crash at
any moment leaves at least one complete checkpoint; the loader falls back to the previous one
when the newest is missing, truncated or corrupt.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zlib
from pathlib import Path

import h5py
import numpy as np

from pyrmb.errors import UserError, writing
from pyrmb.io.spec import (
    CHECKPOINT_ATTRS,
    CHECKPOINT_DATASETS,
    CHECKPOINT_FORMAT,
    CHECKPOINT_GUESS_HISTORY,
    CHECKPOINT_NAME,
    CHECKPOINT_OPTIONAL,
    CHECKPOINT_OPTIONAL_ATTRS,
    CHECKPOINT_OPTIONAL_TEXT,
    CHECKPOINT_PREV_NAME,
    CHECKPOINT_TMP_NAME,
    FORMAT_VERSION,
    decode,
)

__all__ = ["write_checkpoint", "load_checkpoint"]

#: Relative tolerance with which ``load_checkpoint(expect=...)`` compares a float value.
EXPECT_RTOL = 1e-12


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    try:
        _fsync(folder)
    except OSError:  # some file systems do not allow fsync on directories
        pass


def _checksum(arrays: dict) -> int:
    """CRC-32 of the arrays' bytes, in the order of their sorted names."""
    c = 0
    for k in sorted(arrays):
        c = zlib.crc32(np.ascontiguousarray(arrays[k]).tobytes(), c)
    return int(c)


def _check_guess_history(arrays, m, error, where):
    """Raise error unless guess_t (K,), guess_lambda (K, N, 3), guess_U (K, M, 6) are all or none."""
    have = [k for k in CHECKPOINT_GUESS_HISTORY if k in arrays]
    if not have:
        return
    if len(have) != len(CHECKPOINT_GUESS_HISTORY):
        raise error(
            f"{where}: give {', '.join(CHECKPOINT_GUESS_HISTORY)} all three or none (have {', '.join(have)})"
        )
    t, lam, U = (arrays[k] for k in CHECKPOINT_GUESS_HISTORY)
    K = t.shape[0] if t.ndim == 1 else -1
    if K < 1 or lam.ndim != 3 or lam.shape[0] != K or lam.shape[2] != 3 or U.shape != (K, m, 6):
        raise error(
            f"{where}: guess_t {t.shape}, guess_lambda {lam.shape}, guess_U {U.shape} do not match "
            f"(need (K,), (K, N, 3), (K, {m}, 6))"
        )
    if np.any(np.diff(t) <= 0):
        raise error(f"{where}: guess_t {t.tolist()} is not increasing")


def write_checkpoint(folder, state: dict) -> Path:
    """Write ``folder/checkpoint.h5`` atomically, keeping the previous one as ``checkpoint.prev.h5``.

    The new file is written as ``checkpoint.h5.tmp``, flushed and fsynced, the old
    ``checkpoint.h5`` is renamed to ``checkpoint.prev.h5`` and the new one renamed into place,
    so a crash at any moment leaves at least one complete checkpoint.

    Parameters
    ----------
    folder : str or Path
        The run folder.
    state : dict
        The attributes ``step, time, dt, ts_type, options, case, n_bodies, L, rng_state`` (dict
        or JSON string; runs write ``{"seed": S}``, docs/formats.md) and ``frames_written``;
        the arrays ``q`` (M, 3), ``theta`` (M, 4), ``species`` (M,); optionally the warm start
        ``lambda_guess``, ``U_guess`` (None: not written) and the earlier solutions it is
        extrapolated from, ``guess_t`` (K,), ``guess_lambda`` (K, N, 3), ``guess_U`` (K, M, 6)
        (all three or none); optionally the multistep history:
        the array ``rhs_prev`` (M, 7) with the float ``dt_prev`` (None: not written; both or
        neither).

    Returns
    -------
    Path
        The checkpoint written.

    Raises
    ------
    ValueError
        A missing key or an array of the wrong shape.
    OSError
        The write failed (the good checkpoints stay as they are).
    """
    folder = Path(folder)
    missing = [k for k in CHECKPOINT_ATTRS + CHECKPOINT_DATASETS if k not in state]
    if missing:
        raise ValueError(f"write_checkpoint: state lacks {', '.join(missing)}")
    arrays = {
        k: np.asarray(state[k]) for k in CHECKPOINT_DATASETS + CHECKPOINT_OPTIONAL if state.get(k) is not None
    }
    m = int(state["n_bodies"])
    if arrays["q"].shape != (m, 3) or arrays["theta"].shape != (m, 4) or arrays["species"].shape != (m,):
        raise ValueError("write_checkpoint: q, theta, species must have shapes (M,3), (M,4), (M,)")
    if ("rhs_prev" in arrays) != (state.get("dt_prev") is not None):
        raise ValueError("write_checkpoint: give rhs_prev and dt_prev both or neither")
    if "rhs_prev" in arrays and arrays["rhs_prev"].shape != (m, 7):
        raise ValueError(f"write_checkpoint: rhs_prev has shape {arrays['rhs_prev'].shape}, need ({m}, 7)")
    _check_guess_history(arrays, m, ValueError, "write_checkpoint")
    rng = state["rng_state"]
    rng = rng if isinstance(rng, str) else json.dumps(rng)
    tmp = folder / CHECKPOINT_TMP_NAME
    with writing(tmp):
        try:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = CHECKPOINT_FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                for k in CHECKPOINT_ATTRS:
                    f.attrs[k] = rng if k == "rng_state" else state[k]
                for k in CHECKPOINT_OPTIONAL_ATTRS:
                    if state.get(k) is not None:
                        f.attrs[k] = float(state[k])
                for k in CHECKPOINT_OPTIONAL_TEXT:
                    if state.get(k) is not None:
                        f.attrs[k] = str(state[k])
                for k, a in arrays.items():
                    f.create_dataset(k, data=a)
                f.attrs["checksum"] = _checksum(arrays)
                f.flush()
            _fsync(tmp)
        except OSError:
            tmp.unlink(missing_ok=True)  # the good checkpoints stay as they are
            raise
    new, prev = folder / CHECKPOINT_NAME, folder / CHECKPOINT_PREV_NAME
    with writing(new):
        if new.exists():
            os.replace(new, prev)
        os.replace(tmp, new)
    _fsync_dir(folder)
    return new


def _load_one(path: Path) -> dict:
    """Load one checkpoint file; UserError naming what is wrong with it."""
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise UserError(f"{path}: not a readable HDF5 file ({e})") from None
    with f:
        fmt = decode(f.attrs.get("format", None))
        if fmt != CHECKPOINT_FORMAT:
            raise UserError(f"{path}: not a pyrmb checkpoint (format = {fmt!r})")
        out = {}
        for k in CHECKPOINT_ATTRS + ("format_version",):
            if k not in f.attrs:
                raise UserError(f"{path}: checkpoint attribute {k!r} is missing")
            out[k] = decode(f.attrs[k])
        for k in CHECKPOINT_OPTIONAL_ATTRS + CHECKPOINT_OPTIONAL_TEXT:
            if k in f.attrs:
                out[k] = decode(f.attrs[k])
        for k in CHECKPOINT_DATASETS:
            if k not in f:
                raise UserError(f"{path}: checkpoint dataset {k!r} is missing")
        try:
            arrays = {k: f[k][()] for k in CHECKPOINT_DATASETS + CHECKPOINT_OPTIONAL if k in f}
        except OSError as e:
            raise UserError(f"{path}: checkpoint data unreadable ({e})") from None
        if "checksum" in f.attrs and int(f.attrs["checksum"]) != _checksum(arrays):
            raise UserError(f"{path}: checkpoint checksum mismatch (corrupt data)")
    try:
        out["rng_state"] = json.loads(out["rng_state"])
    except (TypeError, ValueError):
        raise UserError(f"{path}: checkpoint attribute 'rng_state' is not valid JSON") from None
    out.update(arrays)
    for k in ("step", "n_bodies", "frames_written"):
        out[k] = int(out[k])
    for k in ("time", "dt", "L", "dt_prev"):
        if k not in out:
            continue
        out[k] = float(out[k])
        if not math.isfinite(out[k]):
            raise UserError(f"{path}: checkpoint attribute {k!r} = {out[k]} is not finite")
    if ("rhs_prev" in out) != ("dt_prev" in out):
        raise UserError(f"{path}: checkpoint has one of rhs_prev and dt_prev without the other")
    if "rhs_prev" in out and (out["rhs_prev"].shape != (out["n_bodies"], 7) or not out["dt_prev"] > 0):
        raise UserError(
            f"{path}: checkpoint rhs_prev shape {out['rhs_prev'].shape} or dt_prev {out['dt_prev']} invalid"
        )
    _check_guess_history(out, out["n_bodies"], UserError, str(path))
    for k in ("q", "theta", "lambda_guess", "U_guess", "rhs_prev") + CHECKPOINT_GUESS_HISTORY:
        if k in out and not np.all(np.isfinite(out[k])):
            raise UserError(f"{path}: checkpoint dataset {k!r} holds non-finite numbers")
    if out["q"].shape != (out["n_bodies"], 3) or out["theta"].shape != (out["n_bodies"], 4):
        raise UserError(f"{path}: q/theta shapes do not match n_bodies = {out['n_bodies']}")
    out["path"] = str(path)
    return out


def load_checkpoint(folder, expect: dict | None = None) -> dict:
    """Load the newest loadable checkpoint of a run folder.

    If ``checkpoint.h5`` is missing, truncated or corrupt, ``checkpoint.prev.h5`` is used with a
    ``RuntimeWarning``.

    Parameters
    ----------
    folder : str or Path
        The run folder.
    expect : dict, optional
        Values the checkpoint must have (e.g. ``{"case": ..., "n_bodies": ..., "L": ...}``;
        floats compare to ``EXPECT_RTOL``).  A checkpoint of a different run is an error naming
        the attribute, with no fallback, since the folder then belongs to another run.

    Returns
    -------
    dict
        The keys of :func:`write_checkpoint`, with ``rng_state`` parsed (a dict, ``{"seed": S}``
        for runs), ``step, n_bodies, frames_written`` as int, ``time, dt, L`` (and ``dt_prev``
        when there) as float, the
        arrays as numpy arrays, plus ``format_version`` and ``path`` (the file loaded).

    Raises
    ------
    UserError
        No checkpoint loads, or one differs from ``expect``.
    """
    ck = _load_newest(Path(folder))
    for k, v in (expect or {}).items():
        have = ck.get(k)
        same = (
            math.isclose(float(have), float(v), rel_tol=EXPECT_RTOL, abs_tol=0.0)
            if isinstance(v, (float, np.floating))
            else have == v
        )
        if not same:
            raise UserError(
                f"-rmb_restart: the checkpoint {ck['path']} is from a different run: "
                f"{k} = {have!r} there, {v!r} now"
            )
    return ck


def _load_newest(folder: Path) -> dict:
    errors = []
    for i, name in enumerate((CHECKPOINT_NAME, CHECKPOINT_PREV_NAME)):
        p = folder / name
        if not p.exists():
            errors.append(f"{name} missing")
            continue
        try:
            ck = _load_one(p)
        except UserError as e:
            errors.append(str(e))
            continue
        if i > 0:  # one warning (the commands print it as one line)
            msg = (
                f"newest checkpoint not loadable ({errors[0]}); "
                f"falling back to the previous one {p} (step {ck['step']})"
            )
            warnings.warn(msg, RuntimeWarning, stacklevel=3)
        return ck
    raise UserError(f"-rmb_restart: no loadable checkpoint in {folder} ({'; '.join(errors)})")
