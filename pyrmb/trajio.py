"""Trajectory and checkpoint files of one run (serial h5py, rank 0 only).

The layout is specified in ``docs/formats.md``.  This module never imports petsc4py or mpi4py:
the run driver gathers the body state on rank 0 and hands plain numpy arrays to it, and the
analysis reads the same files without PETSc.

Public API
----------
``TrajectoryWriter(path, attrs, shapes, species)``
    create ``trajectory.h5``; ``append(...)``, ``flush()``, ``close()``;
    ``TrajectoryWriter.reopen(path, truncate_to_frames=n)`` continues after a restart.
``write_checkpoint(folder, state)`` / ``load_checkpoint(folder)``
    atomic checkpoints with the previous one kept as a fallback.
``run_files(folder)``
    the files of a run present in a folder (the "holds a run already" guard).
``TrajectoryWriter.add_segment(...)`` / ``read_segments(path)``
    the segments of a run: the fresh start and every restart, with the options it changed.
``read_trajectory(path)`` -> ``Trajectory``
    lazy, read-only view of a trajectory file.
``write_xdmf(h5path)``
    (re)write the XDMF 3 companion so ParaView opens the trajectory.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import re
import warnings
import zlib
from pathlib import Path

import h5py
import numpy as np

from pyrmb.errors import UserError, writing
from pyrmb.xdmf import XDMF_MAX_FRAMES, write_xdmf  # noqa: F401 (the ParaView files; re-exported)

__all__ = [
    "TRAJECTORY_FORMAT", "CHECKPOINT_FORMAT", "FORMAT_VERSION", "FRAME_CONVENTION",
    "TRAJECTORY_NAME", "CHECKPOINT_NAME", "CHECKPOINT_PREV_NAME", "XDMF_NAME",
    "TrajectoryWriter", "Trajectory", "read_trajectory", "write_xdmf",
    "write_checkpoint", "load_checkpoint", "run_files", "set_aside", "read_segments", "RUN_FILE_PREFIXES",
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
#: Every file a run writes in its folder starts with one of these (trajectory.h5, its XDMF and
#: other companions, checkpoint.h5, checkpoint.prev.h5, temporary files).
RUN_FILE_PREFIXES = ("trajectory.", "trajectory_", "checkpoint.")   # trajectory_shapes*, trajectory_box.xdmf: pyrmb.xdmf
#: /segments datasets: name -> dtype (one row per fresh start or restart, see docs/formats.md).
_SEGMENT_FIELDS = {"step": np.int64, "time": np.float64, "frame": np.int64,
                   "options": h5py.string_dtype(), "changed": h5py.string_dtype()}

#: Root attributes the caller must supply (``format``, ``format_version``, ``species_names``,
#: ``n_bodies`` and ``frame`` are filled in by the writer when absent).
REQUIRED_ATTRS = ("code_version", "n_ranks", "L", "phi", "eta", "gravity", "U0", "U_St",
                  "options", "seed", "dt", "ts_type", "mobility", "case")
SHAPE_KEYS = ("name", "a", "volume", "U0", "U_St", "r_ref")
#: name -> (trailing shape as a function of M, dtype); the per-frame datasets under /frames.
_FRAME_FIELDS = {
    "step": (lambda m: (), np.int64),
    "time": (lambda m: (), np.float64),
    "q": (lambda m: (m, 3), np.float64),
    "theta": (lambda m: (m, 4), np.float64),
    "u": (lambda m: (m, 3), np.float64),
    "omega": (lambda m: (m, 3), np.float64),
    "iterations": (lambda m: (), np.int32),
    "residual": (lambda m: (), np.float64),
}

CHECKPOINT_ATTRS = ("step", "time", "dt", "ts_type", "options", "case", "n_bodies", "L",
                    "rng_state", "frames_written")
CHECKPOINT_DATASETS = ("q", "theta", "species")
CHECKPOINT_OPTIONAL = ("lambda_guess", "U_guess")


def _attr_value(v):
    """Convert a Python value to something h5py stores as an attribute."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v):
        return np.array(v, dtype=h5py.string_dtype())
    if isinstance(v, (dict,)):
        return json.dumps(v)
    return v


def _decode(v):
    """Attribute value as read by h5py -> plain Python (str, float, int, list of str, array)."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        if v.dtype.kind in "OSU":
            return [x.decode() if isinstance(x, bytes) else str(x) for x in v.tolist()]
        return v
    if isinstance(v, np.generic):
        return v.item()
    return v


def _chunk_frames(m: int, itemsize_per_frame: int) -> int:
    """Frames per chunk: about 256 KiB per chunk, at least 1, at most 4096."""
    return int(min(4096, max(1, (256 * 1024) // max(1, itemsize_per_frame))))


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


# ----------------------------------------------------------------------------------------------
# Trajectory writing
# ----------------------------------------------------------------------------------------------

class TrajectoryWriter:
    """Append-only writer of ``trajectory.h5`` (and its ``.xdmf`` companion).

    Parameters
    ----------
    path : str or Path
        The trajectory file (conventionally ``RUN_DIR/trajectory.h5``); an existing file is an
        error (use :meth:`reopen` to continue one).
    attrs : dict
        Root attributes, see ``docs/formats.md``; every key of ``REQUIRED_ATTRS`` must be given.
    shapes : list of dict
        One dict per species, in species order, with keys ``name, a, volume, U0, U_St, r_ref``.
    species : array of int, shape (M,)
        Species index of every body.

    Call :meth:`append` once per frame, :meth:`flush` whenever the data on disk should be made
    consistent (the XDMF file is refreshed then), :meth:`close` at the end.
    """

    def __init__(self, path, attrs: dict, shapes: list, species):
        path = Path(path)
        if path.exists():
            raise UserError(f"trajectory {path} exists already (continue it with -rmb_restart)")
        species = np.asarray(species)
        if species.ndim != 1 or species.size == 0 or species.dtype.kind not in "iu":
            raise ValueError("species must be a non-empty 1-d integer array")
        missing = [k for k in REQUIRED_ATTRS if k not in attrs]
        if missing:
            raise ValueError(f"TrajectoryWriter: missing root attribute(s) {', '.join(missing)}")
        if not shapes:
            raise ValueError("TrajectoryWriter: shapes is empty")
        for i, s in enumerate(shapes):
            miss = [k for k in SHAPE_KEYS if k not in s]
            if miss:
                raise ValueError(f"TrajectoryWriter: shape {i} lacks {', '.join(miss)}")
        if species.min() < 0 or species.max() >= len(shapes):
            raise ValueError("species index out of range of shapes")
        m = species.size
        if "n_bodies" in attrs and int(attrs["n_bodies"]) != m:
            raise ValueError(f"n_bodies = {attrs['n_bodies']} but species has {m} entries")

        path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(path, "w")
        try:
            f.attrs["format"] = TRAJECTORY_FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["frame"] = FRAME_CONVENTION
            for k, v in attrs.items():
                if k in ("format", "format_version"):
                    continue
                try:
                    f.attrs[k] = _attr_value(v)
                except (TypeError, ValueError) as e:
                    raise ValueError(f"TrajectoryWriter: attribute {k!r} = {v!r} cannot be stored ({e})") from None
            f.attrs["n_bodies"] = m
            f.attrs["species_names"] = _attr_value([str(s["name"]) for s in shapes])
            g = f.create_group("shapes")
            for i, s in enumerate(shapes):
                sg = g.create_group(str(s["name"]))
                for k in ("a", "volume", "U0", "U_St"):
                    sg.attrs[k] = float(s[k])
                sg.attrs["index"] = i
                sg.create_dataset("r_ref", data=np.asarray(s["r_ref"], dtype=np.float64).reshape(-1, 3))
            f.create_dataset("species", data=species.astype(np.int32))
            fr = f.create_group("frames")
            for name, (tail, dtype) in _FRAME_FIELDS.items():
                shp = tail(m)
                nbytes = int(np.prod(shp, dtype=np.int64)) * np.dtype(dtype).itemsize
                fr.create_dataset(name, shape=(0,) + shp, maxshape=(None,) + shp, dtype=dtype,
                                  chunks=(_chunk_frames(m, nbytes),) + shp)
            f.flush()
        except BaseException:
            f.close()
            path.unlink(missing_ok=True)
            raise
        self._init_open(path, f)
        self._xdmf_frames = -1
        self.flush()

    def _init_open(self, path: Path, f: h5py.File) -> None:
        self.path = path
        self._f = f
        # the frame datasets stay open: closing a handle flushes its chunks, and after a failed
        # write (full disk) HDF5 can crash there; a flush of the file raises the error instead
        self._frames = {name: f["frames"][name] for name in _FRAME_FIELDS}
        self.n_bodies = int(f.attrs["n_bodies"])
        self.n_frames = int(f["frames/step"].shape[0])

    @classmethod
    def reopen(cls, path, truncate_to_frames: int | None = None) -> "TrajectoryWriter":
        """Open an existing trajectory for appending, dropping frames beyond ``truncate_to_frames``.

        After a restart from a checkpoint written when the trajectory had n frames, call
        ``reopen(path, truncate_to_frames=n)``: frames written after that checkpoint are removed
        so the continued run appends exactly where the checkpoint left off.
        """
        path = Path(path)
        _extend_truncated(path)
        _check_trajectory_file(path)
        f = h5py.File(path, "r+")
        try:
            n = int(f["frames/step"].shape[0])
            for name in _FRAME_FIELDS:
                if name not in f["frames"]:
                    raise UserError(f"{path}: dataset /frames/{name} is missing")
                if f["frames"][name].shape[0] != n:
                    # a crash between the resizes of one append: cut to the shortest
                    n = min(n, f["frames"][name].shape[0])
            if truncate_to_frames is not None:
                k = int(truncate_to_frames)
                if k < 0 or k > n:
                    raise UserError(f"{path} has {n} frames, cannot continue after frame {k} "
                                    "(the checkpoint is newer than the trajectory)")
                n = k
            for name in _FRAME_FIELDS:
                f["frames"][name].resize(n, axis=0)
            f.flush()
        except BaseException:
            f.close()
            raise
        self = cls.__new__(cls)
        self._init_open(path, f)
        self._xdmf_frames = -1
        self.flush()
        return self

    def add_segment(self, step, time, options, changed=None) -> None:
        """Record that a run segment starts at ``step``/``time`` with the options string
        ``options`` and ``changed`` = {flag: [old, new]} against the checkpoint it continues
        ({} for a fresh start).  Segments at or after ``step`` (from an earlier attempt to
        continue the same checkpoint) are replaced."""
        g = self._f.require_group("segments")
        if "step" not in g:
            for name, dtype in _SEGMENT_FIELDS.items():
                g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype)
        keep = int(np.searchsorted(g["step"][:], step, side="left"))
        row = dict(step=step, time=time, frame=self.n_frames, options=options,
                   changed=json.dumps(changed or {}, sort_keys=True))
        for name in _SEGMENT_FIELDS:
            g[name].resize(keep + 1, axis=0)
            g[name][keep] = row[name]
        self._f.flush()

    def append(self, step, time, q, theta, u, omega, iterations, residual) -> None:
        """Append one frame (arrays of all M bodies in global body order)."""
        self.extend(np.asarray(step)[None], np.asarray(time)[None], np.asarray(q)[None],
                    np.asarray(theta)[None], np.asarray(u)[None], np.asarray(omega)[None],
                    np.asarray(iterations)[None], np.asarray(residual)[None])

    def extend(self, step, time, q, theta, u, omega, iterations, residual) -> None:
        """Append k frames at once (every argument has a leading axis of length k)."""
        if self._f is None:
            raise RuntimeError("TrajectoryWriter is closed")
        m = self.n_bodies
        given = dict(step=step, time=time, q=q, theta=theta, u=u, omega=omega,
                     iterations=iterations, residual=residual)
        values = {name: np.asarray(given[name], dtype=dtype) for name, (_, dtype) in _FRAME_FIELDS.items()}
        k = values["step"].shape[0] if values["step"].ndim == 1 else -1
        for name, (tail, _) in _FRAME_FIELDS.items():
            if values[name].shape != (k,) + tail(m):
                raise ValueError(f"append: {name} has shape {values[name].shape[1:]}, expected {tail(m)}")
        n = self.n_frames
        for name in _FRAME_FIELDS:
            d = self._frames[name]
            d.resize(n + k, axis=0)
            d[n:n + k] = values[name]
        self.n_frames = n + k

    def flush(self) -> None:
        """Flush the HDF5 file to disk and refresh the XDMF companion."""
        if self._f is None:
            return
        self._f.flush()
        if self._xdmf_frames != self.n_frames:
            write_xdmf(self.path, _file=self._f)
            self._xdmf_frames = self.n_frames

    def close(self) -> None:
        if self._f is None:
            return
        self.flush()
        self._frames = None
        self._f.close()
        self._f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ----------------------------------------------------------------------------------------------
# Trajectory reading
# ----------------------------------------------------------------------------------------------

def _open_read(path) -> h5py.File:
    """Open read-only without the HDF5 file lock, so a trajectory that a running simulation holds
    open can be analysed (it shows the frames up to the writer's last flush)."""
    try:
        return h5py.File(path, "r", locking=False)
    except TypeError:  # h5py without the locking keyword
        return h5py.File(path, "r")


_TRUNCATED = re.compile(r"truncated file: eof = (\d+), sblock->base_addr = \d+, stored_eof = (\d+)")


def _extend_truncated(path: Path) -> None:
    """A write that failed for want of space (full disk) can leave the file shorter than the end
    its superblock records, and HDF5 then refuses to open it.  The missing tail only held space
    allocated for frames that were never written (a checkpoint's frames were flushed before it),
    so the file is extended with zeros to the recorded end; the restart truncates to the
    checkpoint's frames."""
    try:
        _open_read(path).close()
    except OSError as e:
        m = _TRUNCATED.search(str(e))
        if m and int(m.group(2)) > int(m.group(1)) == path.stat().st_size:
            with writing(path):
                os.truncate(path, int(m.group(2)))


def _check_trajectory_file(path: Path) -> None:
    if not path.is_file():
        raise UserError(f"{path}: no such trajectory file")
    try:
        with _open_read(path) as f:
            fmt = _decode(f.attrs.get("format", None))
    except OSError as e:
        raise UserError(f"{path} is not a pyrmb trajectory (not a readable HDF5 file: {e})") from None
    if fmt != TRAJECTORY_FORMAT:
        got = "no format attribute" if fmt is None else f"format = {fmt!r}"
        raise UserError(f"{path} is not a pyrmb trajectory ({got}, expected {TRAJECTORY_FORMAT!r})")


@dataclasses.dataclass(frozen=True, eq=False)
class Shape:
    """One species as stored in ``/shapes/<name>``."""
    name: str
    index: int
    a: float
    volume: float
    U0: float
    U_St: float
    r_ref: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Trajectory:
    """Read-only view of ``trajectory.h5``.

    Small things (attributes, shapes, species, step, time, iterations, residual) are loaded at
    once; the large per-body arrays ``q, theta, u, omega`` (T, M, k) are read on first access of
    the property (then cached) or in pieces with :meth:`read` (``traj.read("u", 1000, 2000)``),
    which is what the analysis does to stay within memory on long runs.
    """
    path: Path
    attrs: dict
    shapes: tuple
    species: np.ndarray
    step: np.ndarray
    time: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray

    def __repr__(self) -> str:
        return (f"Trajectory({str(self.path)!r}, case={self.attrs.get('case')!r}, "
                f"M={self.n_bodies}, T={self.n_frames})")

    @property
    def n_frames(self) -> int:
        return int(self.step.shape[0])

    @property
    def n_bodies(self) -> int:
        return int(self.species.shape[0])

    @property
    def species_names(self) -> list:
        return [s.name for s in self.shapes]

    @property
    def L(self) -> float:
        return float(self.attrs["L"])

    @property
    def U0(self) -> float:
        return float(self.attrs["U0"])

    @property
    def case(self) -> str:
        return str(self.attrs["case"])

    def read(self, name: str, start: int = 0, stop: int | None = None, step: int = 1) -> np.ndarray:
        """Frames ``start:stop:step`` of ``/frames/<name>`` as a numpy array."""
        if name not in _FRAME_FIELDS:
            raise KeyError(f"no frame dataset {name!r}; have {', '.join(_FRAME_FIELDS)}")
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        with _open_read(self.path) as f:
            d = f["frames"][name]
            if step == 1:
                return d[start:stop]
            idx = np.arange(start, stop, step)
            return d[idx] if idx.size else d[0:0]

    def read_frames(self, name: str, indices) -> np.ndarray:
        """The frames with the given (increasing) indices of ``/frames/<name>``."""
        indices = np.asarray(indices, dtype=np.int64)
        with _open_read(self.path) as f:
            return f["frames"][name][indices] if indices.size else f["frames"][name][0:0]

    @functools.cached_property
    def q(self) -> np.ndarray:
        return self.read("q")

    @functools.cached_property
    def theta(self) -> np.ndarray:
        return self.read("theta")

    @functools.cached_property
    def u(self) -> np.ndarray:
        return self.read("u")

    @functools.cached_property
    def omega(self) -> np.ndarray:
        return self.read("omega")


def read_trajectory(path) -> Trajectory:
    """Open ``path`` (a ``trajectory.h5`` or a run folder containing one) as a :class:`Trajectory`.

    Raises UserError if the file is missing, unreadable, not a pyrmb trajectory, or lacks a
    dataset or attribute the format requires (the message names it).
    """
    path = Path(path)
    if path.is_dir():
        path = path / TRAJECTORY_NAME
    _check_trajectory_file(path)
    with _open_read(path) as f:
        attrs = {k: _decode(v) for k, v in f.attrs.items()}
        version = attrs.get("format_version")
        if version is None or int(version) > FORMAT_VERSION:
            raise UserError(f"{path}: format_version {version} is not supported by this pyrmb "
                            f"(reads version <= {FORMAT_VERSION})")
        for k in REQUIRED_ATTRS + ("n_bodies", "species_names"):
            if k not in attrs:
                raise UserError(f"{path}: root attribute {k!r} is missing")
        for name in ("species", "shapes") + tuple(f"frames/{n}" for n in _FRAME_FIELDS):
            if name not in f:
                raise UserError(f"{path}: dataset /{name} is missing")
        shapes = []
        for i, name in enumerate(attrs["species_names"]):
            if name not in f["shapes"]:
                raise UserError(f"{path}: group /shapes/{name} is missing")
            g = f["shapes"][name]
            for k in ("a", "volume", "U0", "U_St"):
                if k not in g.attrs:
                    raise UserError(f"{path}: attribute {k!r} of /shapes/{name} is missing")
            if "r_ref" not in g:
                raise UserError(f"{path}: dataset /shapes/{name}/r_ref is missing")
            shapes.append(Shape(name=name, index=i, a=float(g.attrs["a"]), volume=float(g.attrs["volume"]),
                                U0=float(g.attrs["U0"]), U_St=float(g.attrs["U_St"]), r_ref=g["r_ref"][:]))
        fr = f["frames"]
        n = min(fr[k].shape[0] for k in _FRAME_FIELDS)  # consistent even after a crash mid-append
        species = f["species"][:].astype(np.int64)
        if species.shape[0] != int(attrs["n_bodies"]):
            raise UserError(f"{path}: /species has {species.shape[0]} entries, n_bodies = {attrs['n_bodies']}")
        traj = Trajectory(path=path, attrs=attrs, shapes=tuple(shapes), species=species,
                          step=fr["step"][:n], time=fr["time"][:n],
                          iterations=fr["iterations"][:n], residual=fr["residual"][:n])
    return traj


def read_segments(path) -> list:
    """Segments of a run (``trajectory.h5`` or its folder): list of dicts with ``step, time,
    frame`` (index of its first frame), ``options`` and ``changed`` ({flag: [old, new]}).
    A trajectory written before segments were recorded is one segment from step 0."""
    path = Path(path)
    if path.is_dir():
        path = path / TRAJECTORY_NAME
    _check_trajectory_file(path)
    with _open_read(path) as f:
        if "segments" not in f:
            return [dict(step=0, time=0.0, frame=0, options=_decode(f.attrs.get("options", "")),
                         changed={})]
        g = f["segments"]
        cols = {k: g[k][:] for k in _SEGMENT_FIELDS}
    rows = []
    for i in range(len(cols["step"])):
        opts, changed = (_decode(cols[k][i]) for k in ("options", "changed"))
        rows.append(dict(step=int(cols["step"][i]), time=float(cols["time"][i]),
                         frame=int(cols["frame"][i]), options=opts, changed=json.loads(changed)))
    return rows


def run_files(folder) -> list:
    """Names of the files in ``folder`` that a run writes (RUN_FILE_PREFIXES), sorted; files set
    aside as ``<name>.partial<k>`` (see :func:`set_aside`) are not counted."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted(n for n in names if n.startswith(RUN_FILE_PREFIXES) and PARTIAL not in n)


#: Infix of the names of run files set aside by a fresh start (``trajectory.h5.partial1``).
PARTIAL = ".partial"


def set_aside(folder, names, k=None) -> int:
    """Rename the files ``names`` of ``folder`` to ``<name>.partial<k>`` so that a fresh start
    loses nothing; by default k is the smallest that no file uses yet.  Returns k."""
    if k is None:
        taken = os.listdir(folder)
        k = 1
        while any(f"{PARTIAL}{k}" in n for n in taken):
            k += 1
    for name in names:
        os.replace(os.path.join(folder, name), os.path.join(folder, f"{name}{PARTIAL}{k}"))
    return k


# ----------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------

def _checksum(arrays: dict) -> int:
    c = 0
    for k in sorted(arrays):
        c = zlib.crc32(np.ascontiguousarray(arrays[k]).tobytes(), c)
    return int(c)


def write_checkpoint(folder, state: dict) -> Path:
    """Write ``folder/checkpoint.h5`` atomically, keeping the previous one as ``checkpoint.prev.h5``.

    ``state`` holds the attributes ``step, time, dt, ts_type, options, case, n_bodies, L,
    rng_state`` (dict or JSON string; runs write ``{"seed": S}``, docs/formats.md),
    ``frames_written`` and the arrays ``q (M,3), theta (M,4), species (M,)``, optionally
    ``lambda_guess``, ``U_guess``.  The new file is written as ``checkpoint.h5.tmp``, flushed and
    fsynced, the old ``checkpoint.h5`` is renamed to ``checkpoint.prev.h5`` and the new one renamed
    into place, so a crash at any moment leaves at least one complete checkpoint.
    """
    folder = Path(folder)
    missing = [k for k in CHECKPOINT_ATTRS + CHECKPOINT_DATASETS if k not in state]
    if missing:
        raise ValueError(f"write_checkpoint: state lacks {', '.join(missing)}")
    arrays = {k: np.asarray(state[k]) for k in CHECKPOINT_DATASETS + CHECKPOINT_OPTIONAL
              if state.get(k) is not None}
    m = int(state["n_bodies"])
    if arrays["q"].shape != (m, 3) or arrays["theta"].shape != (m, 4) or arrays["species"].shape != (m,):
        raise ValueError("write_checkpoint: q, theta, species must have shapes (M,3), (M,4), (M,)")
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
                for k, a in arrays.items():
                    f.create_dataset(k, data=a)
                f.attrs["checksum"] = _checksum(arrays)
                f.flush()
            _fsync(tmp)
        except OSError:
            tmp.unlink(missing_ok=True)       # the good checkpoints stay as they are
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
        fmt = _decode(f.attrs.get("format", None))
        if fmt != CHECKPOINT_FORMAT:
            raise UserError(f"{path}: not a pyrmb checkpoint (format = {fmt!r})")
        out = {}
        for k in CHECKPOINT_ATTRS + ("format_version",):
            if k not in f.attrs:
                raise UserError(f"{path}: checkpoint attribute {k!r} is missing")
            out[k] = _decode(f.attrs[k])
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
    for k in ("time", "dt", "L"):
        out[k] = float(out[k])
        if not math.isfinite(out[k]):
            raise UserError(f"{path}: checkpoint attribute {k!r} = {out[k]} is not finite")
    for k in ("q", "theta", "lambda_guess", "U_guess"):
        if k in out and not np.all(np.isfinite(out[k])):
            raise UserError(f"{path}: checkpoint dataset {k!r} holds non-finite numbers")
    if out["q"].shape != (out["n_bodies"], 3) or out["theta"].shape != (out["n_bodies"], 4):
        raise UserError(f"{path}: q/theta shapes do not match n_bodies = {out['n_bodies']}")
    out["path"] = str(path)
    return out


def load_checkpoint(folder, expect: dict | None = None) -> dict:
    """The newest loadable checkpoint of ``folder`` as a dict (the keys of ``write_checkpoint``).

    ``rng_state`` is returned parsed (a dict, ``{"seed": S}`` for runs), ``path`` says which
    file was loaded.  If ``checkpoint.h5`` is missing, truncated or corrupt, ``checkpoint.prev.h5``
    is used with a warning; if neither loads: UserError.

    ``expect`` (e.g. ``{"case": ..., "n_bodies": ..., "L": ...}``) lists values the checkpoint
    must have: a checkpoint of a different run is a UserError naming the attribute (no fallback,
    since the folder then belongs to another run).
    """
    ck = _load_newest(Path(folder))
    for k, v in (expect or {}).items():
        have = ck.get(k)
        same = (math.isclose(float(have), float(v), rel_tol=1e-12, abs_tol=0.0)
                if isinstance(v, (float, np.floating)) else have == v)
        if not same:
            raise UserError(f"-rmb_restart: the checkpoint {ck['path']} is from a different run: "
                            f"{k} = {have!r} there, {v!r} now")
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
        if i > 0:     # one warning (the commands print it as one line)
            msg = (f"newest checkpoint not loadable ({errors[0]}); "
                   f"falling back to the previous one {p} (step {ck['step']})")
            warnings.warn(msg, RuntimeWarning, stacklevel=3)
        return ck
    raise UserError(f"-rmb_restart: no loadable checkpoint in {folder} ({'; '.join(errors)})")
